"""Faults on the Sunrise command channel: drops, garbage, unreachable and silent robot sides.

Real sockets on 127.0.0.1 against :class:`FakeSunriseServer` or a minimal raw server.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Iterator

import pytest
from helpers import unchecked
from hypothesis import given, settings
from hypothesis import strategies as st
from sunrise_servers import TEST_SECRET

from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    RENDERABLE_LIMITS,
    ImpedanceError,
    ImpedanceParameters,
)
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import ConnectionState, TrialRequest, WrenchSample
from pegimp_ros.robot.errors import (
    RobotConfigurationError,
    RobotConnectionError,
    RobotTimeoutError,
)
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import SunriseBackend
from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer

PARAMS = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)
RUN_OUTCOMES = (Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)


def backend_for(port: int, **options: float) -> SunriseBackend:
    settings_ = dict(connect_timeout_s=2.0, read_timeout_s=1.5, heartbeat_period_s=0.3,
                     reconnect_backoff_s=(0.05, 0.2))
    settings_.update(options)
    return SunriseBackend(port=port, **settings_)  # type: ignore[arg-type]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class RawServer:
    """A loopback server that answers the handshake (or not) and then stays silent."""

    def __init__(self, welcome: bytes | None) -> None:
        self.welcome = welcome
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.1)
        self.port = int(self.listener.getsockname()[1])
        self.received = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        clients = []
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except TimeoutError:
                for client in clients:
                    try:
                        client.settimeout(0.0)
                        self.received += client.recv(65536)
                    except (BlockingIOError, OSError):
                        pass
                continue
            clients.append(client)
            if self.welcome is not None:
                client.settimeout(2.0)
                client.recv(1024)
                client.sendall(self.welcome)
        for client in clients:
            client.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.listener.close()


@pytest.fixture
def server() -> Iterator[FakeSunriseServer]:
    with FakeSunriseServer(seed=11) as fake:
        yield fake


def test_connection_dropped_mid_trial_is_aborted_then_next_trial_runs(
        server: FakeSunriseServer) -> None:
    server.drop_after_samples = 50
    samples: list[WrenchSample] = []
    with backend_for(server.port) as backend:
        report = backend.run_trial(TrialRequest(1, "square", PARAMS), samples.append)
        assert report.outcome is Outcome.ABORTED
        assert "connection lost" in report.detail and backend.address in report.detail
        assert len(samples) <= 50
        assert server.dropped_connections == 1
        server.drop_after_samples = None
        again = backend.run_trial(TrialRequest(2, "square", PARAMS))
        assert again.outcome in RUN_OUTCOMES
        assert backend.connections == 2
    assert server.received_trials == 2 and server.received_invalid == 0


@pytest.mark.parametrize("garbage_every, oversized_every", [(100, None), (None, 150), (37, 53)])
def test_garbage_and_oversized_lines_are_counted_and_the_trial_completes(
        garbage_every: int | None, oversized_every: int | None) -> None:
    request = TrialRequest(4, "hexagon", PARAMS)
    with SimBackend(seed=11) as reference:
        expected = reference.simulate(request)
    with FakeSunriseServer(seed=11, garbage_every=garbage_every,
                           oversized_every=oversized_every) as fake, \
            backend_for(fake.port) as backend:
        samples: list[WrenchSample] = []
        report = backend.run_trial(request, samples.append)
        assert report.outcome is expected.outcome
        assert len(samples) == len(expected.t_s), "no sample was lost next to the bad lines"
        assert "missing" not in report.detail
        bad = len(samples) // (garbage_every or 10**9) + len(samples) // (oversized_every or 10**9)
        assert backend.protocol_errors == bad
        assert backend.connection_state is ConnectionState.CONNECTED
        assert backend.connections == 1, "bad lines do not reset the connection"
        assert backend.run_trial(TrialRequest(5, "hexagon", PARAMS)).outcome in RUN_OUTCOMES


def test_unreachable_robot_fails_promptly_naming_the_address_then_retry_succeeds() -> None:
    port = free_port()
    connect_timeout_s = 30.0
    with backend_for(port, connect_timeout_s=connect_timeout_s,
                     reconnect_backoff_s=(5.0, 5.0)) as backend:
        started = time.monotonic()
        report = backend.run_trial(TrialRequest(1, "square", PARAMS))
        assert report.outcome is Outcome.ABORTED and not report.started
        assert report.detail.startswith("robot unreachable: cannot reach the Sunrise app at "
                                        f"127.0.0.1:{port}"), report.detail
        assert "refused" in report.detail, report.detail
        # A refused connection fails at once: it does not wait out the connect timeout.
        assert time.monotonic() - started < connect_timeout_s
        with pytest.raises(RobotConnectionError, match=f"127.0.0.1:{port}"):
            backend.connect()
        assert backend.connection_state is not ConnectionState.CONNECTED
        # The robot side comes up; the next trial connects at once despite the long backoff.
        with FakeSunriseServer(port=port, seed=1) as fake:
            report = backend.run_trial(TrialRequest(2, "square", PARAMS))
            assert report.outcome in RUN_OUTCOMES
            assert fake.received_trials == 1
            assert backend.connection_state is ConnectionState.CONNECTED


def test_server_that_never_answers_the_handshake_times_out() -> None:
    with FakeSunriseServer(answer_handshake=False) as fake, \
            backend_for(fake.port, connect_timeout_s=0.4,
                        reconnect_backoff_s=(5.0, 5.0)) as backend:
        with pytest.raises(RobotTimeoutError, match="WELCOME"):
            backend.connect(timeout_s=3.0)
        report = backend.run_trial(TrialRequest(1, "square", PARAMS))
        assert report.outcome is Outcome.ABORTED
        assert report.detail.startswith("robot unreachable") and fake.address in report.detail
        assert not report.started and fake.received_trials == 0


def test_a_version_refusal_is_a_final_configuration_error() -> None:
    raw = RawServer(b"ERROR 0 version this server speaks pegimp protocol 7\n")
    try:
        with backend_for(raw.port, reconnect_backoff_s=(5.0, 5.0)) as backend:
            with pytest.raises(RobotConfigurationError,
                               match="refused the handshake: version: this server speaks pegimp "
                                     f"protocol 7 \\(this PC speaks protocol {p.PROTOCOL_VERSION}"):
                backend.connect(timeout_s=3.0)
            assert backend.configuration_error is not None
            # No trial reaches a robot that speaks another protocol: it raises, not ABORTED.
            with pytest.raises(RobotConfigurationError):
                backend.run_trial(TrialRequest(1, "square", PARAMS))
    finally:
        raw.close()


def test_robot_going_silent_mid_trial_is_detected_by_the_heartbeat() -> None:
    raw = RawServer(f"WELCOME Silent {p.PROTOCOL_VERSION} ready none - 0 -\n".encode())
    try:
        with backend_for(raw.port, read_timeout_s=0.6, heartbeat_period_s=0.2,
                         reconnect_backoff_s=(5.0, 5.0)) as backend:
            report = backend.run_trial(TrialRequest(1, "square", PARAMS))
            assert report.outcome is Outcome.ABORTED
            assert "no data for 0.6 s" in report.detail
        assert b"RUN 1 1 square" in raw.received and b"PING " in raw.received
    finally:
        raw.close()


def test_fake_server_speaks_the_protocol_to_a_raw_client(server: FakeSunriseServer) -> None:
    with socket.create_connection(("127.0.0.1", server.port), timeout=5.0) as raw:
        reader = p.LineReader()

        def read_line() -> str:
            while (line := reader.next_line()) is None:
                reader.feed(raw.recv(65536))
            return line

        raw.sendall(f"HELLO pegimp {p.PROTOCOL_VERSION} {TEST_SECRET}\n".encode())
        assert p.decode(read_line()) == p.Welcome("PegimpFakeSunrise", p.PROTOCOL_VERSION)
        raw.sendall(b"NONSENSE\n" + b"x" * 3000 + b"\nPING 9\n")
        assert p.decode(read_line()).code == "bad_request"  # type: ignore[union-attr]
        assert p.decode(read_line()).code == "line_too_long"  # type: ignore[union-attr]
        assert p.decode(read_line()) == p.Pong(9)
        raw.sendall(b"RUN 10 1 square 60.0 350 350 500 20 35 35 0.7 1.5\n")
        error = p.decode(read_line())
        assert isinstance(error, p.Error) and error.request_id == 10
        assert error.code == "invalid_parameters" and "zeta_r" in error.text
        assert server.received_invalid == 1 and server.received_trials == 0
        # A second client is refused while this one is connected.
        with socket.create_connection(("127.0.0.1", server.port), timeout=5.0) as second:
            assert second.recv(1024).startswith(b"ERROR 0 busy")
    # The server frees its client slot once it has seen the close above: until then a new
    # client is refused as busy (the PC side retries the same way).
    deadline = time.monotonic() + 5.0
    while True:
        with socket.create_connection(("127.0.0.1", server.port), timeout=5.0) as raw:
            raw.sendall(f"HELLO pegimp {p.PROTOCOL_VERSION + 1} {TEST_SECRET}\n".encode())
            answer = raw.recv(1024)
        if not answer.startswith(b"ERROR 0 busy") or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert answer.startswith(b"ERROR 0 version"), answer


# --- property: invalid sets never reach the robot side --------------------------------------------
BAD_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(max_value=-1e-6),
)


@st.composite
def maybe_invalid_values(draw: st.DrawFn) -> list[float]:
    """A parameter set: valid, or with one or more fields NaN, infinite, negative or outside."""
    values = []
    for name in PARAMETER_NAMES:
        limits = RENDERABLE_LIMITS[name]
        values.append(draw(st.floats(limits.low, limits.high)))
    for index in draw(st.lists(st.integers(0, 7), max_size=3)):
        limits = RENDERABLE_LIMITS[PARAMETER_NAMES[index]]
        values[index] = draw(st.one_of(
            BAD_VALUES, st.floats(limits.high * 1.001, limits.high * 1e6),
            st.floats(0.0, limits.low * 0.999)))
    return values


def test_invalid_parameter_sets_never_reach_the_server() -> None:
    counts = {"valid": 0, "invalid": 0}
    with FakeSunriseServer(seed=5, wrench_rate_hz=20.0) as fake, \
            backend_for(fake.port) as backend:

        @settings(max_examples=150, deadline=None)
        @given(values=maybe_invalid_values())
        def check(values: list[float]) -> None:
            try:
                ImpedanceParameters.from_sequence(values)
                valid = True
            except ImpedanceError:
                valid = False
            request = TrialRequest(counts["valid"] + counts["invalid"], "square",
                                   unchecked(values))
            if valid:
                counts["valid"] += 1
                assert backend.run_trial(request).outcome in RUN_OUTCOMES
            else:
                counts["invalid"] += 1
                with pytest.raises(ImpedanceError):
                    backend.run_trial(request)
            assert fake.received_invalid == 0
            assert fake.received_trials == counts["valid"]

        check()
        assert counts["invalid"] > 20 and counts["valid"] > 5, counts
        assert fake.received_invalid == 0
        assert backend.connections == 1


def test_back_to_back_trials_are_never_refused_as_busy() -> None:
    """A RUN sent the moment RESULT is read must be accepted (no race with the trial thread)."""
    with FakeSunriseServer(time_scale=0.0, wrench_rate_hz=0.0) as server, \
            SunriseBackend(port=server.port) as backend:
        outcomes = [backend.run_trial(TrialRequest(i, "square", PARAMS)).outcome
                    for i in range(300)]
    assert Outcome.REJECTED not in outcomes and Outcome.ABORTED not in outcomes
    assert server.received_trials == server.completed_trials == 300


def test_robot_side_trickling_bytes_counts_as_silent_on_the_pc() -> None:
    """A robot side that sends one byte every 50 ms and never a complete line is a lost link."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = int(listener.getsockname()[1])
    stop = threading.Event()

    def serve() -> None:
        client, _ = listener.accept()
        with client:
            client.recv(1024)
            client.sendall(f"WELCOME Trickle {p.PROTOCOL_VERSION} ready none - 0 -\n".encode())
            while not stop.wait(0.05):
                try:
                    client.sendall(b"W")
                except OSError:
                    return

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        with backend_for(port, read_timeout_s=0.6, heartbeat_period_s=0.2,
                         reconnect_backoff_s=(5.0, 5.0)) as backend:
            started = time.monotonic()
            report = backend.run_trial(TrialRequest(1, "square", PARAMS, timeout_s=30.0))
            assert report.outcome is Outcome.ABORTED
            assert report.detail.startswith("connection lost: "), report.detail
            assert "no data for 0.6 s" in report.detail, report.detail
            # The read timeout ended it (a byte every 50 ms is no data), not the trial's limit.
            assert time.monotonic() - started < 30.0
    finally:
        stop.set()
        listener.close()
        thread.join(5.0)
