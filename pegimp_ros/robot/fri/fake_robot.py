"""A fake FRI controller: monitoring messages from a joint trajectory, graded replies, faults.

Session state machine (what the controller does for a monitoring session):
IDLE -> MONITORING_WAIT when started; MONITORING_WAIT <-> MONITORING_READY as the connection
quality reaches GOOD or falls below it; with ``command_after_s`` set, READY -> COMMANDING_WAIT
-> COMMANDING_ACTIVE (as when a motion with an FRI overlay starts; only for testing clients);
COMMANDING_WAIT -> COMMANDING_ACTIVE once the client's replies carry joint positions;
a commanding session whose quality falls below GOOD falls back to MONITORING_WAIT (overlay
aborted). :meth:`FakeFriRobot.stop` ends in IDLE.

Quality rule (this fake's documented approximation of the controller): every message sent is
graded once the next one is due. It is *on time* when a reply reflecting its sequence counter
arrived before the next send; *late* when such a reply came after that; *wrong* when the reply
reflected another counter; *missing* otherwise (replies expected only on every
``receive_multiplier``-th message). Over the last ``window`` graded messages (default: those of
the last 100 ms, at least 10) the share of on-time replies gives EXCELLENT at 100 %, GOOD at
>= 95 %, FAIR at >= 80 %, else POOR. The window starts empty, so a session starts POOR and
reaches EXCELLENT after one full window of good replies.
"""

from __future__ import annotations

import contextlib
import math
import random
import socket
import threading
import time
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final, cast

from pegimp_ros.robot.fri import fri_messages_pb2 as pb
from pegimp_ros.robot.fri.codec import (
    MAX_DATAGRAM_BYTES,
    MONITORING_MESSAGE_ID,
    NUM_JOINTS,
    FriDecodeError,
    FriVersion,
    Quality,
    SessionState,
    decode_command,
    encode_monitoring,
)

SEND_PERIODS_MS: Final = (1, 2, 5, 10)
#: The TrainingApp's start configuration q0, rad.
Q0_RAD: Final = tuple(math.radians(d) for d in (-42.91, 84.58, 1.0, -71.79, 80.35, 35.83, -11.6))


@dataclass(frozen=True)
class JointState:
    """What the fake robot measures at one instant."""

    position: tuple[float, ...]
    torque: tuple[float, ...]
    external_torque: tuple[float, ...]
    #: Fx, Fy, Fz, Tx, Ty, Tz at the flange (sent only in 2.7).
    external_force: tuple[float, ...] = (0.0,) * 6


Trajectory = Callable[[float], JointState]


def sim_trial_trajectory(duration_s: float = 12.0) -> Trajectory:
    """A trial-shaped joint trajectory around q0: approach, insertion dip, hold, lift, repeat.

    Small smooth joint motions (a few degrees) with gravity-like measured torques; during the
    insertion phase a flange wrench (up to -55 N along z plus the 0.6 Nm, 4.5 Hz sine overlay)
    whose external joint torques are consistent with it (``J(q)^T F``); periodic with
    ``duration_s``.
    """
    from pegimp_ros.robot.fri.wrench import flange_jacobian

    amplitudes = (0.05, 0.08, 0.02, -0.1, 0.03, 0.06, 0.04)
    gravity = (0.0, 38.0, 1.5, -17.0, 0.8, 2.5, 0.1)

    def at(t: float) -> JointState:
        s = (t % duration_s) / duration_s
        dip = math.sin(math.pi * s) ** 2
        position = tuple(q + a * dip for q, a in zip(Q0_RAD, amplitudes))
        contact = max(0.0, math.sin(2.0 * math.pi * (s - 0.4) / 0.4)) if 0.4 <= s < 0.6 else 0.0
        force = (0.0, 0.0, -55.0 * contact, 0.0, 0.0,
                 0.6 * math.sin(2 * math.pi * 4.5 * t) * contact)
        if contact:
            external = tuple(float(v) for v in flange_jacobian(position).T @ force)
        else:
            external = (0.0,) * NUM_JOINTS
        torque = tuple(g * math.cos(q) + e for g, q, e in zip(gravity, position, external))
        return JointState(position, torque, external, force)

    return at


@dataclass
class Faults:
    """Faults injected on the controller's sends (probabilities per message)."""

    loss: float = 0.0
    delay_ms: float = 0.0
    delay_probability: float = 0.0
    reorder: float = 0.0
    wrong_version: float = 0.0
    garbage: float = 0.0
    seed: int = 0


@dataclass
class RobotStats:
    sent: int = 0
    dropped: int = 0
    garbage_sent: int = 0
    replies: int = 0
    on_time: int = 0
    late: int = 0
    wrong: int = 0
    missing: int = 0
    reply_errors: int = 0
    states_seen: list[str] = field(default_factory=list)
    qualities_seen: list[str] = field(default_factory=list)
    last_reply_error: str = ""
    #: Graded cycles per quality since the session first reached GOOD.
    quality_cycles: dict[str, int] = field(default_factory=dict)
    #: Graded cycles without an on-time reply since the session first reached GOOD.
    missing_after_good: int = 0


class FakeFriRobot:
    """Sends monitoring messages to ``client`` from its own thread; grades the replies."""

    def __init__(self, client: tuple[str, int] = ("127.0.0.1", 30200),
                 send_period_ms: int = 5, version: FriVersion = FriVersion.V1,
                 trajectory: Trajectory | None = None, receive_multiplier: int = 1,
                 faults: Faults | None = None, command_after_s: float | None = None,
                 bind: tuple[str, int] = ("127.0.0.1", 0), window: int | None = None,
                 keep_datagrams: int = 0) -> None:
        if send_period_ms not in SEND_PERIODS_MS:
            raise ValueError(f"send period {send_period_ms} ms is not one of "
                             f"{', '.join(map(str, SEND_PERIODS_MS))}")
        if version is FriVersion.BARE:
            raise ValueError("choose 1.x, 2.5 or 2.7")
        if receive_multiplier < 1:
            raise ValueError("receive multiplier must be >= 1")
        self.client = client
        self.period_s = send_period_ms / 1000.0
        self.send_period_ms = send_period_ms
        self.version = version
        self.trajectory = trajectory or sim_trial_trajectory()
        self.receive_multiplier = receive_multiplier
        self.faults = faults or Faults()
        self.command_after_s = command_after_s
        self.window = window or max(10, int(round(100 / send_period_ms)))
        self.stats = RobotStats()
        #: The first ``keep_datagrams`` monitoring messages sent and replies received (raw).
        self.keep_datagrams = keep_datagrams
        self.sent_datagrams: list[bytes] = []
        self.reply_datagrams: list[bytes] = []
        self.state = SessionState.IDLE
        self.quality = Quality.POOR
        self._rng = random.Random(self.faults.seed)
        self._grades: deque[bool] = deque(maxlen=self.window)
        self._pending: dict[int, float] = {}   # counter -> send time, awaiting a reply
        self._answered: set[int] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind(bind)
            self._socket.settimeout(0.0005)
        except OSError:
            self._socket.close()
            raise
        self._thread: threading.Thread | None = None
        self._closed = False
        self._held: list[tuple[float, bytes]] = []   # delayed datagrams (due time, bytes)
        self._reorder_slot: bytes | None = None

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> FakeFriRobot:
        self._set_state(SessionState.MONITORING_WAIT)
        self._thread = threading.Thread(target=self._loop, name="fake-fri", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> RobotStats:
        """Stop the thread, send one IDLE message if started, close the socket (idempotent)."""
        if not self._closed:
            self._closed = True
            self._stop.set()
            if self._thread is not None:
                self._thread.join(2.0)
            started = self._thread is not None
            self._set_state(SessionState.IDLE)
            if started:
                with contextlib.suppress(OSError):
                    self._socket.sendto(self._message(self._counter + 1, 0.0), self.client)
            self._socket.close()
        return self.stats

    def __enter__(self) -> FakeFriRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        return self._socket.getsockname()[:2]

    # -- messages -------------------------------------------------------------------------
    _counter = 0
    _last_reply_commands = False

    def _message(self, counter: int, t: float) -> bytes:
        joints = self.trajectory(t)
        message = pb.FRIMonitoringMessage()
        message.header.messageIdentifier = MONITORING_MESSAGE_ID
        message.header.sequenceCounter = counter & 0xFFFFFFFF
        message.header.reflectedSequenceCounter = 0
        info = message.robotInfo
        info.numberOfJoints = NUM_JOINTS
        info.safetyState = pb.NORMAL_OPERATION
        info.driveState.extend([pb.ACTIVE] * NUM_JOINTS)
        info.operationMode = pb.AUTOMATIC_MODE
        info.controlMode = pb.CARTESIAN_IMPEDANCE_CONTROLMODE
        data = message.monitorData
        data.measuredJointPosition.value.extend(joints.position)
        data.measuredTorque.value.extend(joints.torque)
        data.commandedTorque.value.extend((0.0,) * NUM_JOINTS)
        data.externalTorque.value.extend(joints.external_torque)
        if self.version is FriVersion.V1:
            data.commandedJointPosition.value.extend(joints.position)
        if self.version is FriVersion.V2_7:
            data.externalForce.element.extend(joints.external_force)
        now = time.time()
        data.timestamp.sec = int(now)
        data.timestamp.nanosec = int((now % 1.0) * 1e9)
        connection = message.connectionInfo
        connection.sessionState = cast(pb.FRISessionState,
                                       pb.FRISessionState.Value(self.state.name))
        connection.quality = cast(pb.FRIConnectionQuality,
                                  pb.FRIConnectionQuality.Value(self.quality.name))
        connection.sendPeriod = self.send_period_ms
        connection.receiveMultiplier = self.receive_multiplier
        ipo = message.ipoData
        ipo.jointPosition.value.extend(joints.position)
        commanding = self.state.commanding
        ipo.clientCommandMode = pb.JOINT_POSITION if commanding else pb.NO_COMMAND_MODE
        ipo.overlayType = pb.JOINT if commanding else pb.NO_OVERLAY
        ipo.trackingPerformance = 1.0
        return encode_monitoring(message, self.version)

    def _set_state(self, state: SessionState) -> None:
        with self._lock:
            self.state = state
            if not self.stats.states_seen or self.stats.states_seen[-1] != state.name:
                self.stats.states_seen.append(state.name)

    # -- grading --------------------------------------------------------------------------
    def _grade_due(self, counter: int) -> None:
        """Grade message ``counter`` (its reply window ended when the next one is sent)."""
        if counter % self.receive_multiplier != 0:
            self._pending.pop(counter, None)
            return
        on_time = counter in self._answered
        self._answered.discard(counter)
        if not on_time:
            self.stats.missing += 1
        else:
            self.stats.on_time += 1
        self._grades.append(on_time)
        if len(self._grades) < self.window:
            quality = Quality.POOR
        else:
            share = sum(self._grades) / len(self._grades)
            quality = (Quality.EXCELLENT if share >= 1.0 else Quality.GOOD if share >= 0.95
                       else Quality.FAIR if share >= 0.8 else Quality.POOR)
        self.quality = quality
        if quality >= Quality.GOOD or self.stats.quality_cycles:
            cycles = self.stats.quality_cycles
            cycles[quality.name] = cycles.get(quality.name, 0) + 1
            self.stats.missing_after_good += 0 if on_time else 1
        if not self.stats.qualities_seen or self.stats.qualities_seen[-1] != quality.name:
            self.stats.qualities_seen.append(quality.name)

    def _take_reply(self, datagram: bytes, now: float) -> None:
        if len(self.reply_datagrams) < self.keep_datagrams:
            self.reply_datagrams.append(datagram)
        try:
            message, framed = decode_command(datagram)
        except FriDecodeError as error:
            self.stats.reply_errors += 1
            self.stats.last_reply_error = str(error)
            return
        if framed != self.version.framed:
            self.stats.reply_errors += 1
            self.stats.last_reply_error = "reply framing does not match the session's version"
            return
        self.stats.replies += 1
        self._last_reply_commands = message.commandData.HasField("jointPosition")
        reflected = message.header.reflectedSequenceCounter
        sent_at = self._pending.pop(reflected, None)
        if sent_at is None:
            if reflected < self._counter - 2 * self.window or reflected > self._counter:
                self.stats.wrong += 1
            else:
                self.stats.late += 1
            return
        if reflected == self._counter:
            self._answered.add(reflected)
        else:
            self.stats.late += 1

    # -- the send loop --------------------------------------------------------------------
    def _send(self, datagram: bytes, now: float) -> None:
        f = self.faults
        rng = self._rng
        if f.garbage and rng.random() < f.garbage:
            self._socket.sendto(rng.randbytes(rng.randint(1, 200)), self.client)
            self.stats.garbage_sent += 1
        if f.loss and rng.random() < f.loss:
            self.stats.dropped += 1
            return
        if f.wrong_version and rng.random() < f.wrong_version:
            payload, framed = datagram, self.version.framed
            if framed:
                datagram = datagram[4:-4]
            else:
                datagram = (len(payload).to_bytes(4, "little") + payload
                            + zlib.crc32(payload).to_bytes(4, "little"))
        if f.delay_probability and rng.random() < f.delay_probability:
            self._held.append((now + f.delay_ms / 1000.0, datagram))
            return
        if f.reorder and self._reorder_slot is None and rng.random() < f.reorder:
            self._reorder_slot = datagram
            return
        self._socket.sendto(datagram, self.client)
        if self._reorder_slot is not None:
            self._socket.sendto(self._reorder_slot, self.client)
            self._reorder_slot = None

    def _loop(self) -> None:
        start = time.perf_counter()
        next_send = start
        sock = self._socket
        while not self._stop.is_set():
            now = time.perf_counter()
            if now >= next_send:
                # Replies already waiting in the socket arrived before this send is due.
                self._drain_replies()
                if self._counter:
                    self._grade_due(self._counter)
                self._advance_state(now - start)
                self._counter += 1
                self._pending[self._counter] = now
                if len(self._pending) > 4 * self.window:
                    for old in sorted(self._pending)[:len(self._pending) - 4 * self.window]:
                        del self._pending[old]
                try:
                    datagram = self._message(self._counter, now - start)
                    if len(self.sent_datagrams) < self.keep_datagrams:
                        self.sent_datagrams.append(datagram)
                    self._send(datagram, now)
                    self.stats.sent += 1
                except OSError:
                    pass
                next_send += self.period_s
                if next_send < now:   # overran: keep the period, skip the backlog
                    next_send = now + self.period_s
            for due, datagram in [h for h in self._held if h[0] <= now]:
                self._held.remove((due, datagram))
                with contextlib.suppress(OSError):
                    sock.sendto(datagram, self.client)
            wait = next_send - time.perf_counter()
            if wait <= 0:
                continue
            sock.settimeout(max(wait, 1e-5))
            try:
                datagram, _peer = sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                # ICMP port unreachable from a client that is not listening yet.
                continue
            self._take_reply(datagram, time.perf_counter())

    def _drain_replies(self) -> None:
        sock = self._socket
        sock.setblocking(False)
        try:
            while True:
                try:
                    datagram, _peer = sock.recvfrom(MAX_DATAGRAM_BYTES)
                except (TimeoutError, BlockingIOError):
                    return
                except OSError:
                    continue
                self._take_reply(datagram, time.perf_counter())
        finally:
            sock.settimeout(0.0005)

    def _advance_state(self, t: float) -> None:
        state = self.state
        good = self.quality >= Quality.GOOD
        if state is SessionState.MONITORING_WAIT and good:
            state = SessionState.MONITORING_READY
        elif state is SessionState.MONITORING_READY and not good:
            state = SessionState.MONITORING_WAIT
        elif state is SessionState.MONITORING_READY and self.command_after_s is not None \
                and t >= self.command_after_s:
            state = SessionState.COMMANDING_WAIT
        elif state is SessionState.COMMANDING_WAIT and good and self._last_reply_commands:
            state = SessionState.COMMANDING_ACTIVE
        elif state.commanding and not good:
            state = SessionState.MONITORING_WAIT
        if state is not self.state:
            self._set_state(state)

    def summary(self) -> dict[str, object]:
        s = self.stats
        return {"version": self.version.value, "send_period_ms": self.send_period_ms,
                "sent": s.sent, "replies": s.replies, "on_time": s.on_time, "late": s.late,
                "wrong": s.wrong, "missing": s.missing, "reply_errors": s.reply_errors,
                "dropped": s.dropped, "garbage_sent": s.garbage_sent,
                "states": s.states_seen, "qualities": s.qualities_seen,
                "quality_cycles_after_good": s.quality_cycles,
                "missing_after_good": s.missing_after_good,
                "final_state": self.state.name, "final_quality": self.quality.name}
