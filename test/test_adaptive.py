"""The adaptive learner (ROS-free): replayable proposals, limits, pool, stop rules, priors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from pegimp_ros.adaptive.learner import (
    AdaptiveLearner,
    Finished,
    bootstrap_index,
    finished_from_rows,
    prior_probability,
    random_order_trials,
)
from pegimp_ros.core.impedance import ImpedanceError, ImpedanceParameters, validate_array


def region_outcome(x: np.ndarray) -> str:
    """A synthetic cell: success needs stiff z and stiff C with soft x; partial needs stiff z."""
    if x[2] > 700 and x[5] > 80 and x[0] < 300:
        return "SUCCESS"
    return "PARTIAL" if x[2] > 500 else "FAILURE"


def synthetic_pool(seed: int = 0, n: int = 3000) -> np.ndarray:
    from pegimp_ros.adaptive.learner import draw_free_candidates

    return draw_free_candidates(np.random.default_rng(seed), n)


def run(learner: AdaptiveLearner, target: int, cap: int = 400, batch: int = 1) -> list[Finished]:
    finished: list[Finished] = []
    while not learner.stop(finished, target_successes=target, budget=cap)[0]:
        for x in learner.propose(finished, batch):
            finished.append(Finished(tuple(x), region_outcome(x)))
    return finished


def test_same_trials_and_seed_give_the_same_next_sets() -> None:
    pool = synthetic_pool()
    finished = run(AdaptiveLearner("square", seed=3, pool=pool), target=5)
    resumed = AdaptiveLearner("square", seed=3, pool=pool)  # a fresh process after a crash
    first = AdaptiveLearner("square", seed=3, pool=pool).propose(finished, 4)
    assert np.array_equal(first, resumed.propose(finished, 4))
    other_seed = AdaptiveLearner("square", seed=4, pool=pool).propose(finished[:3], 4)
    assert not np.array_equal(other_seed, AdaptiveLearner("square", seed=3,
                                                          pool=pool).propose(finished[:3], 4))


def test_learner_finds_successes_far_faster_than_random_order() -> None:
    pool = synthetic_pool()
    labels = np.array([region_outcome(x) == "SUCCESS" for x in pool])
    random_trials = np.median([random_order_trials(labels, 20, s) for s in range(5)])
    finished = run(AdaptiveLearner("square", seed=0, pool=pool), target=20)
    successes = [f for f in finished if f.outcome == "SUCCESS"]
    assert len(successes) == 20
    assert len(finished) < random_trials / 3, (len(finished), random_trials)
    # Spread, not twenty copies of one point: distinct sets over a good part of the region.
    points = np.array([f.x for f in successes])
    assert len({tuple(p) for p in points}) == 20
    assert np.ptp(points[:, 1]) > 400.0, "k_y is free inside the region: the sets should vary it"


def test_free_proposals_stay_inside_the_renderable_limits_at_the_datas_resolution() -> None:
    learner = AdaptiveLearner("cylinder", seed=1)
    finished = run(learner, target=3, cap=40, batch=4)
    proposals = np.array([f.x for f in finished])
    assert validate_array(proposals).all()
    for row in proposals[:5]:
        ImpedanceParameters.from_sequence(row)
    assert np.array_equal(proposals[:, :6], np.round(proposals[:, :6]))
    assert np.allclose(proposals[:, 6:], np.round(proposals[:, 6:], 1))
    assert any(f.outcome == "SUCCESS" for f in finished), "the free search also finds the region"


def test_pool_sets_are_proposed_once_per_recorded_copy_and_the_pool_runs_out() -> None:
    pool = np.array([[100, 100, 900, 10, 100, 100, 0.5, 0.5]] * 2
                    + [[900, 900, 100, 10, 10, 10, 0.1, 0.1]], dtype=float)
    learner = AdaptiveLearner("square", seed=0, pool=pool)
    finished: list[Finished] = []
    for _ in range(3):
        (x,) = learner.propose(finished, 1)
        finished.append(Finished(tuple(x), region_outcome(x)))
    assert sorted(map(tuple, np.array([f.x for f in finished]))) == sorted(map(tuple, pool))
    assert len(learner.propose(finished, 2)) == 0
    assert learner.stop(finished, budget=10) == (True, "every set of the pool was tried "
                                                       "(2 successes)")


def test_stop_rules_and_unlabelled_rows() -> None:
    learner = AdaptiveLearner("square")
    finished = [Finished((100, 100, 900, 10, 100, 100, 0.5, 0.5), "SUCCESS")] * 3
    assert learner.stop(finished, target_successes=3)[0]
    assert not learner.stop(finished, target_successes=4)[0]
    assert learner.stop(finished, budget=3) == (True, "budget of 3 trials used (3 successes)")
    with pytest.raises(ValueError, match="target"):
        learner.stop(finished)

    @dataclass
    class Row:
        parameters: ImpedanceParameters
        outcome: str

    p = ImpedanceParameters.from_sequence(finished[0].x)
    rows = [Row(p, "SUCCESS"), Row(p, "REJECTED"), Row(p, "ABORTED"), Row(p, "PARTIAL")]
    assert [f.outcome for f in finished_from_rows(rows)] == ["SUCCESS", "PARTIAL"]


def test_bad_input_is_refused() -> None:
    with pytest.raises(ImpedanceError, match="unknown peg"):
        AdaptiveLearner("star")
    with pytest.raises(ValueError, match="goal"):
        AdaptiveLearner("square", goal="fast")
    with pytest.raises(ImpedanceError, match="outside the renderable"):
        AdaptiveLearner("square", pool=np.array([[10, 100, 900, 10, 100, 100, 0.5, 0.5]]))
    with pytest.raises(ValueError, match="positive"):
        AdaptiveLearner("square").propose([], 0)


class LinearPrior:
    """A small real prior: per-peg logistic scores on k_z (an object with the model interface)."""

    pegs = ("square", "hexagon")

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
        slope = {"square": 0.01, "hexagon": 0.02}[peg]
        return 1.0 / (1.0 + np.exp(-slope * (np.asarray(x)[:, 2] - 600.0)))


def test_prior_for_an_unknown_peg_is_the_mean_logit_of_the_known_pegs() -> None:
    prior = LinearPrior()
    x = synthetic_pool(n=50)
    expected = 1.0 / (1.0 + np.exp(-0.015 * (x[:, 2] - 600.0)))
    assert np.allclose(prior_probability(prior, "triangle", x), expected, atol=1e-6)
    assert np.allclose(prior_probability(prior, "square", x), prior.predict("square", x))
    # Without any trial the prior ranks the pool: the first proposal is the one it likes best.
    learner = AdaptiveLearner("triangle", seed=0, pool=x, prior=prior)
    assert learner.propose([], 1)[0][2] == x[:, 2].max()


def test_map_goal_learns_a_ranking_of_the_untried_sets() -> None:
    from sklearn.metrics import average_precision_score

    pool = synthetic_pool(n=2000)
    labels = np.array([region_outcome(x) == "SUCCESS" for x in pool])
    learner = AdaptiveLearner("square", goal="map", seed=0, pool=pool)
    finished = run(learner, target=10_000, cap=150, batch=10)
    assert len(finished) == 150
    tried = {tuple(f.x) for f in finished}
    untried = np.array([tuple(x) not in tried for x in pool])
    y = np.array([{"SUCCESS": 2.0, "PARTIAL": 1.0, "FAILURE": 0.0}[f.outcome] for f in finished])
    score = learner.score(np.array([f.x for f in finished]), y, pool[untried])
    assert average_precision_score(labels[untried], score) > 0.6
    assert labels[untried].mean() < 0.2


def test_campaign_options_build_the_learner(tmp_path) -> None:
    from pegimp_ros.adaptive.pools import AdaptiveSetupError, learner_for_campaign
    from pegimp_ros.core.paper_data import write_paper_file

    pool = synthetic_pool(n=30)
    ok = np.array([region_outcome(x) == "SUCCESS" for x in pool])
    write_paper_file(tmp_path / "parameters_hex.txt", pool, ok, ok)
    learner = learner_for_campaign("hexagon", seed=2, pool="replay", replay_data=tmp_path)
    assert np.array_equal(learner.pool, pool)
    assert learner.propose([], 1)[0].tolist() in pool.tolist()
    design = tmp_path / "design.csv"
    design.write_text("k_x,k_y,k_z,k_a,k_b,k_c,zeta_t,zeta_r\n100,100,900,10,100,100,0.5,0.5\n")
    assert learner_for_campaign("square", pool=design).pool.shape == (1, 8)
    with pytest.raises(AdaptiveSetupError, match="needs --replay-data"):
        learner_for_campaign("hexagon", pool="replay")
    with pytest.raises(AdaptiveSetupError, match="no parameter set for peg square"):
        learner_for_campaign("square", pool="replay", replay_data=tmp_path)
    with pytest.raises(AdaptiveSetupError, match="--prior"):
        learner_for_campaign("square", prior=tmp_path / "no_model")


def test_sets_in_flight_on_another_cell_are_not_proposed_again() -> None:
    pool = synthetic_pool(n=200)
    finished = run(AdaptiveLearner("square", seed=0, pool=pool), target=2, cap=60)
    learner = AdaptiveLearner("square", seed=0, pool=pool)
    first = learner.propose(finished, 3)
    second = learner.propose(finished, 3, pending=first)
    assert not {tuple(r) for r in first} & {tuple(r) for r in second}
    assert np.array_equal(second, learner.propose(finished, 3, pending=first))


def test_proposals_for_successes_are_one_bootstrap_draw_replayable_per_trial_count() -> None:
    pool = synthetic_pool()
    finished = run(AdaptiveLearner("square", seed=1, pool=pool), target=3)
    learner = AdaptiveLearner("square", seed=1, pool=pool)
    tried = np.array([f.x for f in finished])
    y = np.array([{"SUCCESS": 2.0, "PARTIAL": 1.0, "FAILURE": 0.0}[f.outcome] for f in finished])
    plain = learner.score(tried, y, pool)
    draws = [learner.score(tried, y, pool, resample=np.random.default_rng(s)) for s in range(2)]
    assert plain is not None and draws[0] is not None and draws[1] is not None
    assert np.array_equal(plain, learner.score(tried, y, pool)), "without resample: one model"
    assert not np.allclose(draws[0], draws[1]), "two resamples are two different models"
    again = learner.score(tried, y, pool, resample=np.random.default_rng(0))
    assert again is not None and np.array_equal(draws[0], again)
    index = bootstrap_index(np.random.default_rng(0), 50)
    assert index.min() >= 0 and index.max() < 50 and len(np.unique(index)) < 50
