"""The adaptive design in the ROS-free campaign core: the plan grows, stop rules, resume.

The robot side is a table of outcomes for a pool of sets (what the replay backend answers);
the learner, the planner, the run and the store are the real ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.adaptive.planner import AdaptivePlanner
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.plan import build_plan
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun, Dispatch
from pegimp_ros.campaign.store import TRIALS_FILE, CampaignStore, read_plan
from pegimp_ros.core.impedance import PARAMETER_NAMES, draw_candidates
from pegimp_ros.core.outcome import Outcome


def pool_rows(n: int = 80, seed: int = 0) -> np.ndarray:
    return draw_candidates(np.random.default_rng(seed), n, damping_decimals=1)


def truth(row: tuple[float, ...]) -> Outcome:
    """Success where k_z is high, partial in the middle: a learnable feasible region."""
    k_z = row[2]
    return Outcome.SUCCESS if k_z > 700 else Outcome.PARTIAL if k_z > 400 else Outcome.FAILURE


def write_pool(path: Path, rows: np.ndarray) -> Path:
    path.write_text(",".join(PARAMETER_NAMES) + "\n" + "".join(
        ",".join(f"{v:g}" for v in row) + "\n" for row in rows))
    return path


def config(tmp_path: Path, pool: Path, **changes: object) -> CampaignConfig:
    values: dict = dict(campaign_id="a", pegs=("square",), design="adaptive",
                        output_dir=str(tmp_path / "campaign"), seed=3, pool=str(pool),
                        budget=20)
    values.update(changes)
    return CampaignConfig(**values)


def open_run(cfg: CampaignConfig, cells: tuple[str, ...] = ("",)) -> CampaignRun:
    store = CampaignStore.open(cfg, lambda: build_plan(cfg))
    return CampaignRun(store, cells, 10.0, 2, planner=AdaptivePlanner(cfg, store))


def answer(run: CampaignRun, dispatch: Dispatch, rejected: set[tuple] = frozenset(),
           outcome: Outcome | None = None) -> None:
    values = dispatch.trial.parameters.as_tuple()
    if outcome is not None:
        report = AttemptResult(dispatch.trial.trial_id, dispatch.attempt, outcome)
    elif values in rejected:
        report = AttemptResult(dispatch.trial.trial_id, dispatch.attempt, Outcome.REJECTED,
                               "not in the replay data", invalid=True)
    else:
        report = AttemptResult(dispatch.trial.trial_id, dispatch.attempt, truth(values))
    run.on_result(dispatch.cell, report)


def drive(run: CampaignRun, cells: tuple[str, ...] = ("",), stop_after: int | None = None,
          rejected: set[tuple] = frozenset()) -> int:
    """Run until the campaign is finished (or ``stop_after`` results); returns results given."""
    given = 0
    while not run.finished and (stop_after is None or given < stop_after):
        dispatches = run.next_dispatches_for(cells)
        assert dispatches or run.finished, "nothing dispatched and not finished"
        for dispatch in dispatches:
            answer(run, dispatch, rejected)
            given += 1
    return given


def test_plan_grows_with_ids_and_budget_is_kept(tmp_path):
    cfg = config(tmp_path, write_pool(tmp_path / "pool.csv", pool_rows()), budget=15, batch=4)
    run = open_run(cfg, ("/c1", "/c2"))
    assert len(run.store.plan) == 0 and not run.finished
    drive(run, ("/c1", "/c2"))
    plan = read_plan(Path(cfg.output_dir) / TRIALS_FILE)
    assert [t.trial_id for t in plan] == list(range(15))
    assert sorted(run.store.finished) == list(range(15)) and run.complete
    assert len({t.parameters.as_tuple() for t in plan}) == 15  # no pool set twice
    assert run.planner is not None and "budget of 15 trials used" in \
        run.planner.stop_reason("square")
    run.store.close()


def test_target_cancels_queued_proposals_and_lets_flights_finish(tmp_path):
    cfg = config(tmp_path, write_pool(tmp_path / "pool.csv", pool_rows()), budget=0,
                 target_successes=2, batch=6)
    run = open_run(cfg, ("/c1", "/c2", "/c3"))
    first = run.next_dispatches_for(("/c1", "/c2", "/c3"))
    assert len(first) == 3 and len(run.store.plan) == 6  # one batch of six, three sent
    answer(run, first[0], outcome=Outcome.SUCCESS)
    (third,) = run.next_dispatches_for(("/c1",))  # the idle cell takes a queued proposal
    assert third.trial.trial_id == 3
    answer(run, first[1], outcome=Outcome.SUCCESS)  # the target is reached now
    assert not run.finished  # trials 2 and 3 are still in flight
    assert not run.next_dispatches_for(("/c2",))  # the queued proposals 4, 5 are cancelled
    answer(run, first[2], outcome=Outcome.FAILURE)  # the flights finish and are recorded
    answer(run, third, outcome=Outcome.SUCCESS)
    assert run.finished and run.complete
    rows = run.store.finished
    assert sorted(rows) == [0, 1, 2, 3]
    assert [rows[i].outcome for i in range(4)] == ["SUCCESS", "SUCCESS", "FAILURE", "SUCCESS"]
    assert len(run.store.plan) == 6  # proposed, never sent: in trials.csv without outcome
    run.store.close()


def test_rejected_sets_are_no_trials_and_never_proposed_again(tmp_path):
    rows = pool_rows(30)
    refused = {tuple(float(v) for v in r) for r in rows[:10]}
    cfg = config(tmp_path, write_pool(tmp_path / "pool.csv", rows), budget=20)
    run = open_run(cfg)
    drive(run, rejected=refused)
    finished = list(run.store.finished.values())
    labelled = [r for r in finished if r.outcome != "REJECTED"]
    assert len(labelled) == 20 and run.complete
    rejected = [r.parameters.as_tuple() for r in finished if r.outcome == "REJECTED"]
    assert rejected and len(rejected) == len(set(rejected))
    run.store.close()


def test_pool_used_up_by_trials_and_rejections_completes(tmp_path):
    rows = pool_rows(12)
    refused = {tuple(float(v) for v in r) for r in rows[:5]}
    cfg = config(tmp_path, write_pool(tmp_path / "pool.csv", rows), budget=50)
    run = open_run(cfg)
    drive(run, rejected=refused)
    assert len(run.store.finished) == 12 and run.complete
    assert "every set of the pool was tried or rejected" in run.planner.stop_reason("square")
    run.store.close()


@pytest.mark.parametrize("batch", [0, 3])
def test_resume_after_a_crash_proposes_the_same_sets(tmp_path, batch):
    pool = write_pool(tmp_path / "pool.csv", pool_rows())
    reference = config(tmp_path / "ref", pool, batch=batch)
    run = open_run(reference)
    drive(run)
    run.store.close()
    crashed = config(tmp_path / "crash", pool, batch=batch)
    run = open_run(crashed)
    drive(run, stop_after=7)
    run.next_dispatches_for(("",))  # one more in flight when the process dies
    run.store.close()
    with open(Path(crashed.output_dir) / TRIALS_FILE, "a") as handle:
        handle.write("99,squ")  # torn proposal line
    run = open_run(crashed)
    assert len(run.store.plan) in (8, 9)  # the torn line is gone; pending ones run first
    drive(run)
    run.store.close()

    def sets(cfg: CampaignConfig) -> list:
        return [(t.trial_id, t.parameters.as_tuple())
                for t in read_plan(Path(cfg.output_dir) / TRIALS_FILE)]

    assert sets(crashed) == sets(reference) and len(sets(reference)) == 20


def test_config_needs_a_stop_rule_and_a_known_goal(tmp_path):
    pool = write_pool(tmp_path / "pool.csv", pool_rows())
    with pytest.raises(CampaignConfigError, match="needs a stop rule"):
        config(tmp_path, pool, budget=0)
    with pytest.raises(CampaignConfigError, match="unknown goal"):
        config(tmp_path, pool, goal="fast")
    with pytest.raises(CampaignConfigError, match="pool replay needs"):
        config(tmp_path, "replay")


def test_proposal_after_1000_recorded_trials_continues_the_plan(tmp_path):
    """(Its time is measured by scripts/bench_adaptive_campaign, not asserted here.)"""
    rows = pool_rows(5000, seed=1)
    cfg = config(tmp_path, write_pool(tmp_path / "pool.csv", rows), budget=1001)
    store = CampaignStore.open(cfg, lambda: build_plan(cfg))
    planner = AdaptivePlanner(cfg, store)
    from pegimp_ros.campaign.store import PlannedTrial, ResultRow
    from pegimp_ros.core.impedance import ImpedanceParameters

    trials = [PlannedTrial(i, "square", ImpedanceParameters.from_sequence(r))
              for i, r in enumerate(rows[:1000])]
    store.add_trials(trials)
    for t in trials:
        store.append(ResultRow(t.trial_id, "square", t.parameters,
                               truth(t.parameters.as_tuple()).name, 1, 0.0, 0.0, 0.0, "t", "/",
                               "", 0.0))
    new = planner.top_up(1, 0, set())
    assert len(new) == 1 and new[0].trial_id == 1000
    assert new[0].parameters.as_tuple() not in {t.parameters.as_tuple() for t in trials}
    store.close()
