"""The robot backend interface: run one trial, stream wrench samples, abort, close.

Backends (``sim``, ``sunrise``) subclass :class:`RobotBackend` and implement two hooks,
:meth:`RobotBackend._run_trial` and :meth:`RobotBackend._close`. Everything shared lives once in
the public methods here: re-validation of the parameter set, one-trial-at-a-time, abort, peak
wrench bookkeeping, and the rule that a lost connection ends a trial as ABORTED, never success.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import logging
import math
import threading
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, Self

from pegimp_ros.core.impedance import ImpedanceParameters, validate_peg
from pegimp_ros.robot.errors import (
    BackendClosedError,
    InvalidRequestError,
    RobotBusyError,
    RobotConnectionError,
    RobotTimeoutError,
    RobotUnreachableError,
)

_LOG = logging.getLogger(__name__)


class Outcome(enum.IntEnum):
    """Trial outcome; values equal the ``pegimp_msgs/TrialResult`` constants."""

    SUCCESS = 1
    PARTIAL = 2
    FAILURE = 3
    ABORTED = 4
    REJECTED = 5


class ConnectionState(enum.Enum):
    """Connection state of a backend, reported in diagnostics."""

    CONNECTED = "connected"
    CONNECTING = "connecting"
    DISCONNECTED = "disconnected"
    CLOSED = "closed"


@dataclass(frozen=True)
class TrialRequest:
    """One trial to run: peg, validated parameters and a wall-clock limit."""

    trial_id: int
    peg: str
    parameters: ImpedanceParameters
    timeout_s: float = 60.0


@dataclass(frozen=True)
class WrenchSample:
    """External wrench at the TCP, in the task frame: N and Nm, ``t_s`` since trial start."""

    t_s: float
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    tcp_z_m: float = math.nan


def check_stand_in_options(time_scale: float, wrench_rate_hz: float,
                           force_limit_n: float) -> None:
    """Check the options every simulated stand-in (sim, replay, physics) shares.

    :raises ValueError: naming the option that is out of range or not finite.
    """
    if not (time_scale >= 0.0 and math.isfinite(time_scale)):
        raise ValueError(f"time_scale must be finite and >= 0, got {time_scale}")
    if not (wrench_rate_hz >= 0.0 and math.isfinite(wrench_rate_hz)):
        raise ValueError(f"wrench_rate_hz must be finite and >= 0, got {wrench_rate_hz}")
    if not (force_limit_n > 0.0 and math.isfinite(force_limit_n)):
        raise ValueError(f"force_limit_n must be positive and finite, got {force_limit_n}")


@dataclass(frozen=True)
class RobotSideResult:
    """What a backend hook returns when a trial ends on the robot side."""

    outcome: Outcome
    detail: str
    duration_s: float
    insertion_depth_m: float
    final_z_m: float
    #: Wrench samples the robot side says it streamed (None: not reported; sim: all received).
    expected_samples: int | None = None
    #: False when the trial never reached the robot (no connection, or refused before start).
    started: bool = True
    #: True when REJECTED because the request itself can never run (robot-side range check).
    invalid: bool = False


@dataclass(frozen=True)
class BackendResult:
    """The full result of one trial as reported to callers."""

    trial_id: int
    peg: str
    parameters: ImpedanceParameters
    outcome: Outcome
    detail: str
    duration_s: float
    insertion_depth_m: float
    final_z_m: float
    peak_force: tuple[float, float, float]
    peak_torque: tuple[float, float, float]
    wrench_samples: int
    backend: str
    #: Samples the robot side reported streaming; equals ``wrench_samples`` when none was lost.
    expected_samples: int = 0
    #: False when the trial never reached the robot (see :class:`RobotSideResult`).
    started: bool = True
    #: True when the robot side refused the request as invalid (see :class:`RobotSideResult`).
    invalid: bool = False

    @property
    def samples_complete(self) -> bool:
        """True when every wrench sample the robot streamed was received."""
        return self.wrench_samples == self.expected_samples


WrenchCallback = Callable[[WrenchSample], None]


@dataclass
class Pacer:
    """Paces a simulated stand-in (sim, replay, physics) against wall time for one trial.

    Simulated time is released at ``time_scale`` wall seconds per simulated second, counted
    from ``started`` (``time.monotonic()``, default: when the pacer is made); 0 means as fast as
    possible.
    """

    request: TrialRequest
    time_scale: float
    abort_event: threading.Event
    #: ``time.monotonic()`` value at which the trial's time limit passes.
    deadline: float
    started: float = field(default_factory=time.monotonic)

    def wait_until(self, sim_t: float) -> bool:
        """Wait until simulated time ``sim_t`` is due, at most until the deadline.

        :returns: True when the abort event was set during the wait.
        """
        if self.time_scale <= 0.0:
            return False
        due = self.started + sim_t * self.time_scale
        now = time.monotonic()
        return due > now and self.abort_event.wait(min(due, self.deadline) - now)

    def check_deadline(self, sim_t: float) -> None:
        """:raises RobotTimeoutError: the trial's time limit has passed (at simulated ``sim_t``)."""
        if time.monotonic() > self.deadline:
            raise RobotTimeoutError(
                f"trial {self.request.trial_id} passed its {self.request.timeout_s:g} s limit at "
                f"simulated t={sim_t:.2f} s")


@dataclass
class _PeakTracker:
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    count: int = 0

    def add(self, sample: WrenchSample) -> None:
        self.count += 1
        for axis in range(3):
            if abs(sample.force[axis]) > abs(self.force[axis]):
                self.force[axis] = sample.force[axis]
            if abs(sample.torque[axis]) > abs(self.torque[axis]):
                self.torque[axis] = sample.torque[axis]


def _validated(request: TrialRequest) -> TrialRequest:
    """``request`` with its parameter set, peg and time limit checked again.

    :raises pegimp_ros.core.impedance.ImpedanceError: invalid parameters or peg.
    :raises InvalidRequestError: a time limit that is not positive and finite.
    """
    parameters = ImpedanceParameters.from_sequence(request.parameters.as_tuple())
    peg = validate_peg(request.peg)
    timeout_s = request.timeout_s
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0.0 and math.isfinite(timeout_s)):
        raise InvalidRequestError(f"timeout_s must be positive and finite, got {timeout_s}")
    return TrialRequest(request.trial_id, peg, parameters, timeout_s)


class RobotBackend(ABC):
    """Runs impedance trials on a robot or a stand-in. Thread-safe ``abort`` and ``close``."""

    #: Registry name of the backend (``sim``, ``sunrise``).
    name: ClassVar[str] = "abstract"
    # Class-level default so that a half-built instance never runs _close().
    _closed: bool = True

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._busy = False
        self._abort_event = threading.Event()
        self._closed = False

    # --- public API -----------------------------------------------------------------------------
    def run_trial(self, request: TrialRequest,
                  on_wrench: WrenchCallback | None = None) -> BackendResult:
        """Run one trial, calling ``on_wrench`` for each streamed sample, and report it.

        The parameter set and peg are validated again here, so an invalid set never reaches a
        backend hook. A lost connection or a timeout ends the trial as ABORTED.

        :raises pegimp_ros.core.impedance.ImpedanceError: invalid parameters or peg.
        :raises InvalidRequestError: a time limit that is not positive and finite.
        :raises RobotBusyError: a trial is already running.
        :raises BackendClosedError: the backend was closed.
        """
        checked = _validated(request)
        self._claim()
        peaks = _PeakTracker()

        def emit(sample: WrenchSample) -> None:
            peaks.add(sample)
            if on_wrench is not None:
                on_wrench(sample)

        try:
            end = self._run_hook(checked, emit)
        finally:
            with self._lock:
                self._busy = False
        if self._abort_event.is_set() and end.outcome is not Outcome.ABORTED:
            end = dataclasses.replace(end, outcome=Outcome.ABORTED, detail="aborted")
        expected = peaks.count if end.expected_samples is None else end.expected_samples
        return BackendResult(
            trial_id=checked.trial_id, peg=checked.peg, parameters=checked.parameters,
            outcome=end.outcome, detail=end.detail, duration_s=end.duration_s,
            insertion_depth_m=end.insertion_depth_m, final_z_m=end.final_z_m,
            peak_force=(peaks.force[0], peaks.force[1], peaks.force[2]),
            peak_torque=(peaks.torque[0], peaks.torque[1], peaks.torque[2]),
            wrench_samples=peaks.count, backend=self.name, expected_samples=expected,
            started=end.started, invalid=end.invalid)

    def _claim(self) -> None:
        """Take the one trial slot and clear a previous abort.

        :raises BackendClosedError: the backend was closed.
        :raises RobotBusyError: a trial is already running.
        """
        with self._lock:
            if self._closed:
                raise BackendClosedError(f"{self.name} backend is closed")
            if self._busy:
                raise RobotBusyError(f"{self.name} backend is already running a trial")
            self._busy = True
            self._abort_event.clear()

    def _run_hook(self, request: TrialRequest, emit: WrenchCallback) -> RobotSideResult:
        """The hook's result, with a lost link or a timeout turned into an ABORTED end."""
        started = time.monotonic()
        try:
            return self._run_trial(request, emit, self._abort_event, started + request.timeout_s)
        except RobotUnreachableError as error:
            return RobotSideResult(Outcome.ABORTED, f"robot unreachable: {error}",
                                   time.monotonic() - started, math.nan, math.nan, started=False)
        except RobotConnectionError as error:
            return RobotSideResult(Outcome.ABORTED, f"connection lost: {error}",
                                   time.monotonic() - started, math.nan, math.nan)
        except RobotTimeoutError as error:
            return RobotSideResult(Outcome.ABORTED, f"timeout: {error}",
                                   time.monotonic() - started, math.nan, math.nan)

    def abort(self) -> None:
        """Ask the running trial (if any) to stop; it then reports ABORTED. Safe from any thread."""
        self._abort_event.set()
        self._on_abort()

    @property
    def busy(self) -> bool:
        """True while a trial runs."""
        return self._busy

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def connection_state(self) -> ConnectionState:
        """Connection state for diagnostics; backends with a link override this."""
        return ConnectionState.CLOSED if self._closed else ConnectionState.CONNECTED

    def close(self) -> None:
        """Abort a running trial and release resources. Safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._abort_event.set()
        self._on_abort()
        self._close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        if not self._closed:
            warnings.warn(f"{type(self).__name__} was never closed", ResourceWarning, stacklevel=2)
            # Nothing can be reported from a finaliser.
            with contextlib.suppress(Exception):
                self.close()

    # --- hooks ----------------------------------------------------------------------------------
    @abstractmethod
    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        """Run the validated trial until it ends, ``abort_event`` is set or ``deadline``.

        ``deadline`` is a ``time.monotonic()`` value. Raise :class:`RobotConnectionError` when
        the link is lost and :class:`RobotTimeoutError` when the deadline passes.
        """

    def _on_abort(self) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Forward an abort to the robot side (optional hook; called from any thread)."""

    def _close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release the backend's resources (called once)."""
