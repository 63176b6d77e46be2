"""Trials with lost wrench samples: recorded as such, left out of the analysis and counted."""

from __future__ import annotations

from pathlib import Path

from pegimp_ros.analysis.table import read_campaign_csv
from pegimp_ros.campaign.config import CampaignConfig
from pegimp_ros.campaign.plan import build_plan
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.robot.base import Outcome


def test_incomplete_trials_are_excluded_and_counted(tmp_path: Path) -> None:
    cfg = CampaignConfig(campaign_id="inc", pegs=("square",), design="uniform", count=6,
                         output_dir=str(tmp_path / "c"), seed=2)
    received = [40, 40, 31, 40, 0, 40]
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        for count in received:
            (dispatch,) = run.next_dispatches_for(("",))
            run.on_result("", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                                 Outcome.SUCCESS, wrench_samples=count,
                                                 wrench_samples_expected=40))
    table = read_campaign_csv(tmp_path / "c")
    assert len(table) == 4 and table.excluded["square"]["incomplete"] == 2
    everything = read_campaign_csv(tmp_path / "c", include_incomplete=True)
    assert len(everything) == 6 and "incomplete" not in everything.excluded.get("square", {})
