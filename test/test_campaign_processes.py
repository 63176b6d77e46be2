"""Campaigns through the real node processes on the fake robot (loopback DDS).

Crash tests: SIGKILL the scheduler and restart it; SIGKILL a bridge and start a new one.
"""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import CampaignStatus
from pegimp_ros.campaign.cell import LocalCell
from pegimp_ros.campaign.store import RESULTS_FILE, TRIALS_FILE, read_plan, read_results
from pegimp_ros.nodes.common import LATCHED_QOS

pytestmark = pytest.mark.slow


def results(directory: Path) -> dict:
    return read_results(directory / RESULTS_FILE)


def results_lines(directory: Path) -> list[str]:
    path = directory / RESULTS_FILE
    return path.read_text().splitlines()[1:] if path.exists() else []


def scheduler_parameters(directory: Path, **changes) -> dict:
    values = {"campaign_id": "crash", "pegs": ["square"], "design": "uniform", "count": 40,
              "seed": 9, "output_dir": str(directory), "trial_timeout_s": 1.0,
              "max_retries": 3, "status_period_s": 0.2}
    values.update(changes)
    return values


def bridge_parameters(**changes) -> dict:
    values = {"backend": "sim", "time_scale": 0.004, "wrench_rate_hz": 20.0, "seed": 9}
    values.update(changes)
    return values


def run_cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def test_small_campaign_every_trial_once_and_status_agrees(tmp_path, ros_context):
    import rclpy

    directory = tmp_path / "small"
    watcher = rclpy.create_node("status_watcher", context=ros_context)
    statuses = Collector(watcher, CampaignStatus, "/pegimp/campaign_status", LATCHED_QOS)
    with Spinner(ros_context, watcher), LocalCell(directory) as cell:
        bridge = cell.add("bridge", "robot_bridge", bridge_parameters())
        scheduler = cell.add("scheduler", "trial_scheduler",
                             scheduler_parameters(directory, count=30, design="uniform"))
        cell.start(bridge)
        cell.start(scheduler)
        assert scheduler.wait(120.0) == 0, scheduler.log_tail()
        assert statuses.wait_for(lambda m: any(s.finished for s in m), 10.0)
    watcher.destroy_node()
    rows = results(directory)
    plan = read_plan(directory / TRIALS_FILE)
    assert sorted(rows) == [t.trial_id for t in plan] == list(range(30))
    assert all(row.outcome in ("SUCCESS", "PARTIAL", "FAILURE") for row in rows.values())
    for trial in plan:
        assert rows[trial.trial_id].parameters == trial.parameters
    final = next(s for s in statuses.messages if s.finished)
    counts = collections.Counter(row.outcome for row in rows.values())
    assert (final.trials_total, final.trials_done) == (30, 30)
    assert (final.succeeded, final.partial, final.failed, final.aborted_attempts) == (
        counts["SUCCESS"], counts["PARTIAL"], counts["FAILURE"], counts["ABORTED"])
    assert final.success_rate == pytest.approx(counts["SUCCESS"] / 30)


def test_scheduler_killed_midway_resumes_exactly_once(tmp_path):
    directory = tmp_path / "killed"
    with LocalCell(directory) as cell:
        bridge = cell.add("bridge", "robot_bridge", bridge_parameters())
        cell.start(bridge)
        first = cell.add("scheduler", "trial_scheduler", scheduler_parameters(directory))
        cell.start(first)
        assert wait_until(lambda: len(results_lines(directory)) >= 10, 60.0), first.log_tail()
        first.process.send_signal(signal.SIGKILL)
        first.wait(10.0)
        done_before = len(results(directory))
        assert 10 <= done_before < 40
        second = cell.add("scheduler2", "trial_scheduler", scheduler_parameters(directory))
        cell.start(second)
        assert second.wait(120.0) == 0, second.log_tail()
        assert "resuming with" in second.log_tail(200)
    lines = results_lines(directory)
    ids = [int(line.split(",")[0]) for line in lines]
    assert sorted(ids) == list(range(40)), "every trial exactly once"


def test_bridge_killed_midway_its_trial_is_retried(tmp_path):
    directory = tmp_path / "bridge_killed"
    with LocalCell(directory) as cell:
        bridge = cell.add("bridge", "robot_bridge", bridge_parameters(time_scale=0.02))
        cell.start(bridge)
        scheduler = cell.add("scheduler", "trial_scheduler",
                             scheduler_parameters(directory, count=12))
        cell.start(scheduler)
        assert wait_until(lambda: len(results_lines(directory)) >= 3, 60.0), scheduler.log_tail()
        bridge.process.send_signal(signal.SIGKILL)
        bridge.wait(10.0)
        killed_at = len(results(directory))
        replacement = cell.add("bridge2", "robot_bridge", bridge_parameters(time_scale=0.02))
        cell.start(replacement)
        assert scheduler.wait(120.0) == 0, scheduler.log_tail()
    rows = results(directory)
    assert sorted(rows) == list(range(12))
    assert killed_at < 12
    retried = [row for row in rows.values() if row.attempts > 1]
    assert retried, "the trial in flight on the killed bridge must have been retried"
    assert all(row.outcome in ("SUCCESS", "PARTIAL", "FAILURE") for row in rows.values())


def test_three_cells_exactly_once_all_used(tmp_path):
    out = tmp_path / "three"
    completed = run_cli("campaign", "--peg", "square", "--peg", "hexagon", "--design", "uniform",
                        "--count", "45", "--cells", "3", "--out", str(out), "--no-progress",
                        "--no-predictor", "--no-record", "--seed", "2")
    assert completed.returncode == 0, completed.stderr + completed.stdout
    rows = results(out)
    assert sorted(rows) == list(range(90))
    cells = collections.Counter(row.cell for row in rows.values())
    assert set(cells) == {"/cell1", "/cell2", "/cell3"}
    assert "per cell:" in completed.stdout


def test_limit_then_resume_completes(tmp_path):
    out = tmp_path / "limited"
    base = ["campaign", "--peg", "cylinder", "--design", "uniform", "--count", "25",
            "--out", str(out), "--no-progress", "--no-predictor", "--no-record"]
    first = run_cli(*base, "--limit", "10")
    assert first.returncode == 0, first.stderr
    assert len(results(out)) == 10
    refused = run_cli(*base)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    second = run_cli(*base, "--resume")
    assert second.returncode == 0, second.stderr
    assert sorted(results(out)) == list(range(25))


@pytest.mark.parametrize("args, message", [
    (["--peg", "octagon"], "unknown peg 'octagon'"),
    (["--peg", "square", "--design", "grid"], "unknown design 'grid'"),
    (["--peg", "square", "--design", "uniform", "--count", "0"], "count > 0"),
    (["--peg", "square", "--out", "/proc/pegimp-not-writable"], "cannot create output directory"),
])
def test_bad_campaign_configs_fail_fast(tmp_path, args, message):
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path / "bad")]
    completed = run_cli("campaign", *args, "--no-progress", timeout=60.0)
    assert completed.returncode == 2
    assert message in completed.stderr
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "bad" / "logs").exists()  # failed before any node was started


def test_resume_dir_alone_continues_a_renamed_copy_as_configured(tmp_path):
    import shutil

    import yaml

    first = tmp_path / "first"
    created = run_cli("campaign", "--peg", "cylinder", "--design", "uniform", "--count", "6",
                      "--seed", "3", "--wrench-rate-hz", "20", "--max-retries", "4",
                      "--out", str(first), "--limit", "2", "--no-progress", "--no-predictor",
                      "--no-record")
    assert created.returncode == 0, created.stderr
    copy = tmp_path / "copied_elsewhere"
    shutil.copytree(first, copy)
    refused = run_cli("campaign", "--resume", str(copy), "--count", "7", timeout=60.0)
    assert refused.returncode == 2
    assert "(count: 6 there, 7 now)" in refused.stderr
    resumed = run_cli("campaign", "--resume", str(copy), "--no-progress")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    # the id of campaign.yaml, and the backend of the first run (options.yaml)
    assert "campaign first (design uniform, backend sim): 6 trials recorded" in resumed.stdout
    assert sorted(results(copy)) == list(range(6)) and sorted(results(first)) == [0, 1]
    # The options beyond the configuration are the first run's (options.yaml), not defaults.
    bridge = yaml.safe_load((copy / "params" / "robot_bridge.yaml").read_text())
    assert bridge["/robot_bridge"]["ros__parameters"]["wrench_rate_hz"] == 20.0
    scheduler = yaml.safe_load((copy / "params" / "trial_scheduler.yaml").read_text())
    assert scheduler["/trial_scheduler"]["ros__parameters"]["max_retries"] == 4


def test_a_garbled_results_row_on_resume_is_one_line_and_frees_the_directory(tmp_path):
    from pegimp_ros.campaign.lock import CampaignLock

    out = tmp_path / "garbled"
    base = ["campaign", "--peg", "square", "--design", "uniform", "--count", "4",
            "--out", str(out), "--no-progress", "--no-predictor", "--no-record"]
    assert run_cli(*base, "--limit", "2").returncode == 0
    path = out / RESULTS_FILE
    good = path.read_text()
    lines = good.splitlines(keepends=True)
    fields = lines[2].split(",")
    fields[11] = "two"  # the attempts column of the second trial (line 3)
    path.write_text("".join([*lines[:2], ",".join(fields), *lines[3:]]))
    logs = sorted((out / "logs").iterdir())
    completed = run_cli(*base, "--resume", timeout=60.0)
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert completed.stderr.strip().splitlines() == [
        f"pegimp campaign: error: {path}: unreadable row 3: invalid literal for int() with "
        "base 10: 'two'"]
    assert sorted((out / "logs").iterdir()) == logs  # refused before any node started
    CampaignLock.acquire(out, wait_s=0.0, use_inherited=False).release()
    path.write_text(good)
    assert run_cli(*base, "--resume").returncode == 0
    assert sorted(results(out)) == [0, 1, 2, 3]


def test_mismatched_resume_is_refused(tmp_path):
    out = tmp_path / "mismatch"
    base = ["campaign", "--peg", "square", "--design", "uniform", "--out", str(out),
            "--no-progress", "--no-predictor", "--no-record"]
    assert run_cli(*base, "--count", "5").returncode == 0
    before = (out / RESULTS_FILE).read_bytes()
    completed = run_cli(*base, "--count", "6", "--resume")
    assert completed.returncode == 2
    assert "belongs to another campaign configuration" in completed.stderr
    assert "count: 5 there, 6 now" in completed.stderr
    assert (out / RESULTS_FILE).read_bytes() == before


def test_suggested_design_without_predictor_is_a_clear_error(tmp_path):
    directory = tmp_path / "no_predictor"
    with LocalCell(directory) as cell:
        scheduler = cell.add("scheduler", "trial_scheduler", scheduler_parameters(
            directory, design="suggested", count=3, service_timeout_s=1.0))
        cell.start(scheduler)
        assert scheduler.wait(60.0) == 2
        assert "needs the predictor" in scheduler.log_tail()
    assert not (directory / RESULTS_FILE).exists()


def test_suggested_design_runs_the_predictors_sets(tmp_path):
    out = tmp_path / "suggested"
    model = os.environ.get("PEGIMP_TEST_MODEL", "")
    completed = run_cli("campaign", "--peg", "square", "--design", "suggested", "--count", "6",
                        "--min-probability", "0.5", "--out", str(out), "--no-progress",
                        "--no-record", *(["--model", model] if model else []))
    assert completed.returncode == 0, completed.stderr + completed.stdout
    rows = results(out)
    assert sorted(rows) == list(range(6))
    log = (out / "logs" / "trial_scheduler.log").read_text()
    assert "suggested 6 sets for square" in log


def _pids_of(fragment: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if fragment in command:
                pids.append(int(entry.name))
    return pids


def test_campaign_restarts_a_killed_bridge_and_completes(tmp_path):
    out = tmp_path / "respawn"
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square", "--design",
         "uniform", "--count", "15", "--out", str(out), "--no-progress", "--no-predictor",
         "--no-record", "--time-scale", "0.02", "--trial-timeout", "1.0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        assert wait_until(lambda: len(results_lines(out)) >= 3, 60.0)
        (pid,) = _pids_of(str(out / "params" / "robot_bridge.yaml"))
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = process.communicate(timeout=180)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, stderr
    assert "robot_bridge exited with code -9; restarting it" in stderr
    rows = results(out)
    assert sorted(rows) == list(range(15))
    assert any(row.attempts > 1 for row in rows.values())


def test_ctrl_c_stops_every_node_and_resume_finishes(tmp_path):
    out = tmp_path / "interrupted"
    base = ["campaign", "--peg", "hexagon", "--design", "uniform", "--count", "20", "--out",
            str(out), "--no-progress", "--no-predictor", "--time-scale", "0.02"]
    process = subprocess.Popen([sys.executable, "-m", "pegimp_ros.cli.main", *base],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        assert wait_until(lambda: len(results_lines(out)) >= 3, 60.0)
        process.send_signal(signal.SIGINT)
        stdout, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130
    assert "continue with --resume" in stdout
    assert _pids_of(str(out / "params")) == []  # every node process has ended
    done = len(results(out))
    assert 3 <= done < 20
    resumed = run_cli(*base, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert sorted(int(line.split(",")[0]) for line in results_lines(out)) == list(range(20))
    assert (out / "bag").is_dir() and (out / "bag_1").is_dir()  # the first bag is kept


def test_ctrl_c_names_the_results_in_flight_and_they_run_again_on_resume(tmp_path, capsys):
    """After a clean stop, outcomes in the bag but not yet in results.csv (held for the
    recorder's confirmation) are no bag error; in a run that was not stopped they are."""
    from pegimp_ros.campaign.bag_check import bag_results
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.summary import summarise
    from pegimp_ros.campaign.supervisor import ExitCode
    from pegimp_ros.core.outcome import FINAL_OUTCOMES

    out = tmp_path / "in_flight"
    base = ["campaign", "--peg", "square", "--design", "uniform", "--count", "120", "--out",
            str(out), "--no-progress", "--no-predictor", "--cells", "2", "--time-scale", "0"]
    process = subprocess.Popen([sys.executable, "-m", "pegimp_ros.cli.main", *base],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        assert wait_until(lambda: len(results_lines(out)) >= 5, 120.0)
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == ExitCode.INTERRUPTED, stdout + stderr
    assert "does not match" not in stderr and "error" not in stderr, stderr
    lines = stdout.strip().splitlines()
    assert lines[-1] == "interrupted: continue with --resume", stdout
    final = {o.name for o in FINAL_OUTCOMES}

    def in_flight() -> list[int]:
        ledger = results(out)
        return sorted(t for t, names in bag_results([out / "bag"], "in_flight").items()
                      if names & final and t not in ledger)

    # The scheduler waits briefly for results in flight at a stop, so often none is left;
    # when one is, the command said so.
    if in_flight():
        assert _in_flight_line(len(in_flight())) in lines, stdout
    # Results in flight, made certain: the ledger's last rows taken back (each row is in the
    # bag, since a row is written only once the recorder confirmed it), as a stop a moment
    # earlier would have left them.
    rows = (out / "results.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (out / "results.csv").write_text("".join(rows[:-3]), encoding="utf-8")
    held = len(in_flight())
    assert held >= 3, held
    config = CampaignConfig(campaign_id="in_flight", pegs=("square",), design="uniform",
                            count=120, output_dir=str(out), cells=("/cell1", "/cell2"))
    capsys.readouterr()
    assert summarise(config, out, [out / "bag"], {}, interrupted=True) == ExitCode.INTERRUPTED
    said = capsys.readouterr()
    assert _in_flight_line(held) in said.out.splitlines() and "error" not in said.err, said
    # The same directory, as if nothing had stopped the run: a real mismatch, an error.
    assert summarise(config, out, [out / "bag"], {}, interrupted=False) == ExitCode.FAILED
    assert (f"error: the bag does not match results.csv: {held} trials with an "
            f"outcome in the bag are not in results.csv") in capsys.readouterr().err
    resumed = run_cli(*base, "--resume")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    ids = [int(line.split(",")[0]) for line in results_lines(out)]
    assert sorted(ids) == list(range(120)), "every trial once, those in flight included"


def _in_flight_line(count: int) -> str:
    return (f"stopped: {count} trials whose results were in flight run again on resume"
            if count > 1 else "stopped: 1 trial whose result was in flight runs again on resume")


def test_no_command_before_the_recorder_listens_to_results(tmp_path, ros_context):
    """With result_subscribers=2 the scheduler waits for a second result subscriber."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from pegimp_msgs.msg import TrialCommand, TrialResult
    from pegimp_ros.nodes.common import RELIABLE_QOS

    directory = tmp_path / "gated"
    watcher = rclpy.create_node("gate_watcher", context=ros_context)
    commands = Collector(watcher, TrialCommand, "/pegimp/trial_command", RELIABLE_QOS)
    with Spinner(ros_context, watcher), LocalCell(directory) as cell:
        bridge = cell.add("bridge", "robot_bridge", bridge_parameters())
        scheduler = cell.add("scheduler", "trial_scheduler", scheduler_parameters(
            directory, count=5, command_subscribers=2, result_subscribers=2,
            discovery_timeout_s=1.0))
        statuses = Collector(watcher, CampaignStatus, "/pegimp/campaign_status", LATCHED_QOS)
        diagnostics = Collector(watcher, DiagnosticArray, "/diagnostics", 10)
        cell.start(bridge)
        cell.start(scheduler)
        # The watcher listens to commands (2 command subscribers) but not to results. Proof
        # that the scheduler has found both command subscribers and holds back for the second
        # result subscriber: its log says so, then it keeps publishing its status.
        assert wait_until(lambda: "holding commands for /: fewer than 2 result subscribers"
                          in scheduler.log_tail(50), 120.0), scheduler.log_tail()
        count = len(statuses.messages)
        assert statuses.wait_count(count + 5, 30.0), "the scheduler stopped ticking"
        assert commands.messages == [], "a command went out before results were heard"
        assert scheduler.running and statuses.messages[-1].trials_done == 0
        # The bridge knows the watcher (its diagnostics reach it), so it matches the stand-in
        # below as soon as the scheduler does and misses none of its results.
        assert diagnostics.wait_for(lambda arrays: any(
            "robot connection" in status.name for a in arrays for status in a.status), 60.0)
        recorder_stand_in = Collector(watcher, TrialResult, "/pegimp/trial_result",
                                      RELIABLE_QOS)
        assert scheduler.wait(120.0) == 0, scheduler.log_tail()
        assert recorder_stand_in.wait_count(5, 10.0), \
            f"results heard: {[r.trial_id for r in recorder_stand_in.messages]}"
    watcher.destroy_node()
    assert sorted(results(directory)) == list(range(5))
