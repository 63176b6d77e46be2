"""`pegimp analyze` on an adaptive campaign that was killed and resumed states its stop rules.

Real ``pegimp campaign --design adaptive`` processes on loopback DDS over the published data
(PEGIMP_DATA_DIR): created with ``--budget N``, SIGKILLed, resumed (with the same budget, and
with a raised one), then analysed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosutil import wait_until

from pegimp_ros.campaign.store import RESULTS_FILE, read_results

pytestmark = pytest.mark.slow
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", *args]


def adaptive(data: Path, out: Path, budget: int, *extra: str) -> list[str]:
    return cli("campaign", "--design", "adaptive", "--backend", "replay", "--replay-data",
               str(data), "--no-predictor", "--no-progress", "--out", str(out), "--peg",
               "square", "--pool", "replay", "--seed", "3", "--time-scale", "0.01",
               "--budget", str(budget), *extra)


def labelled(out: Path) -> int:
    if not (out / RESULTS_FILE).exists():
        return 0
    return sum(1 for r in read_results(out / RESULTS_FILE).values()
               if r.outcome in ("SUCCESS", "PARTIAL", "FAILURE"))


def create_kill_resume(data: Path, out: Path, budget: int, resumed_budget: int) -> None:
    """Create with ``budget``, SIGKILL the CLI after 4 trials, resume with ``resumed_budget``."""
    process = subprocess.Popen(adaptive(data, out, budget), stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=ENV)
    try:
        assert wait_until(lambda: labelled(out) >= 4, 180.0)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    assert labelled(out) < budget, "the kill came after the campaign had finished"
    time.sleep(3.0)  # the nodes end once the CLI is gone
    resumed = subprocess.run(adaptive(data, out, resumed_budget, "--resume"),
                             capture_output=True, text=True, timeout=300, env=ENV)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert labelled(out) == resumed_budget


def analyze(directory: Path, out: Path) -> tuple[str, dict]:
    done = subprocess.run(cli("analyze", str(directory), "--out", str(out), "--no-progress",
                              "--repetitions", "20"),
                          capture_output=True, text=True, timeout=300, env=ENV)
    assert done.returncode == 0, done.stderr
    return ((out / "report.md").read_text(),
            json.loads((out / "results.json").read_text())["adaptive"])


def test_resumed_campaign_report_states_the_budget_it_was_created_with(paper_data_dir,
                                                                        tmp_path):
    out = tmp_path / "same"
    create_kill_resume(paper_data_dir, out, budget=11, resumed_budget=11)
    report, numbers = analyze(out, tmp_path / "report_same")
    assert "budget 11 trials" in report
    assert numbers["config"]["budget"] == 11
    assert [run["budget"] for run in numbers["runs"]] == [11, 11]
    assert "budget 11 trials (resumed once with the same stop rules)" in report
    assert numbers["pegs"]["square"]["trials"] == 11


def test_raised_budget_on_resume_is_reported_beside_the_created_one(paper_data_dir, tmp_path):
    out = tmp_path / "raised"
    create_kill_resume(paper_data_dir, out, budget=9, resumed_budget=13)
    report, numbers = analyze(out, tmp_path / "report_raised")
    assert numbers["config"]["budget"] == 9
    assert [run["budget"] for run in numbers["runs"]] == [9, 13]
    section = report.split("## Adaptive campaign", 1)[1]
    assert "created with budget 9 trials" in section
    assert "last run (resumed) with budget 13 trials" in section
    assert numbers["pegs"]["square"]["trials"] == 13


def test_a_torn_run_record_is_skipped_and_the_next_run_is_kept(tmp_path):
    from pegimp_ros.adaptive.planner import RUNS_FILE, read_runs, record_run
    from pegimp_ros.campaign.config import CampaignConfig

    def config(budget: int) -> CampaignConfig:
        return CampaignConfig(campaign_id="c", pegs=("square",), design="adaptive",
                              output_dir=str(tmp_path), budget=budget)

    record_run(tmp_path, config(9))
    with open(tmp_path / RUNS_FILE, "a", encoding="utf-8") as handle:
        handle.write("2026-12-16T10:00:00+0000,0")  # a crash in the middle of a line
    record_run(tmp_path, config(13))
    assert [(run["target_successes"], run["budget"]) for run in read_runs(tmp_path)] == \
        [(0, 9), (0, 13)]
    assert read_runs(tmp_path / "nothing") == []
