"""The FRI monitoring session of ``pegimp fake-sunrise``, reported in ``WELCOME``/``STATUS``.

The stand-in for the robot application's ``FriReport`` (``sunrise/``): with a client address it
runs a real fake FRI controller (:class:`~pegimp_ros.robot.fri.fake_robot.FakeFriRobot`) that
sends monitoring messages to the PC's ``fri_monitor``, and reports that controller's session
state and quality; a failure to open is state ``error`` with the reason, never a reason to stop
serving trials. Closed exactly once (:meth:`FakeFriSession.close`).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

from pegimp_ros.robot.fri.codec import FriVersion
from pegimp_ros.robot.fri.fake_robot import FakeFriRobot, Faults
from pegimp_ros.robot.sunrise import protocol as p

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class FriSessionOptions:
    """Where the fake robot's FRI session sends (like the Java process data pegimp_fri_*)."""

    client_host: str
    client_port: int = 30200
    send_period_ms: int = 5
    version: str = "2.7"
    #: Fault injection: opening fails with this message.
    fail: str | None = None
    #: Fault injection: probability that the controller drops a message it sends (the
    #: session's quality then stays below GOOD).
    loss: float = 0.0


class FakeFriSession:
    """FRI session state for the fake server: ``none`` without options, else a fake FRI
    controller's state (``error`` when it could not be opened, ``closed`` after :meth:`close`)."""

    def __init__(self, options: FriSessionOptions | None = None) -> None:
        self.options = options
        self._lock = threading.Lock()
        self._robot: FakeFriRobot | None = None
        self._fixed: str | None = "none" if options is None else "opening"
        self._reason = ""
        self._closed = False

    def open(self) -> None:
        """Start the fake controller; a failure becomes state ``error`` (never raises)."""
        options = self.options
        if options is None or self._closed:
            return
        try:
            if options.fail is not None:
                raise RuntimeError(options.fail)
            robot = FakeFriRobot(client=(options.client_host, options.client_port),
                                 send_period_ms=options.send_period_ms,
                                 version=FriVersion(options.version),
                                 faults=Faults(loss=options.loss)).start()
        except (OSError, ValueError, RuntimeError) as error:
            with self._lock:
                self._fixed, self._reason = "error", f"FRI session could not be opened: {error}"
            _LOG.warning("%s (trials run without FRI monitoring)", self._reason)
            return
        with self._lock:
            if self._closed:
                robot.stop()
                return
            self._robot, self._fixed = robot, None
        _LOG.info("FRI monitoring to %s:%d every %d ms", options.client_host,
                  options.client_port, options.send_period_ms)

    def status(self) -> p.FriStatus:
        """The FRI block of ``WELCOME`` and ``STATUS``."""
        options = self.options
        if options is None:
            return p.FriStatus()
        client = p.sanitize_token(f"{options.client_host}:{options.client_port}")
        with self._lock:
            robot, state, reason = self._robot, self._fixed, self._reason
        quality = "-"
        if robot is not None and state is None:
            state, quality = robot.state.name.lower(), robot.quality.name.lower()
        return p.FriStatus(state or "error", client, options.send_period_ms, quality,
                           p.sanitize_text(reason))

    def close(self) -> bool:
        """Stop the fake controller once; True only for the call that stopped it."""
        with self._lock:
            if self._closed:
                return False
            self._closed = True
            robot, self._robot = self._robot, None
            if self.options is not None and self._fixed != "error":
                self._fixed = "closed"
        if robot is None:
            return False
        robot.stop()
        _LOG.info("FRI session closed")
        return True
