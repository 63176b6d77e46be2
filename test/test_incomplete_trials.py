"""Trials with lost wrench samples: recorded as such, kept and counted, left out on request."""

from __future__ import annotations

from pathlib import Path

from pegimp_ros.campaign.config import CampaignConfig
from pegimp_ros.campaign.plan import build_plan
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.cli.main import main
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.records import read_table


def test_incomplete_trials_are_kept_and_counted_or_left_out(tmp_path: Path) -> None:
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
    table = read_table(tmp_path / "c")
    assert len(table) == 6 and table.incomplete_kept() == {"square": 2}
    assert table.wrench_incomplete.tolist() == [c != 40 for c in received]
    assert "incomplete" not in table.excluded.get("square", {})
    complete = read_table(tmp_path / "c", exclude_incomplete=True)
    assert len(complete) == 4 and complete.excluded["square"]["incomplete"] == 2

    for option, line in (([], "2 trials have incomplete wrench data (samples lost on the way); "
                               "the statistics include them"),
                         (["--exclude-incomplete"], "2 trials with incomplete wrench data "
                                                    "(samples lost on the way) excluded too.")):
        out = tmp_path / f"out{len(option)}"
        assert main(["analyze", str(tmp_path / "c"), "--out", str(out), "--repetitions", "20",
                     "--no-progress", "--no-figures", *option]) == 0
        assert line in (out / "report.md").read_text()
