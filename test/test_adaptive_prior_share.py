"""How the adaptive learner combines a prior with its own model (ROS-free).

Rule: before the model can be fitted the prior is the score; once fitted, the score is
``(1 - share) * model + share * prior`` with share 0.5 until the first verified success and 0.3
after it. A prior that is the same everywhere carries no ranking: the boosting model cannot
split on it, so its fitted part does not depend on the prior's level, and two such priors
differ in the score by exactly ``share`` times their difference.
"""

from __future__ import annotations

import numpy as np

from pegimp_ros.adaptive.learner import (
    AdaptiveLearner,
    Finished,
    draw_free_candidates,
    prior_share,
)


class LevelPrior:
    """A feasibility model that predicts one success probability everywhere."""

    def __init__(self, level: float) -> None:
        self.level = level

    @property
    def pegs(self) -> tuple[str, ...]:
        return ("square",)

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
        return np.full(len(x), self.level)


def outcome(x: np.ndarray, successes: bool) -> str:
    if successes and x[2] > 800 and x[5] > 120:
        return "SUCCESS"
    return "PARTIAL" if x[2] > 500 else "FAILURE"


def trials(n: int, successes: bool) -> tuple[np.ndarray, np.ndarray]:
    from pegimp_ros.adaptive.learner import OUTCOME_VALUE

    x = draw_free_candidates(np.random.default_rng(1), n)
    y = np.array([OUTCOME_VALUE[outcome(row, successes)] for row in x])
    return x, y


def scores(level: float, x: np.ndarray, y: np.ndarray, rows: np.ndarray) -> np.ndarray:
    learner = AdaptiveLearner("square", seed=0, prior=LevelPrior(level))
    score = learner.score(x, y, rows)
    assert score is not None
    return score


def test_prior_share_is_half_before_the_first_success_and_30_percent_after() -> None:
    assert prior_share(0) == 0.5
    assert prior_share(1) == prior_share(25) == 0.3


def test_fitted_score_moves_by_the_share_times_the_prior() -> None:
    rows = draw_free_candidates(np.random.default_rng(2), 200)
    seen = set()
    for with_successes, share in ((False, 0.5), (True, 0.3)):
        x, y = trials(40, with_successes)
        assert len(np.unique(y)) >= 2  # enough to fit: the blend applies, not the prior alone
        assert bool((y >= 2.0).any()) is with_successes
        seen.add(with_successes)
        low, high = scores(0.1, x, y, rows), scores(0.9, x, y, rows)
        np.testing.assert_allclose(high - low, share * (0.9 - 0.1), atol=1e-9)
        # The model's own part ranks the rows: the score is not the prior alone.
        assert np.ptp(low) > 0.01
    assert seen == {False, True}


def test_before_a_fit_the_prior_is_the_score() -> None:
    x, y = trials(5, successes=False)  # fewer than the trials a fit needs, no success
    rows = draw_free_candidates(np.random.default_rng(3), 50)
    np.testing.assert_array_equal(scores(0.7, x, y, rows), np.full(50, 0.7))


def test_the_prior_decides_between_sets_the_model_cannot_tell_apart() -> None:
    """With a ranking prior, a proposal follows it where the campaign's trials say nothing."""

    class Favourite(LevelPrior):
        def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
            return np.where(x[:, 0] < 200, 0.95, 0.05)  # prefers soft k_x; trials ignore k_x

    pool = draw_free_candidates(np.random.default_rng(4), 400)
    finished = [Finished(tuple(row), outcome(row, True)) for row in pool[:30]]
    with_prior = AdaptiveLearner("square", seed=0, pool=pool, prior=Favourite(0.5))
    assert (with_prior.propose(finished, 3)[:, 0] < 200).all()
    assert not (AdaptiveLearner("square", seed=0, pool=pool).propose(finished, 3)[:, 0]
                < 200).all()
