"""`pegimp analyze` on an adaptive campaign: the section "Adaptive campaign" with its figures."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from pegimp_ros.adaptive.planner import AdaptivePlanner
from pegimp_ros.campaign.config import CampaignConfig
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.core.impedance import draw_candidates
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.robot.replay.data import ReplayData


def make_campaign(tmp_path: Path, budget: int = 30) -> tuple[Path, int, int]:
    """A finished adaptive campaign over a replay pool of 200 sets (the core, no DDS)."""
    x = draw_candidates(np.random.default_rng(5), 200, damping_decimals=1)
    success = x[:, 2] > 750
    partial = success | (x[:, 2] > 450)
    data = tmp_path / "data"
    data.mkdir()
    write_paper_file(data / "parameters_square.txt", x, success, partial)
    config = CampaignConfig(campaign_id="adapt", pegs=("square",), design="adaptive",
                            output_dir=str(tmp_path / "campaign"), seed=2, pool="replay",
                            replay_data=str(data), budget=budget)
    replay = ReplayData.load(data)
    with CampaignStore.open(config, lambda: []) as store:
        run = CampaignRun(store, ("",), 10.0, 2, planner=AdaptivePlanner(config, store))
        while not run.finished:
            for dispatch in run.next_dispatches_for(("",)):
                (recorded,) = replay.lookup("square", dispatch.trial.parameters)
                run.on_result(dispatch.cell, AttemptResult(
                    dispatch.trial.trial_id, dispatch.attempt, recorded.outcome))
        assert run.complete
    return Path(config.output_dir), int(success.sum()), len(x)


def analyze(directory: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", "analyze",
                           str(directory), "--out", str(out), "--no-progress",
                           "--repetitions", "20"],
                          capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def test_report_has_successes_against_trials_and_the_feasibility_map(tmp_path):
    directory, successes, total = make_campaign(tmp_path)
    out = tmp_path / "report"
    done = analyze(directory, out)
    assert done.returncode == 0, done.stderr
    report = (out / "report.md").read_text()
    assert "## Adaptive campaign" in report
    assert (f"hypergeometric expectation: random draws without replacement from the pool's "
            f"{total} recorded sets, {successes} of them successes") in report
    assert (out / "adaptive_successes_square.png").stat().st_size > 0
    assert (out / "adaptive_map_square.png").stat().st_size > 0
    numbers = json.loads((out / "results.json").read_text())["adaptive"]["pegs"]["square"]
    assert numbers["trials"] == 30
    rows = sorted((r for r in campaign_rows(directory)), key=lambda r: r.trial_id)
    assert numbers["cumulative_successes"] == list(np.cumsum(
        [r.outcome == "SUCCESS" for r in rows]))
    assert numbers["reference"]["mean"][-1] == 30 * successes / total
    # k_z alone decides the outcome here: the map's first axis must be k_z.
    assert numbers["map"]["axes"][0] == "k_z"


def campaign_rows(directory: Path) -> list:
    from pegimp_ros.campaign.store import RESULTS_FILE, read_results

    return list(read_results(directory / RESULTS_FILE).values())


def test_other_designs_get_no_adaptive_section(tmp_path):
    from pegimp_ros.campaign.plan import build_plan

    config = CampaignConfig(campaign_id="fixed", pegs=("square",), design="uniform", count=10,
                            output_dir=str(tmp_path / "fixed"), seed=1)
    with CampaignStore.open(config, lambda: build_plan(config)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        while not run.finished:
            for dispatch in run.next_dispatches_for(("",)):
                outcome = (Outcome.SUCCESS if dispatch.trial.trial_id % 3 == 0
                           else Outcome.FAILURE)
                run.on_result(dispatch.cell, AttemptResult(dispatch.trial.trial_id,
                                                           dispatch.attempt, outcome))
    done = analyze(Path(config.output_dir), tmp_path / "report")
    assert done.returncode == 0, done.stderr
    assert "Adaptive campaign" not in (tmp_path / "report" / "report.md").read_text()
