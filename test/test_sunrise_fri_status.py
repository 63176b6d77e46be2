"""The robot side's FRI session in ``WELCOME`` and ``STATUS``, one test body for the
Java ``TrialServer`` (dry run, simulated FRI session) and ``FakeSunriseServer`` (a real fake FRI
controller sending UDP to a real :class:`FriMonitor`), over real loopback sockets; the PC side
(:class:`SunriseBackend`) shows the state; old peers are refused with one clear line.
"""

from __future__ import annotations

import logging
import re
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sunrise_servers import (
    HAVE_JAVA,
    SUNRISE,
    TEST_SECRET,
    LineClient,
    ServerOptions,
    compile_java,
    greeted,
    run_line,
    start_server,
    wait_until,
)

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.errors import RobotConfigurationError
from pegimp_ros.robot.fri.monitor import FriMonitor
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import SunriseBackend

PARAMS = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)
KINDS = [pytest.param("java", marks=pytest.mark.skipif(not HAVE_JAVA, reason="no JDK")), "fake"]
FRI_BLOCK = re.compile(r"(\S+) (\S+) (\d+) (\S+)(?: (.*))?\Z")


@pytest.fixture(scope="module")
def classes(tmp_path_factory: pytest.TempPathFactory) -> Path | None:
    return compile_java(tmp_path_factory.mktemp("fri-status-classes")) if HAVE_JAVA else None


@pytest.fixture(params=KINDS)
def kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def monitor() -> Iterator[FriMonitor]:
    """The PC's FRI client on a free loopback port (answers the fake controller)."""
    with FriMonitor(host="127.0.0.1", port=0) as running:
        yield running


def _fri(line: str, verb: str) -> p.FriStatus:
    """The FRI block of a WELCOME or STATUS line, parsed by the line's own grammar."""
    message = p.decode(line)
    assert isinstance(message, (p.Welcome, p.Status)), line
    assert line.startswith(verb + " "), line
    assert message.fri is not None
    return message.fri


def _fri_port(kind: str, monitor: FriMonitor) -> int:
    """The FRI port the server reports: the monitor's (fake: its controller sends there); the
    Java dry run only simulates the session, and FriSettings allows the FRI ports only."""
    return monitor.address[1] if kind == "fake" else 30205


def _status(client: LineClient, rid: int) -> p.FriStatus:
    client.send(f"STATUS {rid}\n".encode())
    while True:
        line = client.line()
        assert line is not None, "server closed the connection"
        if line.startswith(f"STATUS {rid} "):
            return _fri(line, "STATUS")


def _one_trial(client: LineClient, rid: int) -> str:
    client.send(run_line(rid))
    assert client.line() == f"ACCEPTED {rid} 1"
    while True:
        line = client.line(timeout_s=30.0)
        assert line is not None
        if line.startswith("RESULT "):
            return line


def test_without_fri_welcome_and_status_say_none(kind: str, classes: Path | None) -> None:
    server = start_server(kind, classes)
    try:
        with LineClient(server.port) as client:
            welcome = client.hello()
            assert re.fullmatch(rf"WELCOME \S+ {p.PROTOCOL_VERSION} ready none - 0 -", welcome)
            client.send(b"STATUS 7\nSTATUS 8 x\nSTATUS 0\nSTATUS\nPING 9\n")
            assert client.line() == "STATUS 7 ready none - 0 -"
            assert (client.line() or "").startswith("ERROR 8 bad_request")
            assert (client.line() or "").startswith("ERROR 0 bad_request")
            assert (client.line() or "").startswith("ERROR 0 bad_request")   # bare STATUS
            assert client.line() == "PONG 9"   # and the session goes on
    finally:
        server.stop()


def test_fri_state_goes_from_wait_to_ready_and_trials_run(
        kind: str, classes: Path | None, monitor: FriMonitor) -> None:
    port = _fri_port(kind, monitor)
    server = start_server(kind, classes, ServerOptions(fri_port=port, fri_ready_after_s=1.0))
    try:
        with greeted(server.port) as client:
            seen = []
            rid = 10
            deadline = time.monotonic() + 15.0
            while time.monotonic() < deadline:
                fri = _status(client, rid)
                rid += 1
                if not seen or seen[-1] != fri.state:
                    seen.append(fri.state)
                assert (fri.client, fri.period_ms) == (f"127.0.0.1:{port}", 5), fri
                if fri.state == "monitoring_ready":
                    assert fri.quality in ("good", "excellent"), fri
                    break
                time.sleep(0.05)
            print(f"\n[{kind}] FRI states reported: {' -> '.join(seen)}")
            assert seen[-1] == "monitoring_ready", seen
            assert set(seen) <= {"opening", "monitoring_wait", "monitoring_ready"}, seen
            assert "monitoring_wait" in seen, seen   # the path through the wait state ran
            assert _one_trial(client, rid).split(" ")[2] in p.OUTCOMES
        if kind == "fake":   # real datagrams reached the PC's monitor and were answered
            assert monitor.stats().replied >= 20   # one full quality window
    finally:
        server.stop()


def test_fri_open_failure_still_answers_hello_and_runs_trials(
        kind: str, classes: Path | None) -> None:
    options = ServerOptions(fri_port=30209, fri_fail="no FRI license on this controller")
    server = start_server(kind, classes, options)
    try:
        with LineClient(server.port) as client:
            welcome = _fri(client.hello(), "WELCOME")
            assert welcome.state in ("opening", "error"), welcome   # HELLO answered anyway
            assert wait_until(lambda: _status(client, 4).state == "error", 5.0)
            fri = _status(client, 5)
            assert "no FRI license on this controller" in fri.text, fri
            assert (fri.client, fri.period_ms, fri.quality) == ("127.0.0.1:30209", 5, "-")
            # FRI is monitoring only: the trial runs.
            assert _one_trial(client, 6).split(" ")[2] in p.OUTCOMES
            assert _status(client, 7).state == "error"
        with greeted(server.port) as again:
            assert _status(again, 8).state == "error"
    finally:
        server.stop()


def test_pc_backend_reports_the_fri_state_and_logs_each_change(
        kind: str, classes: Path | None, monitor: FriMonitor,
        caplog: pytest.LogCaptureFixture) -> None:
    port = _fri_port(kind, monitor)
    server = start_server(kind, classes, ServerOptions(fri_port=port, fri_ready_after_s=1.5))
    caplog.set_level(logging.INFO, logger="pegimp_ros.robot.sunrise.backend")
    try:
        with SunriseBackend(port=server.port, heartbeat_period_s=0.2, read_timeout_s=1.0,
                            connect_timeout_s=5.0) as backend:
            backend.connect()
            first = backend.fri_status
            assert first is not None and first.state in ("opening", "monitoring_wait"), first
            assert wait_until(lambda: backend.fri_status is not None
                              and backend.fri_status.state == "monitoring_ready", 15.0), \
                backend.fri_status
            report = backend.run_trial(TrialRequest(1, "square", PARAMS))
            assert report.outcome is not Outcome.REJECTED, report.detail
            assert backend.protocol_errors == 0
            server.stop()   # the robot side goes away: its FRI state is no longer known
            assert wait_until(lambda: backend.fri_status is None, 10.0), backend.fri_status
        changes = [r.getMessage() for r in caplog.records if "robot FRI session" in r.getMessage()]
        assert any("monitoring_ready" in line for line in changes), changes
        assert any(f"127.0.0.1:{port} every 5 ms" in line for line in changes), changes
        # Logged on change only, not on every heartbeat (5 per second here).
        assert len(changes) <= 6, changes
    finally:
        server.stop()


# --- old peers: one clear line, no hang -----------------------------------------------------------
def test_a_version_2_client_is_refused_with_one_line(kind: str, classes: Path | None) -> None:
    server = start_server(kind, classes)
    try:
        with LineClient(server.port) as client:
            client.send(f"HELLO pegimp 2 {TEST_SECRET}\n".encode() + run_line(1))
            answer = client.line() or ""
            assert answer.startswith("ERROR 0 version") and f"protocol {p.PROTOCOL_VERSION}" \
                in answer, answer
            assert client.line() is None
    finally:
        server.stop()


class _OldServer:
    """A version-2 robot side: it answers this PC's HELLO as version 2 servers do."""

    def __init__(self, answer: bytes) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = int(self.listener.getsockname()[1])
        self.answer = answer
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        with self.listener:
            client, _ = self.listener.accept()
            with client:
                client.settimeout(5.0)
                client.recv(1024)
                client.sendall(self.answer)
                time.sleep(1.0)


@pytest.mark.parametrize("answer, expected", [
    (b"ERROR 0 version this server speaks pegimp protocol 2\n",
     "refused the handshake: version: this server speaks pegimp protocol 2 (this PC speaks "
     f"protocol {p.PROTOCOL_VERSION}"),
    (b"WELCOME PegimpTrialServer 2\n",
     f"speaks protocol 2, this client {p.PROTOCOL_VERSION}"),
    (b"WELCOME PegimpTrialServer 3 none - 0 -\n",
     f"speaks protocol 3, this client {p.PROTOCOL_VERSION}"),
])
def test_this_pc_against_a_version_2_robot_fails_at_once_with_one_line(
        answer: bytes, expected: str) -> None:
    old = _OldServer(answer)
    with SunriseBackend(port=old.port, connect_timeout_s=5.0,
                        reconnect_backoff_s=(5.0, 5.0)) as backend:
        started = time.monotonic()
        with pytest.raises(RobotConfigurationError) as info:
            backend.connect(timeout_s=5.0)
        # One refused handshake ends it: no second try after the 5 s backoff.
        assert time.monotonic() - started < 5.0
        assert backend.connections == 0
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)


# --- FRI closed on every exit path -------------------------------------------------------------
def test_fri_session_is_closed_once_when_the_server_program_is_terminated(
        kind: str, classes: Path | None, monitor: FriMonitor) -> None:
    port = _fri_port(kind, monitor)
    server = start_server(kind, classes, ServerOptions(fri_port=port, fri_ready_after_s=0.2),
                          process=True)
    assert server.process is not None
    with greeted(server.port) as client:
        assert wait_until(lambda: _status(client, 2).state == "monitoring_ready", 15.0)
    server.process.send_signal(signal.SIGTERM)
    server.process.wait(timeout=20)
    log = "".join(server.log)
    assert log.count("FRI session closed") == 1, log
    if kind == "java":   # the session's own close() ran once (shutdown hook and finally)
        assert log.count("dry-run FRI: session.close()") == 1, log
    if kind == "fake":   # the fake controller stopped sending with it
        received = monitor.stats().received
        time.sleep(0.3)
        assert monitor.stats().received <= received + 1


def test_java_application_closes_fri_on_every_exit_path_and_opens_it_beside_the_channel() -> None:
    app = (SUNRISE / "src" / "pegimp" / "sunrise" / "PegimpTrialApp.java").read_text()
    run = app[app.index("public void run()"):app.index("private void serveTrials")]
    # run(): whatever serveTrials does (return, exception), the finally closes FRI.
    assert re.search(r"try \{\s*serveTrials\(config, log, report\);\s*\} finally \{\s*"
                     r"closeFri\(\);", run), run
    dispose = app[app.index("public void dispose()"):]
    assert dispose.index("closeFri();") < dispose.index("current.stop();")
    serve = app[app.index("private void serveTrials"):app.index("/** A process data value")]
    # The channel starts before FRI opens, and FRI opens in its own thread (HELLO is answered
    # while the session waits up to 10 s for the PC; trials run meanwhile).
    assert serve.index("channel.start();") < serve.index("friOpener.start();")
    report = (SUNRISE / "src" / "pegimp" / "sunrise" / "FriReport.java").read_text()
    assert "catch (LinkageError e)" in report   # no FRI library: state error, trials go on


# --- the bridge: /diagnostics and its log ---------------------------------------------------------
def _bridge_fri(ros_context: object, server_port: int) -> list[dict[str, str]]:
    """Run a sunrise robot_bridge against the server for a few seconds; return the value sets of
    its /diagnostics statuses."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from rosutil import Collector, Spinner

    from pegimp_ros.nodes.robot_bridge import RobotBridge

    bridge = RobotBridge(context=ros_context, namespace="/fri_cell", parameter_overrides=[
        Parameter("backend", value="sunrise"), Parameter("port", value=server_port),
        Parameter("diagnostics_period_s", value=0.2)])
    tester = rclpy.create_node("fri_diag_tester", context=ros_context)
    diagnostics = Collector(tester, DiagnosticArray, "/diagnostics", 10)
    try:
        with Spinner(ros_context, bridge, tester):
            diagnostics.wait_for(lambda m: any(
                kv.key == "fri_state" and kv.value in ("monitoring_ready", "error")
                for a in m for s in a.status for kv in s.values), 20.0)
            time.sleep(0.5)
    finally:
        bridge.destroy_node()
        tester.destroy_node()
    return [dict(level=str(int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                           else s.level), message=s.message,
                 **{kv.key: kv.value for kv in s.values})
            for a in diagnostics.messages for s in a.status
            if s.name.startswith("/fri_cell/robot_bridge")]


@pytest.mark.parametrize("fri", ["working", "failing"])
def test_bridge_diagnostics_and_log_show_the_robot_fri_state(
        ros_context: object, monitor: FriMonitor, capfd: pytest.CaptureFixture[str],
        fri: str) -> None:
    port = monitor.address[1]
    options = ServerOptions(fri_port=port, fri_fail="FRI port in use" if fri == "failing"
                            else None)
    server = start_server("fake", None, options)
    try:
        statuses = _bridge_fri(ros_context, server.port)
    finally:
        server.stop()
    states = [s.get("fri_state") for s in statuses if s.get("connection") == "connected"]
    assert states, statuses
    log = capfd.readouterr().err
    if fri == "working":
        assert "monitoring_ready" in states, states
        last = next(s for s in reversed(statuses) if s.get("fri_state") == "monitoring_ready")
        assert last["fri_client"] == f"127.0.0.1:{port}" and last["fri_send_period_ms"] == "5"
        assert last["level"] == "0", last   # OK: connected, FRI monitoring
        assert "robot FRI session: monitoring_ready" in log, log
    else:
        assert set(states) == {"error"}, states
        last = statuses[-1]
        assert "FRI port in use" in last["fri_detail"] and last["level"] == "1", last  # WARN
        assert "robot FRI session error" in last["message"], last
        assert "robot FRI session: error" in log, log


def test_fake_sunrise_started_with_sigint_ignored_stops_on_sigint_and_closes_fri(
        monitor: FriMonitor) -> None:
    import os
    import subprocess
    import sys

    env = dict(os.environ, PEGIMP_SUNRISE_SECRET=TEST_SECRET)
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise", "--port", "0",
         "--fri-client-ip", "127.0.0.1", "--fri-port", str(monitor.address[1])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert process.stdout is not None and "listening on" in process.stdout.readline()
        assert wait_until(lambda: monitor.stats().replied > 20, 10.0)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=15)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)
    assert process.returncode == 0 and err.count("FRI session closed") == 1, err
