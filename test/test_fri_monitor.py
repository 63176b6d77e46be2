"""The FRI monitor against the fake FRI controller over real loopback UDP."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.robot.fri.codec import FriVersion, Quality, SessionState
from pegimp_ros.robot.fri.fake_robot import Q0_RAD, FakeFriRobot, Faults
from pegimp_ros.robot.fri.monitor import FriMonitor
from pegimp_ros.robot.fri.wrench import estimate_wrench, flange_jacobian

REPO = Path(__file__).resolve().parent.parent
PEGIMP = [sys.executable, "-c",
          "import sys; from pegimp_ros.cli.main import main; sys.exit(main())"]


def _wait(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.mark.parametrize("version", [FriVersion.V1, FriVersion.V2_5, FriVersion.V2_7])
def test_monitor_reaches_monitoring_ready_and_answers_every_message(version: FriVersion) -> None:
    with FriMonitor(port=0) as monitor:
        robot = FakeFriRobot(client=monitor.address, version=version, send_period_ms=5).start()
        try:
            assert _wait(lambda: robot.state is SessionState.MONITORING_READY
                         and robot.quality >= Quality.GOOD), robot.summary()
            time.sleep(0.3)
        finally:
            stats = robot.stop()
        assert _wait(lambda: monitor.stats().session_state is SessionState.IDLE, 2.0)
        seen = monitor.stats()
        sample, _ = monitor.latest()
    assert seen.version is version
    assert seen.decode_errors == 0 and seen.refused_commanding == 0
    # Every monitoring message except the final IDLE one was answered, with the right counter.
    assert seen.replied == seen.received - 1 == stats.sent
    assert stats.replies == stats.sent and stats.wrong == 0 and stats.reply_errors == 0
    assert "MONITORING_READY" in stats.states_seen
    assert sample is not None and len(sample.measured_position) == 7
    assert (len(sample.external_force) == 6) is (version is FriVersion.V2_7)


def test_monitor_refuses_to_answer_in_commanding_states() -> None:
    with FriMonitor(port=0) as monitor:
        robot = FakeFriRobot(client=monitor.address, version=FriVersion.V2_7,
                             send_period_ms=5, command_after_s=0.3).start()
        try:
            assert _wait(lambda: monitor.stats().refused_commanding > 0)
            # Unanswered, the controller's quality drops and it leaves commanding again.
            assert _wait(lambda: robot.stats.states_seen[-1] == "MONITORING_WAIT"
                         and "COMMANDING_WAIT" in robot.stats.states_seen), robot.summary()
        finally:
            stats = robot.stop()
        seen = monitor.stats()
    assert "COMMANDING_ACTIVE" not in stats.states_seen
    assert seen.refused_commanding >= 1 and "refused" in seen.last_error
    assert seen.replied + seen.refused_commanding <= seen.received


def test_faults_are_counted_and_the_monitor_keeps_answering() -> None:
    faults = Faults(loss=0.1, reorder=0.05, wrong_version=0.05, garbage=0.1, seed=3)
    with FriMonitor(port=0) as monitor:
        robot = FakeFriRobot(client=monitor.address, version=FriVersion.V2_7, send_period_ms=2,
                             faults=faults).start()
        try:
            assert _wait(lambda: monitor.stats().received > 600)
        finally:
            stats = robot.stop()
        time.sleep(0.1)
        seen = monitor.stats()
    # Every fault path ran on both sides.
    assert stats.dropped > 0 and stats.garbage_sent > 0
    assert seen.decode_errors > 0           # garbage and wrong framing
    assert seen.missed_incoming > 0         # lost messages
    assert seen.out_of_order > 0            # reordered messages
    valid = seen.received - seen.decode_errors
    assert seen.replied >= valid - 2        # every valid non-IDLE message answered
    assert stats.wrong == 0 and stats.reply_errors == 0
    # With 10 % loss the controller cannot grade the link GOOD all the time.
    assert "POOR" in stats.qualities_seen or "FAIR" in stats.qualities_seen


def test_receive_multiplier_halves_the_replies() -> None:
    with FriMonitor(port=0) as monitor:
        robot = FakeFriRobot(client=monitor.address, version=FriVersion.V2_5, send_period_ms=2,
                             receive_multiplier=2).start()
        try:
            assert _wait(lambda: monitor.stats().received > 200)
        finally:
            stats = robot.stop()
        seen = monitor.stats()
    assert abs(seen.replied * 2 - (seen.received - 1)) <= 2
    assert stats.wrong == 0


def test_taken_port_fails_at_start_and_close_is_idempotent() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        monitor = FriMonitor(port=holder.getsockname()[1])
        with pytest.raises(OSError):
            monitor.start()
    running = FriMonitor(port=0).start()
    running.close()
    running.close()
    with pytest.raises(RuntimeError):
        running.start()


def test_fake_robot_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="send period"):
        FakeFriRobot(send_period_ms=3)
    with pytest.raises(ValueError):
        FakeFriRobot(version=FriVersion.BARE)


def test_estimated_wrench_recovers_a_known_flange_wrench() -> None:
    jacobian = flange_jacobian(Q0_RAD)
    wrench = np.array([3.0, -2.0, -55.0, 0.6, -0.2, 0.1])
    estimate = estimate_wrench(Q0_RAD, jacobian.T @ wrench)
    # Damping biases the estimate a little (documented): within 2 % of |F| and 0.05 Nm.
    assert np.linalg.norm(estimate[:3] - wrench[:3]) <= 0.02 * np.linalg.norm(wrench[:3])
    assert np.allclose(estimate[3:], wrench[3:], atol=0.05)
    assert np.allclose(estimate_wrench(Q0_RAD, jacobian.T @ wrench, damping=0.0), wrench)
    with pytest.raises(ValueError):
        estimate_wrench(Q0_RAD, [0.0] * 6)
    with pytest.raises(ValueError):
        estimate_wrench(Q0_RAD, [math.nan] * 7)


def test_fake_fri_command_prints_a_summary_and_rejects_bad_arguments() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with FriMonitor(port=0) as monitor:
        port = monitor.address[1]
        result = subprocess.run(
            [*PEGIMP, "fake-fri", "--client-port", str(port), "--fri-version", "2.7",
             "--send-period-ms", "10", "--duration-s", "1.5"],
            cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
        summary = json.loads(result.stdout.strip().splitlines()[-1])
        assert monitor.stats().version is FriVersion.V2_7
    assert summary["version"] == "2.7" and summary["final_state"] == "IDLE"
    assert "MONITORING_READY" in summary["states"] and summary["wrong"] == 0
    bad = subprocess.run([*PEGIMP, "fake-fri", "--send-period-ms", "3"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr
    bad = subprocess.run([*PEGIMP, "fake-fri", "--client-port", "70000"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "not a UDP port" in bad.stderr


@pytest.mark.skipif(not (shutil.which("javac") and shutil.which("java")),
                    reason="javac/java not found: a JDK is needed to compile sunrise/")
def test_java_fri_settings_accept_the_sdk_ports_and_refuse_bad_values(tmp_path: Path) -> None:
    sources = sorted((REPO / "sunrise" / "src").rglob("*.java"))
    done = subprocess.run(["javac", "--release", "7", "-Xlint:all,-options", "-Werror",
                           "-encoding", "US-ASCII", "-d", str(tmp_path), "-sourcepath",
                           str(REPO / "sunrise" / "stubs"), *map(str, sources)],
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr

    def check(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["java", "-cp", str(tmp_path), "pegimp.sunrise.FriSettings", *args],
                              capture_output=True, text=True, timeout=60)

    ok = check("192.170.10.5", "5", "30200", "30201")
    assert ok.returncode == 0 and "192.170.10.5:30200 every 5 ms" in ok.stdout
    assert check("", "5", "30200", "30200").stdout.strip() == "FRI off"
    for bad, why in ((("192.170.10.5", "3", "30200", "30200"), "1, 2, 5 or 10"),
                     (("192.170.10.5", "5", "30300", "30200"), "30200-30209"),
                     (("0.0.0.0", "5", "30200", "30200"), "not the PC"),
                     (("300.1.1.1", "5", "30200", "30200"), "not an IPv4")):
        refused = check(*bad)
        assert refused.returncode == 2 and why in refused.stdout, (bad, refused.stdout)
