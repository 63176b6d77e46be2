"""The robot bridge takes the Sunrise secret from its ``secret_file`` parameter (a path, never the
value) and fails with one clear line when the file is unusable, or when the robot refuses the
secret or speaks another protocol version (final: it exits instead of retrying)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rosutil import wait_until
from sunrise_servers import TEST_SECRET, VersionRefusingServer

from pegimp_ros.campaign.supervisor import ExitCode
from pegimp_ros.nodes.common import NodeParameterError
from pegimp_ros.nodes.robot_bridge import RobotBridge
from pegimp_ros.robot.base import ConnectionState
from pegimp_ros.robot.errors import RobotConfigurationError
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer


def test_bridge_reads_the_secret_from_its_secret_file_parameter(
        ros_context, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    secret = "bridge-file-secret-0123456789"
    secret_file = tmp_path / "sunrise.secret"
    secret_file.write_text(secret + "\n", encoding="ascii")
    monkeypatch.setenv("PEGIMP_SUNRISE_SECRET", "the-wrong-one-0123456789")  # the file wins
    with FakeSunriseServer(secret=secret) as server:
        bridge = RobotBridge(context=ros_context, parameter_overrides=[
            Parameter("backend", value="sunrise"), Parameter("port", value=server.port),
            Parameter("secret_file", value=str(secret_file))])
        try:
            bridge._backend.connect(timeout_s=5.0)
            assert bridge._backend.connection_state is ConnectionState.CONNECTED
        finally:
            bridge.destroy_node()
        assert server.connections == 1 and server.refused_handshakes == 0


def test_bridge_with_an_unreadable_secret_file_fails_with_one_line(ros_context, tmp_path) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "missing.secret"
    with pytest.raises(NodeParameterError, match="cannot read the Sunrise secret file") as info:
        RobotBridge(context=ros_context, parameter_overrides=[
            Parameter("backend", value="sunrise"), Parameter("port", value=1),
            Parameter("secret_file", value=str(missing))])
    assert "\n" not in str(info.value) and str(missing) in str(info.value)


# --- a refused configuration is final: the bridge says so in one line and exits ----------------
def _run_bridge(port: int, secret_file: Path | None = None,
                timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``pegimp run robot_bridge`` on the sunrise backend; ends on its own or the test fails."""
    command = [sys.executable, "-m", "pegimp_ros.cli.main", "run", "robot_bridge", "--ros-args",
               "-p", "backend:=sunrise", "-p", f"port:={port}"]
    if secret_file is not None:
        command += ["-p", f"secret_file:={secret_file}"]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout_s,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def test_bridge_alone_with_a_wrong_secret_exits_with_one_line_instead_of_retrying(
        tmp_path: Path) -> None:
    wrong = "the-wrong-secret-0123456789"
    secret_file = tmp_path / "pc.secret"
    secret_file.write_text(wrong + "\n", encoding="ascii")
    with FakeSunriseServer(secret=TEST_SECRET) as server:
        port = server.port
        done = _run_bridge(port, secret_file)
        refused = server.refused_handshakes
    assert done.returncode == ExitCode.CONFIGURATION, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(f"[ERROR] the robot refused the shared secret from the file "
                           f"{secret_file} (secret_file) (the Sunrise app at "
                           f"127.0.0.1:{port}"), done.stderr
    assert refused == 1, f"{refused} handshakes: the bridge retried"
    assert wrong not in done.stdout + done.stderr and TEST_SECRET not in done.stdout + done.stderr


def test_bridge_alone_against_another_protocol_version_exits_naming_both(tmp_path: Path) -> None:
    old = VersionRefusingServer(3)
    try:
        done = _run_bridge(old.port)
    finally:
        old.close()
    assert done.returncode == ExitCode.CONFIGURATION, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("[ERROR] ") and "speaks pegimp protocol 3" in last \
        and f"this PC speaks protocol {p.PROTOCOL_VERSION}" in last, done.stderr
    assert old.connections == 1, f"{old.connections} connections: the bridge retried"


def test_bridge_reports_the_refusal_in_diagnostics_and_ends_its_spin(
        ros_context, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor

    monkeypatch.setenv("PEGIMP_SUNRISE_SECRET", "the-wrong-secret-0123456789")
    with FakeSunriseServer(secret=TEST_SECRET) as server:
        bridge = RobotBridge(context=ros_context, parameter_overrides=[
            Parameter("backend", value="sunrise"), Parameter("port", value=server.port)])
        watcher = rclpy.create_node("refusal_watcher", context=ros_context)
        arrays: list[DiagnosticArray] = []
        watcher.create_subscription(DiagnosticArray, "/diagnostics", arrays.append, 10)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(watcher)
        try:
            # The watcher hears the bridge before it has anything to say.
            assert wait_until(lambda: watcher.count_publishers("/diagnostics") > 0, 10.0)
            executor.add_node(bridge)
            with pytest.raises(RobotConfigurationError, match=r"refused the shared secret from "
                                                              r"\$PEGIMP_SUNRISE_SECRET"):
                deadline = time.monotonic() + 20.0
                while time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.1)
            executor.remove_node(bridge)
            refusals = lambda: [s for a in arrays for s in a.status  # noqa: E731
                                if any(v.key == "configuration_error" for v in s.values)]
            deadline = time.monotonic() + 10.0
            while not refusals() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()
            bridge.destroy_node()
            watcher.destroy_node()
        assert server.refused_handshakes == 1
    (status,) = refusals()[-1:]
    assert status.level == DiagnosticStatus.ERROR
    assert "refused the shared secret" in dict((v.key, v.value) for v in status.values)[
        "configuration_error"]
