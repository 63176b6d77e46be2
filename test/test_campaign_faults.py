"""`pegimp campaign` under faults a cell meets: robot unreachable, CLI killed, a second writer.

Real processes, real sockets (a ``pegimp fake-sunrise`` server), real SIGKILL, loopback DDS.
"""

from __future__ import annotations

import collections
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosutil import pids_of, wait_until
from sunrise_servers import TEST_SECRET, VersionRefusingServer

from pegimp_ros.campaign.store import (
    ATTEMPTS_FILE,
    RESULTS_FILE,
    TRIALS_FILE,
    read_attempt_rows,
    read_plan,
    read_results,
)
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sunrise import protocol as p

pytestmark = pytest.mark.slow
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", *args]


def run_cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout, env=ENV)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def result_ids(directory: Path) -> list[int]:
    path = directory / RESULTS_FILE
    if not path.exists():
        return []
    return [int(line.split(",")[0]) for line in path.read_text().splitlines()[1:] if line]


def sim_truth(directory: Path, seed: int, rate_hz: float) -> dict[int, str]:
    """The outcome the deterministic fake robot computes for every planned trial."""
    sim = SimBackend(seed=seed, wrench_rate_hz=rate_hz)
    try:
        return {t.trial_id: sim.simulate(TrialRequest(t.trial_id, t.peg, t.parameters)).outcome.name
                for t in read_plan(directory / TRIALS_FILE)}
    finally:
        sim.close()


def test_whole_campaign_with_the_robot_unreachable_then_resume(tmp_path, ros_context):
    import rclpy
    from rosutil import Collector, Spinner

    from pegimp_msgs.msg import CampaignStatus
    from pegimp_ros.nodes.common import LATCHED_QOS

    out = tmp_path / "outage"
    port = free_port()
    base = ["campaign", "--peg", "square", "--design", "uniform", "--count", "8", "--seed", "5",
            "--out", str(out), "--no-progress", "--no-predictor", "--backend", "sunrise",
            "--port", str(port)]
    started = time.monotonic()
    watcher = rclpy.create_node("outage_watcher", context=ros_context)
    statuses = Collector(watcher, CampaignStatus, "/pegimp/campaign_status", LATCHED_QOS)
    with Spinner(ros_context, watcher):
        down = run_cli(*base, "--max-outage", "4")
    watcher.destroy_node()
    assert down.returncode == 3, down.stdout + down.stderr
    waiting = [s for s in statuses.messages if s.waiting_cells]
    assert waiting, "campaign_status never showed the cell waiting"
    assert waiting[-1].waiting_cells == ["/"] and f"127.0.0.1:{port}" in \
        waiting[-1].waiting_reasons[0] and waiting[-1].waiting_retry_in_s[0] > 0
    assert statuses.messages[-1].finished and statuses.messages[-1].trials_not_run == 8
    assert "8 trials not run; continue with --resume" in down.stderr
    # --no-progress: the cause is said too, not only the count.
    assert (f"cell /, last failed attempt: robot unreachable: cannot reach the Sunrise app at "
            f"127.0.0.1:{port}: Connection refused") in down.stderr, down.stderr
    assert time.monotonic() - started < 120
    assert read_results(out / RESULTS_FILE) == {}  # an aborted attempt is not an outcome
    attempts = read_attempt_rows(out / ATTEMPTS_FILE)
    assert attempts and all(a.outcome == "ABORTED" and not a.started for a in attempts)
    assert len(attempts) <= 6  # backed off: 1, 2, 4 s ... not 3 tries per trial at once
    log = (out / "logs" / "trial_scheduler.log").read_text()
    assert f"127.0.0.1:{port}" in log and "next try at" in log
    # The robot comes back: --resume runs every trial that has no outcome, exactly once.
    server = subprocess.Popen(cli("fake-sunrise", "--port", str(port), "--seed", "5",
                                  "--time-scale", "0", "--wrench-rate-hz", "50"),
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                              env=ENV)
    try:
        assert "listening" in server.stdout.readline()
        up = run_cli(*base, "--resume")
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=10)
    assert up.returncode == 0, up.stdout + up.stderr
    summary = next(line for line in up.stdout.splitlines() if line.startswith("campaign "))
    assert summary.startswith(f"campaign outage (design uniform, backend sunrise at "
                              f"127.0.0.1:{port}): 8 trials recorded"), summary
    rows = read_results(out / RESULTS_FILE)
    assert sorted(result_ids(out)) == list(range(8))
    truth = sim_truth(out, seed=5, rate_hz=50.0)
    assert {t: r.outcome for t, r in rows.items()} == truth
    assert all(r.samples_complete and r.wrench_samples > 0 for r in rows.values())
    # Attempt numbers go on across runs: the first attempt after the outage is not "1" again.
    by_trial = collections.Counter((a.trial_id, a.attempt)
                                   for a in read_attempt_rows(out / ATTEMPTS_FILE))
    assert max(by_trial.values()) == 1


def fake_sunrise(port: int, *args: str, secret: str = TEST_SECRET) -> subprocess.Popen[str]:
    """``pegimp fake-sunrise`` on ``port`` with ``secret``, once it listens."""
    env = {k: v for k, v in ENV.items() if not k.startswith("PEGIMP_SUNRISE_SECRET")}
    server = subprocess.Popen(cli("fake-sunrise", "--port", str(port), "--time-scale", "0",
                                  *args),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env={**env, "PEGIMP_SUNRISE_SECRET": secret})
    assert server.stdout is not None and "listening" in server.stdout.readline()
    return server


def stop_server(server: subprocess.Popen[str]) -> str:
    """Stop a :func:`fake_sunrise` server; its stderr."""
    server.send_signal(signal.SIGINT)
    _, stderr = server.communicate(timeout=20)
    return stderr


def test_max_outage_with_a_halted_robot_names_the_halt(tmp_path):
    port = free_port()
    server = fake_sunrise(port, "--halted", "collision at joint 4")
    try:
        out = tmp_path / "halted"
        done = run_cli("campaign", "--peg", "square", "--design", "uniform", "--count", "3",
                       "--out", str(out), "--no-progress", "--no-predictor", "--backend",
                       "sunrise", "--port", str(port), "--max-outage", "3", timeout=120)
    finally:
        stop_server(server)
    assert done.returncode == 3, done.stdout + done.stderr
    assert "cell /, last failed attempt: robot halted: collision at joint 4" in done.stderr, \
        done.stderr
    # Checked before it started: a warning, not a refusal (the campaign waits for the cell).
    assert f"warn robot state: halted: the application at 127.0.0.1:{port} refuses every " \
        "trial" in done.stderr
    assert "3 trials not run; continue with --resume" in done.stderr


@pytest.mark.parametrize("refusal", ["secret", "version"])
def test_a_refused_secret_or_version_ends_the_campaign_at_once_with_one_line(tmp_path, refusal):
    """Final, not an outage: no --max-outage needed, no retries, exit code 2, one line."""
    port = free_port()
    wrong = "the-wrong-secret-0123456789"
    secret_file = tmp_path / "pc.secret"
    secret_file.write_text(wrong + "\n", encoding="ascii")
    secret_file.chmod(0o600)   # else the campaign warns of its mode too
    server: subprocess.Popen[str] | VersionRefusingServer
    if refusal == "secret":
        server = fake_sunrise(port)
    else:
        server = VersionRefusingServer(3)
        port = server.port
    out = tmp_path / "refused"
    try:
        done = run_cli("campaign", "--peg", "square", "--design", "uniform", "--count", "4",
                       "--out", str(out), "--no-progress", "--no-predictor", "--backend",
                       "sunrise", "--port", str(port), "--secret-file", str(secret_file),
                       timeout=120)
    finally:
        if isinstance(server, VersionRefusingServer):
            server.close()
            log = ""
        else:
            log = stop_server(server)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    if refusal == "secret":
        # The line `pegimp check` prints, found before any node starts.
        assert lines[0].startswith(
            f"FAIL handshake: the robot refused the shared secret from the file "
            f"{secret_file} (secret_file) (the Sunrise app at 127.0.0.1:{port}"), lines
        # The fake logged the one refusal: who and why, never a secret.
        refused = [line for line in log.splitlines() if "refused the handshake" in line]
        assert len(refused) == 1 and refused[0].startswith("refused the handshake of "
                                                           "127.0.0.1:"), log
        assert "auth" in refused[0]
        assert wrong not in log + done.stdout + done.stderr and TEST_SECRET not in log
    else:
        assert "speaks pegimp protocol 3" in lines[0] and \
            f"this PC speaks protocol {p.PROTOCOL_VERSION}" in lines[0], lines
        assert server.connections == 1
    # No trial was tried: a refusal is no outage to wait out.
    assert read_attempt_rows(out / ATTEMPTS_FILE) == []


def test_sigkill_of_the_cli_ends_every_node_and_resume_is_exact(tmp_path):
    out = tmp_path / "killed"
    base = ["campaign", "--peg", "triangle", "--design", "uniform", "--count", "40", "--out",
            str(out), "--no-progress", "--time-scale", "0.02", "--cells", "2"]
    process = subprocess.Popen(cli(*base), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               env=ENV)
    try:
        assert wait_until(lambda: len(result_ids(out)) >= 4, 120.0)
        nodes = pids_of(str(out / "params"))
        assert len(nodes) == 5  # scheduler, two bridges, recorder, predictor
        process.kill()  # what an OOM kill or a closed terminal does
        process.wait(timeout=10)
        killed_at = time.monotonic()
        assert wait_until(lambda: pids_of(str(out / "params")) == [], 10.0), \
            f"nodes still running: {pids_of(str(out / 'params'))}"
        gone_after = time.monotonic() - killed_at
        count = len(result_ids(out))
        time.sleep(2.0)
        assert len(result_ids(out)) == count  # nothing dispatched after the nodes ended
    finally:
        if process.poll() is None:
            process.kill()
        for pid in pids_of(str(out / "params")):
            os.kill(pid, signal.SIGKILL)
    print(f"nodes gone {gone_after:.2f} s after SIGKILL of the CLI")
    assert gone_after < 8.0
    resumed = run_cli(*base, "--resume")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    ids = result_ids(out)
    assert sorted(ids) == list(range(40)) and len(ids) == len(set(ids))
    assert "bag check: every trial of this run is in the bag" in resumed.stdout


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "busy"
    base = ["campaign", "--peg", "square", "--design", "uniform", "--count", "30", "--out",
            str(out), "--no-progress", "--no-predictor", "--no-record", "--time-scale", "0.05"]
    first = subprocess.Popen(cli(*base), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=ENV)
    try:
        assert wait_until(lambda: len(result_ids(out)) >= 1, 120.0)
        second = run_cli(*base, "--resume", timeout=60)
        assert second.returncode != 0
        message = second.stderr.strip().splitlines()
        assert len(message) == 1, second.stderr
        assert f"pid {first.pid}" in message[0] and socket.gethostname() in message[0]
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    ids = result_ids(out)
    assert len(ids) == len(set(ids))


def test_three_cells_under_load_bag_equals_results_repeatedly(tmp_path):
    """--cells 3 with a CPU burner beside it: every result of every run is in its bag."""
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        for run in range(3):
            out = tmp_path / f"load{run}"
            done = run_cli("campaign", "--peg", "cylinder", "--design", "uniform", "--count",
                           "30", "--seed", str(run), "--cells", "3", "--out", str(out),
                           "--no-progress", "--time-scale", "0.005", "--wrench-rate-hz", "50")
            assert done.returncode == 0, done.stdout + done.stderr
            assert "bag check: every trial of this run is in the bag (30 results)" in done.stdout
            assert sorted(result_ids(out)) == list(range(30))
    finally:
        burner.kill()
        burner.wait()


def test_a_stalled_recorder_delays_trials_but_runs_none_twice(tmp_path):
    """A recorder frozen past the confirmation timeout (disk stall) is waited for, not replaced."""
    out = tmp_path / "stalled"
    process = subprocess.Popen(
        cli("campaign", "--peg", "square", "--design", "uniform", "--count", "40", "--out",
            str(out), "--no-progress", "--time-scale", "0.02"),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    stopped: list[int] = []
    try:
        assert wait_until(lambda: len(result_ids(out)) >= 3, 120.0)
        stopped = pids_of(str(out / "params" / "recorder.yaml"))
        assert len(stopped) == 1
        os.kill(stopped[0], signal.SIGSTOP)
        held_at = len(result_ids(out))
        time.sleep(15.0)  # longer than the scheduler's 10 s confirmation timeout
        assert len(result_ids(out)) <= held_at + 1  # nothing counts while the bag is frozen
        os.kill(stopped[0], signal.SIGCONT)
        stopped = []
        output, _ = process.communicate(timeout=240)
    finally:
        for pid in stopped:
            os.kill(pid, signal.SIGCONT)
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    assert process.returncode == 0, output
    ids = result_ids(out)
    assert sorted(ids) == list(range(40))
    attempts = collections.Counter(a.trial_id for a in read_attempt_rows(out / ATTEMPTS_FILE))
    run_again = [t for t, n in attempts.items() if n > 1]
    assert max(attempts.values()) == 1, f"trials run again: {run_again}"
    scheduler_log = (out / "logs" / "trial_scheduler.log").read_text()
    assert "for the recorder to confirm" in scheduler_log  # the operator is told why
    assert "bag check: every trial of this run is in the bag" in output
