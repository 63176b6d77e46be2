"""The ``sunrise`` backend: TCP client of the robot-side Java application (protocol version 4).

One background thread owns the socket: it connects (with backoff), does the handshake, reads
and dispatches lines, and sends the heartbeat with a ``STATUS`` request (the robot's FRI
session state, :attr:`SunriseBackend.fri_status`, and whether it is halted,
:attr:`SunriseBackend.robot_state`; both logged when they change). The trial runs in
the caller's thread, which sends ``RUN``/``ABORT`` and consumes the lines of its trial from a
queue. See ``docs/sunrise_protocol.md`` for the contract.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import queue
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Final

from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import (
    BackendOption,
    ConnectionState,
    RobotApplication,
    RobotBackend,
    RobotSideResult,
    TrialRequest,
    WrenchCallback,
)
from pegimp_ros.robot.errors import (
    RobotConfigurationError,
    RobotConnectionError,
    RobotError,
    RobotHaltedError,
    RobotTimeoutError,
    RobotUnreachableError,
    RobotUnreachableTimeoutError,
)
from pegimp_ros.robot.sunrise import protocol as p

_LOG = logging.getLogger(__name__)
_POLL_S: Final = 0.05
_RECV_BYTES: Final = 65536
#: An address from ``socket.getaddrinfo`` (IPv4, IPv6).
_SocketAddress = tuple[str, int] | tuple[str, int, int, int] | tuple[int, bytes]


@dataclass(frozen=True)
class _Lost:
    """Queue item: the connection was lost."""

    reason: str


_ABORT_WAKE: Final = object()


class SunriseBackend(RobotBackend):
    """Runs trials on the KUKA Sunrise application over its TCP command channel.

    The connection is opened in the background at construction and whenever it is lost
    (exponential backoff between ``reconnect_backoff_s[0]`` and ``[1]``); a trial started while
    disconnected triggers an immediate attempt and ends as ABORTED with the reason when it fails.
    A handshake refused for the secret (``auth``) or the protocol version is final: no more
    attempts, :attr:`configuration_error` holds it and every trial raises it.

    :param host: address of the Sunrise cabinet (the Java application listens there).
    :param port: TCP port of the Java application.
    :param connect_timeout_s: limit for connecting plus the handshake.
    :param read_timeout_s: silence (no line at all) after which the connection counts as lost;
        also how long an aborted trial waits for the robot's ``RESULT``.
    :param heartbeat_period_s: period of ``PING``; must be below ``read_timeout_s``.
    :param reconnect_backoff_s: first and largest wait between connection attempts.
    :param connect_in_background: connect at construction and after losses without waiting for
        a trial (False: only when a trial or :meth:`connect` needs the link).
    :param secret_file: file whose first line is the shared secret sent in ``HELLO``; empty or
        None: ``$PEGIMP_SUNRISE_SECRET_FILE``, else ``$PEGIMP_SUNRISE_SECRET``
        (:func:`protocol.load_secret`). The secret is never logged.
    :raises protocol.SecretError: no usable secret.
    """

    name = "sunrise"
    summary = "a KUKA Sunrise controller over TCP"
    options = (
        BackendOption("host", "127.0.0.1", "address of the Sunrise application"),
        BackendOption("port", 30001, "TCP port of the Sunrise application", 1, 65535),
        BackendOption("connect_timeout_s", 5.0, "TCP connect timeout", 0.1, 120.0),
        BackendOption("read_timeout_s", 2.0, "silence after which the link counts as lost",
                      0.1, 120.0),
        BackendOption("secret_file", "", "file holding the Sunrise shared secret; empty: "
                      "$PEGIMP_SUNRISE_SECRET_FILE or $PEGIMP_SUNRISE_SECRET"),
    )

    def __init__(self, host: str = "127.0.0.1", port: int = 30001,
                 connect_timeout_s: float = 5.0, read_timeout_s: float = 2.0,
                 heartbeat_period_s: float = 1.0,
                 reconnect_backoff_s: tuple[float, float] = (0.5, 8.0),
                 *, connect_in_background: bool = True,
                 secret_file: str | os.PathLike[str] | None = None) -> None:
        for label, value in (("connect_timeout_s", connect_timeout_s),
                             ("read_timeout_s", read_timeout_s),
                             ("heartbeat_period_s", heartbeat_period_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{label} must be positive and finite, got {value}")
        if heartbeat_period_s >= read_timeout_s:
            raise ValueError(f"heartbeat_period_s ({heartbeat_period_s:g}) must be shorter than "
                             f"read_timeout_s ({read_timeout_s:g})")
        low, high = (float(v) for v in reconnect_backoff_s)
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise ValueError(f"reconnect_backoff_s must be (low, high) with 0 < low <= high, "
                             f"got {reconnect_backoff_s}")
        if not (isinstance(port, int) and 0 < port < 65536):
            raise ValueError(f"port must be an integer in 1..65535, got {port!r}")
        #: Where the shared secret came from (a file, an environment variable; never the value).
        self._secret, self.secret_source = p.resolve_secret(secret_file)
        self.host = str(host)
        self.port = port
        self.connect_timeout_s = float(connect_timeout_s)
        self.read_timeout_s = float(read_timeout_s)
        self.heartbeat_period_s = float(heartbeat_period_s)
        self.reconnect_backoff_s = (low, high)
        self.connect_in_background = bool(connect_in_background)
        #: Malformed or oversized lines received from the robot side.
        self.protocol_errors = 0
        #: Well-formed lines that belonged to no running request (late samples, stray replies).
        self.stale_lines = 0
        #: Successful connections (handshakes) so far.
        self.connections = 0
        #: The application and protocol version of the last ``WELCOME`` (None before it).
        self.robot_application: RobotApplication | None = None
        #: The robot application's FRI session as last reported (``WELCOME``, then ``STATUS``
        #: with every heartbeat); None while not connected.
        self.fri_status: p.FriStatus | None = None
        #: ``ready`` or ``halted`` as the robot last reported it; None while not connected.
        self.robot_state: str | None = None
        self._halted_reason = ""
        self._cond = threading.Condition()
        self._state = ConnectionState.DISCONNECTED
        self._sock: socket.socket | None = None
        self._attempts = 0
        self._last_error: RobotError | None = None
        self._refused: RobotConfigurationError | None = None
        self._send_lock = threading.Lock()
        self._id_lock = threading.Lock()
        self._next_id = 0
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._inbox: queue.Queue[object] = queue.Queue()
        self._active_rid: int | None = None
        super().__init__()
        self._thread = threading.Thread(target=self._io_loop, daemon=True,
                                        name=f"sunrise-io-{self.address}")
        self._thread.start()

    # --- public ---------------------------------------------------------------------------------
    @property
    def address(self) -> str:
        """``host:port`` of the robot side."""
        return f"{self.host}:{self.port}"

    @property
    def server_app(self) -> str | None:
        """Application name the robot side sent in its last ``WELCOME``."""
        return None if self.robot_application is None else self.robot_application.name

    @property
    def connection_state(self) -> ConnectionState:
        if self._closed:
            return ConnectionState.CLOSED
        return self._state

    @property
    def configuration_error(self) -> RobotConfigurationError | None:
        """The robot's refusal of the secret or the protocol version (final), if any."""
        return self._refused

    def connect(self, timeout_s: float | None = None) -> None:
        """Wait until connected, triggering an immediate attempt if needed.

        :raises RobotConfigurationError: the robot refused the secret or the protocol version.
        :raises RobotConnectionError: the robot side cannot be reached or refused the handshake.
        :raises RobotTimeoutError: no connection or no ``WELCOME`` in time.
        """
        limit = self.connect_timeout_s + 1.0 if timeout_s is None else timeout_s
        self._ensure_connected(time.monotonic() + limit)

    # --- RobotBackend hooks ---------------------------------------------------------------------
    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        started = time.monotonic()
        rid = self._new_id()
        robot_timeout = min(request.timeout_s, p.MAX_TRIAL_TIMEOUT_S)
        run = p.RunTrial(rid, request.trial_id, request.peg, robot_timeout, request.parameters)
        line = p.encode(run)  # the last guard: the encoder checks the set before the socket
        self._drain_inbox()
        self._ensure_connected(deadline)
        self._active_rid = rid
        try:
            if abort_event.is_set():
                return RobotSideResult(Outcome.ABORTED, "aborted before start", 0.0, math.nan,
                                       math.nan)
            self._send_bytes(line)
            return self._await_result(request, rid, emit, abort_event, deadline, started)
        finally:
            self._active_rid = None

    def _on_abort(self) -> None:
        if self._active_rid is not None:
            self._inbox.put(_ABORT_WAKE)

    def _close(self) -> None:
        self._stop.set()
        self._wake.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=self.connect_timeout_s + 2.0)
            if self._thread.is_alive():
                _LOG.warning("sunrise I/O thread for %s did not stop in time", self.address)

    # --- trial ----------------------------------------------------------------------------------
    def _await_result(self, request: TrialRequest, rid: int, emit: WrenchCallback,
                      abort_event: threading.Event, deadline: float,
                      started: float) -> RobotSideResult:
        samples = 0
        accepted = False
        abort_until: float | None = None
        try:
            while True:
                now = time.monotonic()
                if abort_event.is_set() and abort_until is None:
                    abort_until = now + self.read_timeout_s
                    self._send_abort(rid)
                if abort_until is not None and now >= abort_until:
                    return RobotSideResult(Outcome.ABORTED,
                                    f"aborted; no RESULT from {self.address} within "
                                    f"{self.read_timeout_s:g} s", now - started, math.nan,
                                    math.nan, started=accepted)
                if now >= deadline:
                    raise RobotTimeoutError(
                        f"trial {request.trial_id}: no RESULT from the Sunrise app at "
                        f"{self.address} within {request.timeout_s:g} s")
                limit = deadline if abort_until is None else min(deadline, abort_until)
                try:
                    item = self._inbox.get(timeout=max(0.0, min(limit - now, 0.25)))
                except queue.Empty:
                    continue
                if isinstance(item, p.Accepted):
                    accepted = True
                elif isinstance(item, p.Wrench):
                    samples += 1
                    emit(item.sample)
                elif isinstance(item, p.Result):
                    return self._trial_end(item, samples)
                elif isinstance(item, _Lost):
                    raise RobotConnectionError(
                        f"connection to the Sunrise app at {self.address} lost during trial "
                        f"{request.trial_id}: {item.reason}")
                elif isinstance(item, p.Error):
                    return self._error_end(request, item, accepted, samples,
                                           time.monotonic() - started)
                # Abort wake-ups need no action here.
        except RobotConnectionError:
            raise
        except BaseException:
            # A timeout or a failing wrench callback: the robot must not keep moving.
            if abort_until is None:
                self._send_abort(rid)
            raise

    def _error_end(self, request: TrialRequest, error: p.Error, accepted: bool, samples: int,
                   duration_s: float) -> RobotSideResult:
        """An ``ERROR`` for the running request: before ``ACCEPTED`` it never started."""
        reason = f"{error.code}: {error.text}"
        if error.code == "halted" and not accepted:
            self._note_robot_state("halted", error.text)
            raise RobotHaltedError(f"robot halted: {error.text or 'no reason given'} (an "
                                   f"operator must resume {self.address} on the smartPAD)")
        if not accepted and samples == 0:
            return RobotSideResult(Outcome.REJECTED,
                            f"robot refused trial {request.trial_id}: {reason}", duration_s,
                            math.nan, math.nan, started=False,
                            invalid=error.code in ("invalid_parameters", "bad_request"))
        # It ran (the robot accepted it): a motion failure or internal error mid-trial.
        return RobotSideResult(Outcome.ABORTED, f"robot error during trial {request.trial_id}: "
                                         f"{reason}", duration_s, math.nan, math.nan)

    def _trial_end(self, result: p.Result, samples: int) -> RobotSideResult:
        detail = (f"{result.outcome}; break={result.break_condition}; "
                  f"rot_damping={result.rot_damping}")
        if result.detail:
            detail += f"; {result.detail}"
        if result.samples != samples:
            _LOG.warning("robot reported %d wrench samples, %d received", result.samples, samples)
            detail += f"; wrench samples incomplete: {samples} of {result.samples} received"
        return RobotSideResult(Outcome[result.outcome.upper()], detail, result.duration_s,
                        result.insertion_depth_m, result.final_z_m,
                        expected_samples=result.samples)

    def _send_abort(self, rid: int) -> None:
        try:
            self._send_bytes(p.encode(p.Abort(self._new_id(), rid)))
        except RobotConnectionError as error:
            _LOG.warning("could not send ABORT to %s: %s", self.address, error)

    def _drain_inbox(self) -> None:
        while True:
            try:
                self._inbox.get_nowait()
            except queue.Empty:
                return

    def _new_id(self) -> int:
        with self._id_lock:
            self._next_id = self._next_id % p.MAX_REQUEST_ID + 1
            return self._next_id

    # --- connection -----------------------------------------------------------------------------
    def _ensure_connected(self, deadline: float) -> None:
        """Return once connected; the trial has not reached the robot if this raises.

        :raises RobotUnreachableError: no connection in time, or the attempt failed.
        :raises RobotConfigurationError: the robot refused the secret or the protocol version.
        """
        limit = min(deadline, time.monotonic() + self.connect_timeout_s + 1.0)
        with self._cond:
            if self._connected():
                return
            attempts = self._attempts
            self._wake.set()
            while self._attempts == attempts and not self._stop.is_set() \
                    and self._refused is None:
                remaining = limit - time.monotonic()
                if remaining <= 0.0:
                    raise RobotUnreachableTimeoutError(
                        f"no connection to the Sunrise app at {self.address} in time")
                self._cond.wait(remaining)
            if self._connected():
                return
            if self._refused is not None:
                raise RobotConfigurationError(str(self._refused)) from self._refused
            if self._stop.is_set():
                raise RobotUnreachableError(f"sunrise backend for {self.address} is closing")
            error = self._last_error
        if isinstance(error, RobotTimeoutError):
            raise RobotUnreachableTimeoutError(str(error))
        raise RobotUnreachableError(str(error) if error is not None else
                                    f"cannot reach the Sunrise app at {self.address}")

    def _connected(self) -> bool:
        """True while the link is up (read under ``_cond``; the I/O thread changes it)."""
        return self._state is ConnectionState.CONNECTED

    def _send_bytes(self, data: bytes) -> None:
        with self._cond:
            sock = self._sock
        if sock is None:
            raise RobotConnectionError(f"not connected to the Sunrise app at {self.address}")
        with self._send_lock:
            try:
                sock.sendall(data)
            except OSError as error:
                # Wakes the reader, which closes the socket.
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)
                raise RobotConnectionError(
                    f"sending to the Sunrise app at {self.address} failed: {error}") from error

    def _io_loop(self) -> None:
        backoff = self.reconnect_backoff_s[0]
        failures = 0
        if not self.connect_in_background:
            self._wake.wait()
        while not self._stop.is_set():
            self._wake.clear()
            with self._cond:
                self._state = ConnectionState.CONNECTING
            try:
                sock, reader = self._open()
            except RobotConfigurationError as error:
                self._note_refused(error)
                return
            except RobotError as error:
                failures += 1
                log = _LOG.warning if failures == 1 else _LOG.debug
                log("%s", error)
                with self._cond:
                    self._last_error = error
                    self._attempts += 1
                    self._state = ConnectionState.DISCONNECTED
                    self._cond.notify_all()
                if self.connect_in_background:
                    self._wake.wait(backoff)
                    backoff = min(2.0 * backoff, self.reconnect_backoff_s[1])
                else:
                    self._wake.wait()
                continue
            failures = 0
            backoff = self.reconnect_backoff_s[0]
            with self._cond:
                self._sock = sock
                self._last_error = None
                self._attempts += 1
                self.connections += 1
                self._state = ConnectionState.CONNECTED
                self._cond.notify_all()
            _LOG.info("connected to %s at %s", self.server_app, self.address)
            reason = self._serve(sock, reader)
            with self._cond:
                self._sock = None
                self._state = ConnectionState.DISCONNECTED
            self.fri_status = None   # not known until the next WELCOME
            self.robot_state = None
            with self._send_lock:
                sock.close()
            self._inbox.put(_Lost(reason))
            if not self._stop.is_set():
                _LOG.warning("connection to %s lost: %s", self.address, reason)
                if not self.connect_in_background:
                    self._wake.wait()
        with self._cond:
            self._state = ConnectionState.CLOSED
            self._cond.notify_all()

    def _note_refused(self, error: RobotConfigurationError) -> None:
        """Keep a final refusal; no attempt follows. The caller reports it (the bridge exits
        with it), so it is not logged here as well."""
        _LOG.debug("%s; not connecting again", error)
        with self._cond:
            self._refused = error
            self._attempts += 1
            self._state = ConnectionState.DISCONNECTED
            self._cond.notify_all()

    def _open(self) -> tuple[socket.socket, p.LineReader]:
        """Connect and shake hands within ``connect_timeout_s``."""
        deadline = time.monotonic() + self.connect_timeout_s
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_STREAM)
        except OSError as error:
            raise RobotConnectionError(
                f"cannot resolve the Sunrise app address {self.address}: {error}") from error
        family, kind, proto, _, sockaddr = infos[0]
        sock = socket.socket(family, kind, proto)
        try:
            self._connect(sock, sockaddr, deadline)
            sock.sendall(p.encode(p.Hello(secret=self._secret)))
            reader = p.LineReader()
            welcome = self._welcome(self._read_handshake_line(sock, reader, deadline))
            self.robot_application = RobotApplication(welcome.app, welcome.version)
            if welcome.fri is not None:
                self._note_fri(welcome.fri)
            self._note_robot_state(welcome.robot_state)
            return sock, reader
        except BaseException as error:
            sock.close()
            translated = self._open_error(error)
            if translated is None:
                raise
            raise translated from error

    def _connect(self, sock: socket.socket, sockaddr: _SocketAddress, deadline: float) -> None:
        """Non-blocking TCP connect, waited for until ``deadline``; then the socket options."""
        sock.setblocking(False)
        code = sock.connect_ex(sockaddr)
        if code not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK):
            raise OSError(code, os.strerror(code))
        if code != 0:
            self._wait_io(sock, deadline, writable=True, what="connection")
            code = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if code:
                raise OSError(code, os.strerror(code))
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(self.read_timeout_s)

    def _read_handshake_line(self, sock: socket.socket, reader: p.LineReader,
                             deadline: float) -> str:
        """The first line the server sends (its answer to HELLO)."""
        while True:
            line = reader.next_line()
            if line is not None:
                return line
            self._wait_io(sock, deadline, writable=False, what="WELCOME")
            data = sock.recv(_RECV_BYTES)
            if not data:
                raise RobotConnectionError(
                    f"the Sunrise app at {self.address} closed the connection during the "
                    f"handshake")
            reader.feed(data)

    def _welcome(self, line: str) -> p.Welcome:
        """The server's WELCOME of this protocol version (anything else is refused)."""
        return check_welcome(p.decode(line), line, self.address, self.secret_source)

    def _note_fri(self, fri: p.FriStatus) -> None:
        """Keep the robot's FRI session state; log it when it changes."""
        previous, self.fri_status = self.fri_status, fri
        if previous is not None and (previous.state, previous.quality, previous.text) == \
                (fri.state, fri.quality, fri.text):
            return
        log = _LOG.warning if fri.state == "error" else _LOG.info
        log("robot FRI session at %s: %s", self.address, fri.describe())

    def _note_robot_state(self, state: str, reason: str = "") -> None:
        """Keep the robot state (``ready``/``halted``); log a change and a new halt reason."""
        previous, self.robot_state = self.robot_state, state
        if state == "halted":
            if reason and reason != self._halted_reason:
                self._halted_reason = reason
                _LOG.warning("robot halted: %s (the Sunrise app at %s refuses trials until an "
                             "operator resumes it on the smartPAD)", reason, self.address)
            elif previous != "halted" and not reason and not self._halted_reason:
                _LOG.warning("the Sunrise app at %s is halted (resume on the smartPAD)",
                             self.address)
        elif previous == "halted":
            self._halted_reason = ""
            _LOG.info("the Sunrise app at %s was resumed: trials run again", self.address)

    def _open_error(self, error: BaseException) -> RobotError | None:
        """The backend error a failed connection attempt reports (None: ``error`` itself)."""
        if isinstance(error, RobotError):
            return None
        if isinstance(error, p.MalformedLineError):
            return RobotConnectionError(
                f"bad handshake from the Sunrise app at {self.address}: {error}")
        if isinstance(error, socket.timeout):
            return RobotTimeoutError(f"the Sunrise app at {self.address} did not answer in time")
        if isinstance(error, OSError):
            return RobotConnectionError(
                f"cannot reach the Sunrise app at {self.address}: {error.strerror or error}")
        return None

    def _wait_io(self, sock: socket.socket, deadline: float, writable: bool, what: str) -> None:
        """Wait until ``sock`` is readable/writable, polling the stop flag."""
        while True:
            if self._stop.is_set():
                raise RobotConnectionError(f"sunrise backend for {self.address} is closing")
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise RobotTimeoutError(
                    f"no {what} from the Sunrise app at {self.address} within "
                    f"{self.connect_timeout_s:g} s")
            timeout = min(remaining, _POLL_S)
            if writable:
                _, writers, failed = select.select([], [sock], [sock], timeout)
                ready = bool(writers or failed)
            else:
                readers, _, _ = select.select([sock], [], [], timeout)
                ready = bool(readers)
            if ready:
                return

    def _serve(self, sock: socket.socket, reader: p.LineReader) -> str:
        """Read and dispatch lines and send the heartbeat until the link fails or stop."""
        last_rx = time.monotonic()
        next_ping = last_rx
        self._drain_lines(reader)
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_ping:
                try:
                    self._send_bytes(p.encode(p.Ping(self._new_id()))
                                     + p.encode(p.StatusRequest(self._new_id())))
                except RobotConnectionError as error:
                    return str(error)
                next_ping = now + self.heartbeat_period_s
            if now - last_rx > self.read_timeout_s:
                return f"no data for {self.read_timeout_s:g} s (no complete valid line)"
            timeout = max(0.0, min(_POLL_S, next_ping - now, last_rx + self.read_timeout_s - now))
            try:
                readable = select.select([sock], [], [], timeout)[0]
                if not readable:
                    continue
                data = sock.recv(_RECV_BYTES)
            except (OSError, ValueError) as error:
                return f"receive failed: {error}"
            if not data:
                return "closed by the robot side"
            reader.feed(data)
            if self._drain_lines(reader):
                # Only complete, valid lines count as a live robot side (a trickle does not).
                last_rx = time.monotonic()
        return "backend closed"

    def _drain_lines(self, reader: p.LineReader) -> int:
        """Dispatch every complete line; return how many were valid."""
        valid = 0
        while True:
            try:
                line = reader.next_line()
            except p.MalformedLineError as error:
                self._protocol_error(error)
                continue
            if line is None:
                return valid
            try:
                message = p.decode(line)
            except p.MalformedLineError as error:
                self._protocol_error(error, line)
                continue
            valid += 1
            self._dispatch(message)

    def _protocol_error(self, error: p.MalformedLineError, line: str = "") -> None:
        self.protocol_errors += 1
        _LOG.warning("ignored bad line from %s: %s%s", self.address, error,
                     f" ({line[:60]!r})" if line else "")

    def _dispatch(self, message: p.Message) -> None:
        if isinstance(message, p.Ping):
            try:
                self._send_bytes(p.encode(p.Pong(message.request_id)))
            except RobotConnectionError as error:
                _LOG.warning("could not answer PING: %s", error)
            return
        if isinstance(message, (p.Pong, p.Ok)):
            return
        if isinstance(message, p.Status):
            self._note_fri(message.fri)
            self._note_robot_state(message.robot_state)
            return
        if isinstance(message, (p.Accepted, p.Wrench, p.Result, p.Error)):
            if message.request_id == self._active_rid and message.request_id != 0:
                self._inbox.put(message)
                return
            if isinstance(message, p.Error):
                _LOG.warning("error from %s: %s %s", self.address, message.code, message.text)
            self.stale_lines += 1
            return
        self._protocol_error(p.MalformedLineError(
            f"unexpected {type(message).__name__} from the robot side"))


def check_welcome(message: p.Message, line: str, address: str, secret_source: str) -> p.Welcome:
    """The robot's answer to ``HELLO`` as a ``WELCOME`` of this protocol version.

    :raises RobotConfigurationError: the secret or the protocol version was refused, or the
        ``WELCOME`` is of another version (final: retrying cannot help).
    :raises RobotConnectionError: any other refusal or answer.
    """
    if isinstance(message, p.Error):
        if message.code == "auth":
            raise RobotConfigurationError(
                f"the robot refused the shared secret from {secret_source} (the "
                f"Sunrise app at {address}; both sides need the same secret, "
                f"docs/sunrise_protocol.md 4.1)")
        if message.code == "version":
            raise RobotConfigurationError(
                f"the Sunrise app at {address} refused the handshake: version: "
                f"{message.text} (this PC speaks protocol {p.PROTOCOL_VERSION}: install "
                f"the matching robot application, sunrise/README.md)")
        raise RobotConnectionError(
            f"the Sunrise app at {address} refused the handshake: "
            f"{message.code}: {message.text}")
    if not isinstance(message, p.Welcome):
        raise RobotConnectionError(
            f"the Sunrise app at {address} answered HELLO with {line[:80]!r}")
    if message.version != p.PROTOCOL_VERSION:
        raise RobotConfigurationError(
            f"the Sunrise app at {address} speaks protocol {message.version}, "
            f"this client {p.PROTOCOL_VERSION} (install the matching robot application, "
            f"sunrise/README.md)")
    return message
