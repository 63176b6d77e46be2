"""FRI monitor client: answers every monitoring message in its own thread, never commands.

The controller sends first; the client is the UDP server (port 30200 by default) and replies to
the sender. Each reply carries ``messageIdentifier = 0x34001``, an own incrementing sequence
counter and the received counter reflected, in the received message's framing. The client
answers every ``receiveMultiplier``-th message, as the FRI SDK does.

Monitor mode only: in MONITORING_WAIT/READY the reply is the header (plus, for 1.x, the echo of
``commandedJointPosition`` that the 1.x SDK sends by default and the controller ignores while
monitoring). In COMMANDING_WAIT/ACTIVE the monitor sends nothing: a monitor has no motion to
command, so the controller's own quality check aborts any overlay started by mistake.

The framing (bare 1.x/2.5 or framed 2.7) is detected from the first valid message and then
held for the session: a datagram in the other framing counts as a decode error (a controller
never switches version mid-session). After ``relock_after_s`` without a valid message a new
session may use another version.

The loop never waits on anything but its socket (timeout ``poll_s``); consumers read samples
through a non-blocking callback or :meth:`FriMonitor.latest`.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Final

from pegimp_ros.robot.fri.codec import (
    MAX_DATAGRAM_BYTES,
    FriDecodeError,
    FriSample,
    FriVersion,
    SessionState,
    decode_monitoring,
    encode_command,
)
from pegimp_ros.robot.fri.fri_messages_pb2 import FRIMonitoringMessage

DEFAULT_PORT: Final = 30200
SampleCallback = Callable[[FriSample], None]


@dataclass(frozen=True)
class MonitorStats:
    """Counters of one monitor run (a consistent snapshot)."""

    received: int = 0
    replied: int = 0
    #: Datagrams that were not FRI monitoring messages (garbage, wrong framing or version).
    decode_errors: int = 0
    #: Messages in COMMANDING states that got no reply on purpose.
    refused_commanding: int = 0
    #: Incoming sequence counters skipped (lost or reordered on the way in).
    missed_incoming: int = 0
    #: Incoming counters at or below the last one (duplicated or reordered).
    out_of_order: int = 0
    last_error: str = ""
    version: FriVersion | None = None
    session_state: SessionState | None = None
    peer: tuple[str, int] | None = None
    #: Last few reply latencies (receive to send), seconds.
    reply_latencies_s: tuple[float, ...] = field(default=(), repr=False)


@dataclass
class _Link:
    """What the reply loop remembers between datagrams of one controller session."""

    #: Sequence counter of our own command messages.
    own_counter: int = 0
    #: Monitoring messages since the last reply (reply every ``receive_multiplier``).
    since_reply: int = 0
    #: Sequence counter of the last in-order datagram (None: none yet in this session).
    last_incoming: int | None = None
    #: Framing of the session (None: not locked yet).
    framed: bool | None = None
    #: ``time.perf_counter()`` of the last valid datagram.
    last_valid: float = 0.0

    def count_sequence(self, counter: int) -> tuple[int, int]:
        """``(missed, out_of_order)`` for a datagram with sequence ``counter``."""
        missed = out_of_order = 0
        if self.last_incoming is not None:
            step = (counter - self.last_incoming) & 0xFFFFFFFF
            if step == 0 or step > 0x7FFFFFFF:
                out_of_order = 1
            else:
                missed = step - 1
        if not out_of_order:
            self.last_incoming = counter
        return missed, out_of_order


class FriMonitor:
    """A monitor-only FRI client bound to ``host:port`` (loopback by default)."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 on_sample: SampleCallback | None = None, poll_s: float = 0.1,
                 keep_latencies: int = 0, relock_after_s: float = 1.0) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f"port {port} is not a UDP port")
        self._host = host
        self._port = port
        self._on_sample = on_sample
        self._poll_s = poll_s
        self._keep_latencies = keep_latencies
        self._relock_after_s = relock_after_s
        self._lock = threading.Lock()
        self._stats = MonitorStats()
        self._latencies: list[float] = []
        self._latest: FriSample | None = None
        self._latest_time = 0.0
        self._stop = threading.Event()
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> FriMonitor:
        """Bind the socket and start the reply thread; raises OSError when the port is taken."""
        if self._socket is not None or self._closed:
            raise RuntimeError("an FriMonitor starts once")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self._host, self._port))
            sock.settimeout(self._poll_s)
        except OSError:
            sock.close()
            raise
        self._socket = sock
        self._thread = threading.Thread(target=self._loop, name="fri-monitor", daemon=True)
        self._thread.start()
        return self

    @property
    def address(self) -> tuple[str, int]:
        """The bound address (the real port when constructed with port 0)."""
        if self._socket is None:
            return self._host, self._port
        host, port = self._socket.getsockname()[:2]
        return host, port

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close the socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._socket is not None:
            self._socket.close()

    def __enter__(self) -> FriMonitor:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- readers --------------------------------------------------------------------------
    def stats(self) -> MonitorStats:
        with self._lock:
            return replace(self._stats, reply_latencies_s=tuple(self._latencies))

    def latest(self) -> tuple[FriSample | None, float]:
        """The newest sample and its receive time (``time.monotonic``), or ``(None, 0)``."""
        with self._lock:
            return self._latest, self._latest_time

    # -- the reply loop -------------------------------------------------------------------
    def _loop(self) -> None:
        sock = self._socket
        assert sock is not None
        link = _Link()
        while not self._stop.is_set():
            try:
                datagram, peer = sock.recvfrom(MAX_DATAGRAM_BYTES)
            except TimeoutError:
                continue
            except OSError as error:
                if self._stop.is_set():
                    return
                self._note_error(f"receive failed: {error}")
                continue
            received_at = time.perf_counter()
            decoded = self._decode(datagram, received_at, link)
            if decoded is None:
                continue
            message, version = decoded
            sample = FriSample.from_message(message, version)
            missed, out_of_order = link.count_sequence(sample.sequence_counter)
            refused = int(sample.session_state.commanding)
            latency = self._reply(sock, peer, sample, link, received_at)
            self._record(sample, peer, missed, out_of_order, refused, latency)
            self._deliver(sample)

    def _decode(self, datagram: bytes, received_at: float,
                link: _Link) -> tuple[FRIMonitoringMessage, FriVersion] | None:
        """The datagram's message and version, or None (counted) when it is no valid one or
        switches framing inside a session; a valid one (re)locks the link."""
        try:
            message, version = decode_monitoring(datagram)
            if link.framed is not None and version.framed != link.framed and \
                    received_at - link.last_valid < self._relock_after_s:
                raise FriDecodeError(
                    f"FRI {version.value} datagram in a session of framing "
                    f"{'2.7' if link.framed else '1.x/2.5'}")
        except FriDecodeError as error:
            with self._lock:
                self._stats = replace(self._stats, received=self._stats.received + 1,
                                      decode_errors=self._stats.decode_errors + 1,
                                      last_error=str(error))
            return None
        if link.framed is None or received_at - link.last_valid >= self._relock_after_s:
            link.last_incoming = None
        link.framed = version.framed
        link.last_valid = received_at
        return message, version

    def _reply(self, sock: socket.socket, peer: tuple[str, int], sample: FriSample, link: _Link,
               received_at: float) -> float | None:
        """Answer a monitoring-only sample every ``receive_multiplier`` messages; the reply's
        latency in seconds, or None when no reply was sent (commanding states get none)."""
        if sample.session_state.commanding:
            link.since_reply = 0
            return None
        if sample.session_state is SessionState.IDLE:
            return None
        link.since_reply += 1
        if link.since_reply < max(1, sample.receive_multiplier):
            return None
        link.since_reply = 0
        link.own_counter += 1
        version = sample.version
        echo = (sample.commanded_position
                if version is FriVersion.V1 and sample.commanded_position else None)
        reply = encode_command(link.own_counter, sample.sequence_counter, version, echo)
        try:
            sock.sendto(reply, peer)
        except OSError as error:
            self._note_error(f"send failed: {error}")
            return None
        return time.perf_counter() - received_at

    def _record(self, sample: FriSample, peer: tuple[str, int], missed: int, out_of_order: int,
                refused: int, latency: float | None) -> None:
        """Count one valid datagram and keep it as the latest sample."""
        with self._lock:
            stats = self._stats
            self._stats = replace(
                stats, received=stats.received + 1,
                replied=stats.replied + int(latency is not None),
                refused_commanding=stats.refused_commanding + refused,
                missed_incoming=stats.missed_incoming + missed,
                out_of_order=stats.out_of_order + out_of_order,
                version=sample.version, session_state=sample.session_state, peer=peer,
                last_error=("refused to reply in " + sample.session_state.name
                            if refused else stats.last_error))
            if latency is not None and self._keep_latencies:
                self._latencies.append(latency)
                if len(self._latencies) > self._keep_latencies:
                    del self._latencies[:len(self._latencies) - self._keep_latencies]
            self._latest = sample
            self._latest_time = time.monotonic()

    def _deliver(self, sample: FriSample) -> None:
        if self._on_sample is None:
            return
        try:
            self._on_sample(sample)
        except Exception as error:  # noqa: BLE001 - a consumer's bug must not stop the replies
            self._note_error(f"sample callback failed: {error!r}")

    def _note_error(self, message: str) -> None:
        with self._lock:
            self._stats = replace(self._stats, last_error=message)
