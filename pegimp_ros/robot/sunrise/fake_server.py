"""A TCP server speaking the Sunrise protocol, driven by the ``sim`` backend (for tests and demos).

It stands in for the robot-side Java application and follows the same rules
(``docs/sunrise_protocol.md``): handshake with the shared secret, one client at a time, one
trial slot released exactly once after its ``RESULT`` was written, a watchdog fed only by
complete valid lines, bounded sends (a writer thread; a stalled write or a full queue closes the
connection and aborts the trial), and the same answer to every line as the Java server. It binds
127.0.0.1 by default. Fault injection knobs (dropping the connection mid-trial, delays, garbage
and oversized lines, a silent handshake) are constructor options.
"""

from __future__ import annotations

import contextlib
import hmac
import logging
import math
import queue
import select
import socket
import threading
import time
from typing import Final

from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import BackendResult, TrialRequest, WrenchSample
from pegimp_ros.robot.errors import RobotError
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.fri_session import FakeFriSession, FriSessionOptions

_LOG = logging.getLogger(__name__)
_POLL_S: Final = 0.05
_FLUSH_SAMPLES: Final = 64
_SEND_QUEUE_ITEMS: Final = 4096
_SEND_BUFFER_BYTES: Final = 16384
#: Why a session ended when the client closed it (also logged when the server stops).
_CLIENT_CLOSED: Final = "closed by the client"
#: Garbage lines the server sends when ``garbage_every`` is set (malformed, not oversized).
GARBAGE_LINES: Final = (b"GARBAGE !!\n", b"W 1 not numbers at all\n", b"\xff\xfe\x00binary\n",
                        b"RESULT 1 maybe\n", b"\n")



def _check_options(protocol_version: int, rot_damping: str, delay_s: float,
                   resume_after_s: float | None, counts: dict[str, int | None],
                   timeouts: dict[str, float]) -> None:
    """The fake server's options, checked (ValueError naming the bad one)."""
    if protocol_version < 1:
        raise ValueError(f"protocol_version must be at least 1, got {protocol_version}")
    if rot_damping not in p.ROT_DAMPING_MODES:
        raise ValueError(f"rot_damping must be one of {', '.join(p.ROT_DAMPING_MODES)}")
    for label, value in counts.items():
        if value is not None and value < 1:
            raise ValueError(f"{label} must be at least 1, got {value}")
    if resume_after_s is not None and not (math.isfinite(resume_after_s)
                                           and resume_after_s >= 0.0):
        raise ValueError(f"resume_after_s must be finite and >= 0, got {resume_after_s}")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s must be finite and >= 0, got {delay_s}")
    for label, limit in timeouts.items():
        if not (math.isfinite(limit) and limit > 0.0):
            raise ValueError(f"{label} must be positive and finite, got {limit}")

class FakeSunriseServer:
    """In-process stand-in for the Sunrise Java application.

    Counters (read them from tests): ``received_trials`` (valid ``RUN`` lines that started a
    trial), ``received_invalid`` (``RUN`` lines refused ``invalid_parameters`` or
    ``bad_request``: not run), ``completed_trials``, ``aborts_received``, ``connections``
    (greeted clients), ``refused_handshakes`` (each logged as one warning: the client's address
    and the reason, never the secret), ``dropped_connections``, ``protocol_errors`` (bad lines
    from the client), ``pings``, ``max_concurrent_trials``.

    :param host: address to bind (loopback by default).
    :param port: port to bind; 0 picks a free one (see :attr:`port`).
    :param seed, time_scale, wrench_rate_hz: passed to :class:`SimBackend`.
    :param rot_damping: ``fixed`` or ``original``, reported with each result.
    :param secret: the shared secret clients must send in ``HELLO``; None reads it like the PC
        does (:func:`protocol.load_secret`: ``$PEGIMP_SUNRISE_SECRET_FILE`` or
        ``$PEGIMP_SUNRISE_SECRET``).
    :param drop_after_samples: close the connection after this many samples of a trial.
    :param delay_s: wait this long before handling each received line.
    :param garbage_every: send a malformed line after every N-th sample.
    :param oversized_every: send a line longer than the limit after every N-th sample.
    :param answer_handshake: False: accept connections but never answer ``HELLO``.
    :param client_timeout_s: no complete valid line for this long drops the client (and aborts
        its trial).
    :param handshake_timeout_s: limit from accepting to a complete ``HELLO``.
    :param write_timeout_s: a send that makes no progress for this long closes the connection.
    :param fri: the robot's FRI monitoring session (a fake FRI controller sending to the PC),
        reported in ``WELCOME`` and ``STATUS``; None: FRI not configured (state ``none``).
    :param halted: fault injection: start halted with this reason, as the robot application is
        after a motion error (``WELCOME``/``STATUS`` say ``halted``, every ``RUN`` is refused
        ``ERROR <id> halted <reason>``) until :meth:`resume`.
    :param resume_after_s: play the operator's resume this long after each halt (None: never).
    :param protocol_version: fault injection: speak another protocol version, as an older or
        newer robot application does (a client of any other version is refused ``version``).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, seed: int = 0,
                 time_scale: float = 0.0, wrench_rate_hz: float = 100.0,
                 rot_damping: str = "fixed", secret: str | None = None,
                 drop_after_samples: int | None = None,
                 delay_s: float = 0.0, garbage_every: int | None = None,
                 oversized_every: int | None = None, answer_handshake: bool = True,
                 client_timeout_s: float = 5.0, handshake_timeout_s: float = 10.0,
                 write_timeout_s: float = 2.0, app_name: str = "PegimpFakeSunrise",
                 fri: FriSessionOptions | None = None, halted: str | None = None,
                 resume_after_s: float | None = None,
                 protocol_version: int = p.PROTOCOL_VERSION) -> None:
        _check_options(protocol_version, rot_damping, delay_s, resume_after_s,
                       {"drop_after_samples": drop_after_samples, "garbage_every": garbage_every,
                        "oversized_every": oversized_every},
                       {"client_timeout_s": client_timeout_s,
                        "handshake_timeout_s": handshake_timeout_s,
                        "write_timeout_s": write_timeout_s})
        self._secret = (p.load_secret() if secret is None
                        else p.check_secret(secret, "the fake server's secret")).encode("ascii")
        self.host = host
        self._requested_port = port
        self.seed = seed
        self.time_scale = time_scale
        self.wrench_rate_hz = wrench_rate_hz
        self.rot_damping = rot_damping
        self.drop_after_samples = drop_after_samples
        self.delay_s = delay_s
        self.garbage_every = garbage_every
        self.oversized_every = oversized_every
        self.answer_handshake = answer_handshake
        self.client_timeout_s = client_timeout_s
        self.handshake_timeout_s = handshake_timeout_s
        self.write_timeout_s = write_timeout_s
        self.app_name = p.sanitize_token(app_name)
        self._zero_counters()
        self._sim = SimBackend(seed=seed, time_scale=time_scale, wrench_rate_hz=wrench_rate_hz)
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._slot_lock = threading.Lock()
        self._slot: _Trial | None = None
        self._running = 0
        self._session: _Session | None = None
        self._stopped = False
        self.fri = FakeFriSession(fri)
        self.resume_after_s = resume_after_s
        self.protocol_version = int(protocol_version)
        self._halted: str | None = None
        self._resume_timer: threading.Timer | None = None
        if halted is not None:
            self.halt(halted)

    # --- halted state ---------------------------------------------------------------------------
    @property
    def halted_reason(self) -> str | None:
        """Why every ``RUN`` is refused ``halted``; None while trials run."""
        return self._halted

    @property
    def robot_state(self) -> str:
        """``ready`` or ``halted``, as ``WELCOME`` and ``STATUS`` report it."""
        return "ready" if self._halted is None else "halted"

    def halt(self, reason: str) -> None:
        """Refuse every ``RUN`` with ``halted`` until :meth:`resume` (the operator)."""
        self._halted = p.sanitize_text(reason) or "halted"
        _LOG.warning("fake robot halted: %s", self._halted)
        if self.resume_after_s is not None:
            timer = threading.Timer(self.resume_after_s, self.resume)
            timer.daemon = True
            self._resume_timer = timer
            timer.start()

    def resume(self) -> None:
        """The operator's resume on the smartPAD: trials run again."""
        if self._halted is not None:
            _LOG.info("fake robot resumed after: %s", self._halted)
        self._halted = None

    def _zero_counters(self) -> None:
        self.received_trials = 0
        self.received_invalid = 0
        self.completed_trials = 0
        self.aborts_received = 0
        self.connections = 0
        self.refused_handshakes = 0
        self.dropped_connections = 0
        self.protocol_errors = 0
        self.pings = 0
        self.max_concurrent_trials = 0
        #: Outcome names of completed trials by trial id, in order of completion.
        self.outcomes: dict[int, str] = {}

    # --- lifecycle ------------------------------------------------------------------------------
    def start(self) -> FakeSunriseServer:
        """Bind, listen and serve in a background thread; returns ``self``."""
        if self._listener is not None:
            raise RuntimeError("server already started")
        if self._stopped:
            raise RuntimeError("a stopped server cannot be restarted; create a new one")
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self._requested_port))
            listener.listen(8)
        except OSError:
            listener.close()
            raise
        self._listener = listener
        self._thread = threading.Thread(target=self._serve_forever, daemon=True,
                                        name=f"fake-sunrise-{self.port}")
        self._thread.start()
        self.fri.open()   # after the listener: HELLO is answered whatever FRI does
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop serving, abort a running trial and close every socket (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self._stop.set()
        if self._resume_timer is not None:
            self._resume_timer.cancel()
        self.fri.close()
        self._sim.abort()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                _LOG.warning("fake Sunrise server thread did not stop within %g s", timeout_s)
        session = self._session
        if session is not None:
            session.close("server stopped")
            session.join(timeout_s)
        trial = self._slot
        if trial is not None:
            trial.thread.join(timeout_s)
        if self._listener is not None:
            self._listener.close()
        self._sim.close()

    close = stop

    def __enter__(self) -> FakeSunriseServer:
        return self.start() if self._listener is None else self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def port(self) -> int:
        """The bound port (useful with ``port=0``)."""
        if self._listener is None:
            raise RuntimeError("server not started")
        return int(self._listener.getsockname()[1])

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    @property
    def trial_running(self) -> bool:
        """True while a trial owns the slot."""
        return self._slot is not None

    # --- accept loop ----------------------------------------------------------------------------
    def _serve_forever(self) -> None:
        assert self._listener is not None
        listener = self._listener
        while not self._stop.is_set():
            try:
                readable = select.select([listener], [], [], _POLL_S)[0]
            except (OSError, ValueError):
                break
            if not readable:
                continue
            try:
                incoming, peer = listener.accept()
            except OSError:
                continue
            current = self._session
            if current is not None and not (current.closed or current.ending):
                self._reject_second_client(incoming)
                continue
            self._session = _Session(self, incoming, f"{peer[0]}:{peer[1]}")
            self._session.start()

    def _reject_second_client(self, incoming: socket.socket) -> None:
        try:
            incoming.settimeout(1.0)
            incoming.sendall(p.encode(p.Error(0, "busy", "another client is connected")))
        except OSError:
            pass
        finally:
            incoming.close()

    # --- slot -----------------------------------------------------------------------------------
    def _claim_slot(self, trial: _Trial) -> bool:
        with self._slot_lock:
            owner = self._slot
            if owner is None:
                self._slot = trial
                return True
        # A trial that only writes its RESULT frees the slot within the write timeout.
        if owner.finishing.is_set():
            owner.released.wait(self.write_timeout_s + 0.5)
        with self._slot_lock:
            if self._slot is None:
                self._slot = trial
                return True
        return False

    def _release_slot(self, trial: _Trial) -> None:
        with self._slot_lock:
            if self._slot is trial:
                self._slot = None
        trial.released.set()

    def _check_hello(self, line: str) -> p.Error | None:
        """None if ``line`` is a valid HELLO with the secret, else the refusal."""
        if not p._PRINTABLE.match(line):
            return p.Error(0, "handshake", "control or non-ASCII character")
        fields = line.split(" ")
        if fields[0] != "HELLO" or not 3 <= len(fields) <= 4:
            return p.Error(0, "handshake", "expected HELLO pegimp <version> <secret>")
        if fields[1] != p.CLIENT_APP or fields[2] != str(self.protocol_version):
            return p.Error(0, "version", f"this server speaks {p.CLIENT_APP} protocol "
                                         f"{self.protocol_version}")
        offered = fields[3].encode("ascii") if len(fields) == 4 else b""
        if not hmac.compare_digest(offered, self._secret):
            return p.Error(0, "auth", "wrong or missing secret")
        return None

    # --- trial ----------------------------------------------------------------------------------
    def _run_trial(self, trial: _Trial) -> None:
        with self._slot_lock:
            self._running += 1
            self.max_concurrent_trials = max(self.max_concurrent_trials, self._running)
        try:
            self._run_trial_body(trial)
        finally:
            with self._slot_lock:
                self._running -= 1
            trial.finishing.set()
            self._release_slot(trial)  # the only place the slot is freed, by its owner

    def _run_trial_body(self, trial: _Trial) -> None:
        session, run = trial.session, trial.run
        rid = run.request_id
        stream = _WrenchStream(self, trial)
        request = TrialRequest(run.trial_id, run.peg, run.parameters, run.timeout_s)
        if trial.abort.is_set():
            return  # the session ended before the motion started: nothing runs
        try:
            report: BackendResult = self._sim.run_trial(request, stream.on_wrench)
        except RobotError as error:
            stream.flush()
            trial.finishing.set()
            session.send(p.encode(p.Error(rid, "internal", p.sanitize_text(str(error)))),
                         wait_s=self.write_timeout_s)
            return
        stream.flush()
        trial.finishing.set()
        if stream.broken or session.closed:
            return
        outcome = report.outcome
        self.completed_trials += 1
        self.outcomes[run.trial_id] = outcome.name.lower()
        session.send(p.encode(p.Result(
            request_id=rid, outcome=outcome.name.lower(),
            insertion_depth_m=report.insertion_depth_m, final_z_m=report.final_z_m,
            duration_s=report.duration_s, samples=stream.sent, rot_damping=self.rot_damping,
            break_condition=_break_condition(report),
            detail=p.sanitize_text(f"sim seed {self.seed}: {report.detail}"))),
            wait_s=self.write_timeout_s)


def _break_condition(report: BackendResult) -> str:
    """The RESULT's break condition: what ended the insertion."""
    if report.outcome is Outcome.ABORTED:
        return "timeout" if report.detail.startswith("timeout") else "abort"
    if "force limit" in report.detail:
        return "insert_force_55N"
    return "none"  # the insertion ran its full path


class _WrenchStream:
    """Streams one trial's wrench samples to its session in batches, with the injected faults."""

    def __init__(self, server: FakeSunriseServer, trial: _Trial) -> None:
        self.server = server
        self.trial = trial
        #: Samples written to the session.
        self.sent = 0
        #: True once the session failed or was dropped on purpose: nothing more is sent.
        self.broken = False
        self._pending: list[bytes] = []
        self._pending_samples = 0

    def flush(self) -> None:
        if self._pending and not self.broken:
            if self.trial.session.send(b"".join(self._pending)):
                self.sent += self._pending_samples
            else:
                self.broken = True
                self.server._sim.abort()
        self._pending.clear()
        self._pending_samples = 0

    def on_wrench(self, sample: WrenchSample) -> None:
        server, session = self.server, self.trial.session
        if self.broken or self.trial.abort.is_set():
            server._sim.abort()
            return
        self._pending.append(p.encode(p.Wrench(self.trial.run.request_id, sample)))
        self._pending_samples += 1
        count = self.sent + self._pending_samples
        if server.garbage_every and count % server.garbage_every == 0:
            self._pending.append(
                GARBAGE_LINES[(count // server.garbage_every) % len(GARBAGE_LINES)])
        if server.oversized_every and count % server.oversized_every == 0:
            self._pending.append(b"W " + b"9" * (2 * p.MAX_LINE_BYTES) + b"\n")
        if server.drop_after_samples is not None and count >= server.drop_after_samples:
            self.flush()
            session.flush(server.write_timeout_s)
            self.broken = True
            server.dropped_connections += 1
            session.close("dropped on purpose (fault injection)")
            server._sim.abort()
            return
        if server.time_scale > 0.0 or len(self._pending) >= _FLUSH_SAMPLES:
            self.flush()


class _SessionEnd(Exception):
    """Ends a session from inside its reader, with the reason to log."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class _Trial:
    """One accepted trial; owns the slot from acceptance until its RESULT was written."""

    def __init__(self, server: FakeSunriseServer, session: _Session, run: p.RunTrial) -> None:
        self.session = session
        self.run = run
        self.abort = threading.Event()
        self.finishing = threading.Event()
        self.released = threading.Event()
        self.thread = threading.Thread(target=server._run_trial, args=(self,), daemon=True,
                                       name=f"fake-sunrise-trial-{run.trial_id}")


class _Session:
    """One connected client: a reader thread (this object) and a writer thread."""

    def __init__(self, server: FakeSunriseServer, sock: socket.socket, peer: str) -> None:
        self.server = server
        self.sock = sock
        #: The client's address, ``host:port``.
        self.peer = peer
        self.closed = False
        #: Set before a handshake refusal is written: the server takes the next client at once.
        self.ending = False
        self._close_lock = threading.Lock()
        self._queue: queue.Queue[tuple[bytes, threading.Event | None]] = queue.Queue(
            _SEND_QUEUE_ITEMS)
        self._write_started: float | None = None
        self.trial: _Trial | None = None
        self._reader = threading.Thread(target=self._read_loop, daemon=True,
                                        name="fake-sunrise-session")
        self._writer = threading.Thread(target=self._write_loop, daemon=True,
                                        name="fake-sunrise-writer")

    def start(self) -> None:
        self._writer.start()
        self._reader.start()

    def join(self, timeout_s: float) -> None:
        self._reader.join(timeout_s)
        self._writer.join(timeout_s)

    # --- sending --------------------------------------------------------------------------------
    def send(self, data: bytes, wait_s: float | None = None) -> bool:
        """Queue ``data`` without blocking (``wait_s``: then wait until written); False and the
        session closes when the queue is full."""
        if self.closed:
            return False
        if wait_s is None:
            return self._enqueue(data, None)
        done = threading.Event()
        return self._enqueue(data, done) and done.wait(wait_s + 0.5) and not self.closed

    def _enqueue(self, data: bytes, done: threading.Event | None) -> bool:
        try:
            self._queue.put_nowait((data, done))
        except queue.Full:
            self.close("send queue full (the client stopped reading)")
            return False
        return True

    def flush(self, wait_s: float) -> bool:
        return self.send(b"", wait_s=wait_s)

    def _write_loop(self) -> None:
        batch: list[tuple[bytes, threading.Event | None]] = []
        try:
            while not self.closed:
                try:
                    first = self._queue.get(timeout=_POLL_S)
                except queue.Empty:
                    continue
                batch = [first]
                size = len(first[0])
                while size < 8192:
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        break
                    batch.append(item)
                    size += len(item[0])
                data = b"".join(item[0] for item in batch)
                self._write_started = time.monotonic()
                if data:
                    self.sock.sendall(data)
                self._write_started = None
                for _, done in batch:
                    if done is not None:
                        done.set()
                batch = []
        except OSError as error:
            self.close(f"send failed: {error}")
        finally:
            self._write_started = None
            for _, done in batch:
                if done is not None:
                    done.set()
            while True:
                try:
                    _, done = self._queue.get_nowait()
                except queue.Empty:
                    break
                if done is not None:
                    done.set()

    def close(self, reason: str) -> None:
        """End the session once: abort its trial, close the socket (unblocks both threads)."""
        with self._close_lock:
            if self.closed:
                return
            self.closed = True
        trial = self.trial
        if trial is not None:
            trial.abort.set()
            if self.server._slot is trial:
                self.server._sim.abort()
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()
        _LOG.info("client session ended: %s", reason)

    # --- reading --------------------------------------------------------------------------------
    def _read_loop(self) -> None:
        reason = _CLIENT_CLOSED
        try:
            self._configure_socket()
            self._serve_client()
        except _SessionEnd as end:
            reason = end.reason
        finally:
            self.close(reason)

    def _configure_socket(self) -> None:
        try:
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _SEND_BUFFER_BYTES)
            # The timeout bounds every sendall of the writer; reads wait in select instead.
            self.sock.settimeout(self.server.write_timeout_s)
        except OSError as error:  # closed meanwhile (server stopping)
            raise _SessionEnd(f"socket setup failed: {error}") from error

    def _serve_client(self) -> None:
        """Read and answer lines until the client leaves, the server stops or a watchdog fires
        (then :class:`_SessionEnd` says why)."""
        server = self.server
        reader = p.LineReader()
        started = time.monotonic()
        greeted = False
        last_valid = started
        while not self.closed and not server._stop.is_set():
            data = self._receive()
            if data == b"":
                return
            if data:
                reader.feed(data)
            if not greeted:
                greeted_at = self._read_hello(reader)
                if greeted_at is not None:
                    greeted, last_valid = True, greeted_at
            if greeted:
                valid_at = self._read_requests(reader)
                if valid_at is not None:
                    last_valid = valid_at
            self._check_watchdogs(started, greeted, last_valid)

    def _receive(self) -> bytes | None:
        """What arrived within one poll period: None when nothing, ``b""`` when the client
        closed the connection."""
        try:
            ready = select.select([self.sock], [], [], _POLL_S)[0]
            return self.sock.recv(65536) if ready else None
        except (OSError, ValueError) as error:
            raise _SessionEnd(f"receive failed: {error}") from error

    def _read_hello(self, reader: p.LineReader) -> float | None:
        """Answer the handshake from the lines received so far: when the client was greeted,
        or None while no valid ``HELLO`` has come."""
        server = self.server
        while not self.closed:
            try:
                line = reader.next_line()
            except p.MalformedLineError as error:
                self._refuse_handshake(p.Error(0, "handshake", str(error)))
                raise _SessionEnd("bad first line") from error
            if line is None:
                return None
            if not server.answer_handshake:
                continue
            refusal = server._check_hello(line)
            if refusal is not None:
                self._refuse_handshake(refusal)
                raise _SessionEnd(f"handshake refused: {refusal.code}")
            server.connections += 1
            greeted_at = time.monotonic()
            self.send(p.encode(p.Welcome(server.app_name, server.protocol_version,
                                         server.fri.status(), server.robot_state)))
            return greeted_at
        return None

    def _refuse_handshake(self, refusal: p.Error) -> None:
        """Send the one refusal line and log it (the client's address and the reason; never
        what the client sent, which may be a secret)."""
        server = self.server
        self.ending = True
        _LOG.warning("refused the handshake of %s: %s: %s", self.peer, refusal.code,
                     refusal.text)
        self.send(p.encode(refusal), wait_s=server.write_timeout_s)
        server.refused_handshakes += 1

    def _read_requests(self, reader: p.LineReader) -> float | None:
        """Answer the complete lines received so far: when the last valid one was handled, or
        None when there was none."""
        server = self.server
        valid_at: float | None = None
        while not self.closed:
            try:
                line = reader.next_line()
            except p.MalformedLineError as error:
                server.protocol_errors += 1
                code = "line_too_long" if isinstance(error, p.LineTooLongError) \
                    else "bad_request"
                self.send(p.encode(p.Error(0, code, p.sanitize_text(str(error)))))
                continue
            if line is None:
                break
            if server.delay_s > 0.0 and server._stop.wait(server.delay_s):
                raise _SessionEnd(_CLIENT_CLOSED)
            if self._handle(line):
                valid_at = time.monotonic()
        return valid_at

    def _check_watchdogs(self, started: float, greeted: bool, last_valid: float) -> None:
        """:raises _SessionEnd: no HELLO in time, the client silent too long, or a send stuck."""
        server = self.server
        now = time.monotonic()
        if not greeted and now - started > server.handshake_timeout_s:
            self._refuse_handshake(p.Error(
                0, "handshake", f"no HELLO within {server.handshake_timeout_s:g} s"))
            raise _SessionEnd("no HELLO in time")
        if greeted and now - last_valid > server.client_timeout_s:
            reason = f"no valid line from the client for {server.client_timeout_s:g} s"
            _LOG.warning("%s; dropping it", reason)
            raise _SessionEnd(reason)
        started_write = self._write_started
        if started_write is not None and now - started_write > server.write_timeout_s:
            raise _SessionEnd(f"a send blocked for more than {server.write_timeout_s:g} s "
                              f"(the client stopped reading)")

    def _handle(self, line: str) -> bool:
        """Answer one line; True if it was a valid request (it feeds the watchdog)."""
        server = self.server
        try:
            message = p.decode_request(line)
        except p.InvalidParametersError as error:
            server.received_invalid += 1
            self.send(p.encode(p.Error(error.request_id, "invalid_parameters",
                                       p.sanitize_text(str(error)))))
            return True
        except p.MalformedLineError as error:
            if line.startswith("RUN "):
                server.received_invalid += 1
            server.protocol_errors += 1
            self.send(p.encode(p.Error(error.request_id, "bad_request",
                                       p.sanitize_text(str(error)))))
            return False
        if isinstance(message, p.Ping):
            server.pings += 1
            self.send(p.encode(p.Pong(message.request_id)))
        elif isinstance(message, p.StatusRequest):
            self.send(p.encode(p.Status(message.request_id, server.fri.status(),
                                        server.robot_state)))
        elif isinstance(message, p.Abort):
            server.aborts_received += 1
            self.send(p.encode(p.Ok(message.request_id)))
            trial = self.trial
            if trial is not None and trial.run.request_id == message.run_id \
                    and server._slot is trial:
                trial.abort.set()
                server._sim.abort()
        elif isinstance(message, p.RunTrial):
            halted = server.halted_reason
            if halted is not None:
                self.send(p.encode(p.Error(message.request_id, "halted", halted)))
                return True
            trial = _Trial(server, self, message)
            if not server._claim_slot(trial):
                self.send(p.encode(p.Error(message.request_id, "busy",
                                           "a trial is already running")))
                return True
            server.received_trials += 1
            self.trial = trial
            # Answered here, in request order: nothing of a later line overtakes ACCEPTED.
            self.send(p.encode(p.Accepted(message.request_id, message.trial_id)))
            if self.closed:
                trial.abort.set()
            trial.thread.start()
        return True
