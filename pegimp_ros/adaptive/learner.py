"""Adaptive proposal of impedance parameter sets: learn from finished trials, propose the next.

ROS-free core of an adaptive campaign. The learner holds no hidden state: everything it proposes
is a function of the finished trials (parameters and outcome, in the order they finished), the
seed, the goal and the optional prior, so a resumed campaign proposes the same next sets::

    learner = AdaptiveLearner(peg="square", goal="successes", seed=0,
                              pool=candidate_rows, prior=FeasibilityModel.load(path))
    batch = learner.propose(finished, n=1)      # finished: [(x, "SUCCESS"|"PARTIAL"|...), ...]
    done, why = learner.stop(finished, target_successes=30, budget=200)

Model (chosen by measurement, see docs/adaptive.md): a gradient-boosting regressor with
monotone constraints on the ordinal outcome 0 failure / 1 partial / 2 success. Partial
successes are ten times more frequent than successes, so the ordinal target gives a usable
signal long before the first success. With a prior, the prior's logit is an extra, monotone
feature, the score until the model can be fitted, and keeps a share of the score after that
(:func:`prior_share`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final, Protocol

import numpy as np

from pegimp_ros.campaign.goals import ADAPTIVE_GOALS
from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    PEGS,
    ImpedanceError,
    draw_candidates,
    renderable_bounds,
    validate_array,
    validate_peg,
)
from pegimp_ros.core.outcome import Outcome

#: Ordinal value of each outcome (by name) that carries a label; ABORTED and REJECTED carry none.
OUTCOME_VALUE: Final = {Outcome.SUCCESS.name: 2.0, Outcome.PARTIAL.name: 1.0,
                        Outcome.FAILURE.name: 0.0}
#: Parameters in which success is non-decreasing on every peg of the published data.
INCREASING: Final = ("k_z", "k_b", "k_c")
#: Threads of a model fit: one; small fits only lose time to thread start-up and to the other
#: processes of a two-core cell PC.
FIT_THREADS: Final = 1
#: Candidates drawn per proposal when no pool is given.
FREE_CANDIDATES: Final = 4096
#: Random proposals before the first model fit (space-filling start).
START_TRIALS: Final = 8
#: Share of the map goal's proposals drawn uniformly from the candidates (the rest: uncertainty).
MAP_RANDOM_SHARE: Final = 0.5
#: Share of the prior in the score once the model is fitted: before and after the first success.
PRIOR_WEIGHT: Final = 0.5
PRIOR_WEIGHT_AFTER_SUCCESS: Final = 0.3
#: Diversity: a candidate within this range-normalised distance of a success is down-weighted.
DIVERSITY_RADIUS: Final = 0.15
#: Weight removed from a candidate that sits on top of an earlier success.
DIVERSITY_PENALTY: Final = 0.3


class Prior(Protocol):
    """What a prior must offer: the interface of
    :class:`~pegimp_ros.learning.service.FeasibilityModel`."""

    @property
    def pegs(self) -> tuple[str, ...]: ...

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray: ...


def prior_probability(prior: Prior, peg: str, x: np.ndarray) -> np.ndarray:
    """Success probability from ``prior`` for ``peg``; for an unknown peg, peg-agnostic.

    The peg-agnostic prediction is the mean of the logits of the pegs the model knows (for the
    peg-aware network: the mean over its peg heads), mapped back through the sigmoid.
    """
    if peg in prior.pegs:
        return np.asarray(prior.predict(peg, x), dtype=np.float64)
    logits = [_logit(np.asarray(prior.predict(known, x), dtype=np.float64))
              for known in prior.pegs]
    return 1.0 / (1.0 + np.exp(-np.mean(logits, axis=0)))


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-6, 1.0 - 1e-6)
    return np.log(p / (1.0 - p))


@dataclass(frozen=True)
class Finished:
    """One finished trial as the learner sees it: the eight values and the outcome name."""

    x: tuple[float, ...]
    outcome: str


def finished_from_rows(rows: Iterable[Any]) -> list[Finished]:
    """Learner input from campaign result rows (objects with ``parameters`` and ``outcome``).

    Rows are used in the order given (sort by ``trial_id`` first); rows without a label
    (ABORTED, REJECTED) are dropped, so they never count as trials.
    """
    out = []
    for row in rows:
        outcome = str(row.outcome)
        if outcome in OUTCOME_VALUE:
            out.append(Finished(tuple(row.parameters.as_tuple()), outcome))
    return out


def _normalise(x: np.ndarray) -> np.ndarray:
    low, high = renderable_bounds()
    return (np.asarray(x, dtype=np.float64) - low) / (high - low)


def draw_free_candidates(rng: np.random.Generator, n: int) -> np.ndarray:
    """Candidates inside the renderable limits: half uniform, half the paper's stratified design.

    Stiffness rounded to integers and damping to 0.1 steps (the data's resolution).
    """
    return draw_candidates(rng, n, damping_decimals=1)


class AdaptiveLearner:
    """Proposes the next parameter sets of one peg from the finished trials.

    :param peg: the peg of the campaign.
    :param goal: ``successes`` (verified successes fast, spread over the feasible region) or
        ``map`` (learn the feasibility map for the budget).
    :param seed: proposals are a function of (seed, finished trials) only.
    :param pool: optional candidate sets (m, 8); without it, candidates are drawn within the
        renderable limits. Pool rows already tried (as many times as they appear) are skipped.
    :param prior: optional feasibility model (see :func:`prior_probability`).
    :param max_iter: boosting iterations per fit.
    """

    def __init__(self, peg: str, goal: str = "successes", seed: int = 0,
                 pool: np.ndarray | None = None, prior: Prior | None = None,
                 max_iter: int = 60) -> None:
        self.peg = validate_peg(peg)
        if goal not in ADAPTIVE_GOALS:
            raise ValueError(f"unknown goal {goal!r}; use one of {', '.join(ADAPTIVE_GOALS)}")
        self.goal = goal
        self.seed = int(seed)
        self.max_iter = int(max_iter)
        self.prior = prior
        if pool is not None:
            pool = np.asarray(pool, dtype=np.float64)
            if pool.ndim != 2 or pool.shape[1] != len(PARAMETER_NAMES) or len(pool) == 0:
                raise ImpedanceError(f"the pool must be a non-empty (m, 8) array, got "
                                     f"{pool.shape}")
            inside = validate_array(pool)
            if not inside.all():
                row = int(np.argmin(inside))
                raise ImpedanceError(f"pool row {row} is outside the renderable limits: "
                                     f"{pool[row].tolist()}")
        self.pool = pool
        self._pool_prior = (None if pool is None or prior is None
                            else prior_probability(prior, self.peg, pool))

    # --- public API -----------------------------------------------------------------------------
    def propose(self, finished: Sequence[Finished], n: int = 1,
                pending: Sequence[Sequence[float]] = ()) -> np.ndarray:
        """The next ``n`` parameter sets (k, 8), k < n only when the pool is used up.

        ``pending`` are sets proposed earlier whose trials have not finished (another cell runs
        them): they are not proposed again from the pool and, for goal ``successes``, are kept
        apart from like the sets of the same batch.
        """
        if n <= 0:
            raise ValueError(f"n must be positive, got {n}")
        tried = np.array([f.x for f in finished], dtype=np.float64).reshape(-1, 8)
        waiting = np.asarray(pending, dtype=np.float64).reshape(-1, 8)
        y = np.array([OUTCOME_VALUE[f.outcome] for f in finished], dtype=np.float64)
        rng = np.random.default_rng([self.seed, len(finished), PEGS.index(self.peg)]
                                    + ([len(waiting)] if len(waiting) else []))
        candidates, prior_p = self._candidates(np.vstack([tried, waiting]), rng)
        if len(candidates) == 0:
            return np.zeros((0, 8))
        explore = self.goal == "successes" and self.prior is None
        score = self.score(tried, y, candidates, prior_p, resample=rng if explore else None)
        if score is None:  # nothing learned yet: space-filling random start
            order = rng.permutation(len(candidates))
            return candidates[order[:n]]
        chosen: list[int] = []
        if self.goal == "successes":
            successes = _normalise(np.vstack([tried[y >= 2.0], waiting]))
            points = _normalise(candidates)
            for _ in range(min(n, len(candidates))):
                weight = score.copy()
                if len(successes):
                    nearest = _nearest_distance(points, successes)
                    weight *= 1.0 - DIVERSITY_PENALTY * np.exp(-(nearest / DIVERSITY_RADIUS) ** 2)
                weight[chosen] = -np.inf
                best = int(np.argmax(weight + 1e-9 * rng.random(len(weight))))
                chosen.append(best)
                successes = np.vstack([successes, points[best][None, :]])
        else:
            uncertainty = score * (1.0 - score)
            for _ in range(min(n, len(candidates))):
                if rng.random() < MAP_RANDOM_SHARE:
                    free = np.setdiff1d(np.arange(len(candidates)), chosen)
                    chosen.append(int(rng.choice(free)))
                else:
                    weight = uncertainty + 1e-9 * rng.random(len(candidates))
                    weight[chosen] = -np.inf
                    chosen.append(int(np.argmax(weight)))
        return candidates[np.asarray(chosen, dtype=np.int64)]

    def score(self, tried: np.ndarray, y: np.ndarray, x: np.ndarray,
              prior_p: np.ndarray | None = None, *,
              resample: np.random.Generator | None = None) -> np.ndarray | None:
        """Estimated success probability of rows ``x`` after the trials ``(tried, y)``.

        ``None`` when there is nothing to score by yet (no prior and fewer than
        ``START_TRIALS`` trials, or only one outcome seen so far). With ``resample`` the model
        is fitted on a bootstrap resample of the trials drawn from it (one posterior-like draw,
        see :func:`bootstrap_index`); without it, on the trials as they are.
        """
        if self.prior is not None and prior_p is None:
            prior_p = prior_probability(self.prior, self.peg, x)
        has_success = bool((y >= 2.0).any())
        if prior_p is not None and not has_success and len(y) < START_TRIALS:
            return prior_p
        if len(y) < START_TRIALS and prior_p is None or len(np.unique(y)) < 2:
            return prior_p
        from threadpoolctl import threadpool_limits

        with threadpool_limits(FIT_THREADS):
            fit_rows = (np.arange(len(y)) if resample is None
                        else bootstrap_index(resample, len(y)))
            model = self.fit(tried[fit_rows], y[fit_rows])
            ordinal = np.clip(model.predict(self._features(x, prior_p)), 0.0, 2.0)
        # The ordinal estimate in [0, 2] read as a success score: above 1 is success territory.
        p = np.clip(ordinal - 1.0, 0.0, 1.0) * 0.9 + 0.05 * ordinal
        if prior_p is not None:
            weight = prior_share(int((y >= 2.0).sum()))
            p = (1.0 - weight) * p + weight * prior_p
        return p

    def fit(self, tried: np.ndarray, y: np.ndarray) -> Any:
        """Fit the ordinal boosting model on the finished trials."""
        from sklearn.ensemble import HistGradientBoostingRegressor

        prior_p = (prior_probability(self.prior, self.peg, tried) if self.prior is not None
                   else None)
        features = self._features(tried, prior_p)
        monotone = [1 if name in INCREASING else 0 for name in PARAMETER_NAMES]
        if prior_p is not None:
            monotone.append(1)
        model = HistGradientBoostingRegressor(
            max_iter=self.max_iter, learning_rate=0.15, max_depth=3, min_samples_leaf=3,
            l2_regularization=1.0, monotonic_cst=monotone, random_state=self.seed,
            early_stopping=False)
        model.fit(features, y)
        return model

    def stop(self, finished: Sequence[Finished], target_successes: int | None = None,
             budget: int | None = None) -> tuple[bool, str]:
        """Whether the campaign is done: ``target_successes`` reached or ``budget`` used up."""
        if target_successes is None and budget is None:
            raise ValueError("give a target number of successes, a budget or both")
        successes = sum(1 for f in finished if f.outcome == Outcome.SUCCESS.name)
        if target_successes is not None and successes >= target_successes:
            return True, f"{successes} verified successes reached the target {target_successes}"
        if budget is not None and len(finished) >= budget:
            return True, f"budget of {budget} trials used ({successes} successes)"
        if self.pool is not None and len(self._untried_index(
                np.array([f.x for f in finished]).reshape(-1, 8))) == 0:
            return True, f"every set of the pool was tried ({successes} successes)"
        return False, ""

    # --- internals ------------------------------------------------------------------------------
    def _features(self, x: np.ndarray, prior_p: np.ndarray | None) -> np.ndarray:
        features = _normalise(x)
        if prior_p is not None:
            features = np.column_stack([features, _logit(prior_p)])
        return features

    def _untried_index(self, tried: np.ndarray) -> np.ndarray:
        assert self.pool is not None
        if len(tried) == 0:
            return np.arange(len(self.pool))
        keys = [tuple(np.round(row, 6)) for row in self.pool]
        budget: dict[tuple, int] = {}
        for row in tried:
            key = tuple(np.round(row, 6))
            budget[key] = budget.get(key, 0) + 1
        keep = []
        for index, key in enumerate(keys):
            if budget.get(key, 0) > 0:
                budget[key] -= 1
            else:
                keep.append(index)
        return np.asarray(keep, dtype=np.int64)

    def _candidates(self, tried: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
        if self.pool is not None:
            index = self._untried_index(tried)
            prior_p = None if self._pool_prior is None else self._pool_prior[index]
            return self.pool[index], prior_p
        candidates = draw_free_candidates(rng, FREE_CANDIDATES)
        prior_p = (None if self.prior is None
                   else prior_probability(self.prior, self.peg, candidates))
        return candidates, prior_p


def prior_share(successes: int) -> float:
    """The prior's share of the score once the campaign's own model is fitted.

    Half until the campaign's first verified success, 30 % after it (chosen by measurement,
    docs/adaptive.md): the score is ``(1 - share) * model + share * prior``.
    """
    return PRIOR_WEIGHT if successes <= 0 else PRIOR_WEIGHT_AFTER_SUCCESS


def bootstrap_index(rng: np.random.Generator, n: int) -> np.ndarray:
    """Rows of a bootstrap resample of ``n`` trials (drawn with replacement).

    A model fitted on it is one draw of what the trials could mean: proposing that draw's best
    set is Thompson-like sampling, which keeps exploring where the trials leave the model
    unsure instead of repeating the first region that looked good.
    """
    return rng.integers(0, n, n)


def _nearest_distance(points: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Distance of each of ``points`` to its nearest anchor."""
    d2 = ((points[:, None, :] - anchors[None, :, :]) ** 2).sum(axis=2)
    return np.sqrt(d2.min(axis=1))


def random_order_trials(successes: np.ndarray, target: int, seed: int) -> int:
    """Trials a random order of the recorded rows needs to reach ``target`` successes."""
    order = np.random.default_rng(seed).permutation(len(successes))
    hits = np.cumsum(np.asarray(successes, dtype=bool)[order])
    reached = np.flatnonzero(hits >= target)
    return int(reached[0]) + 1 if len(reached) else -1


__all__ = ["OUTCOME_VALUE", "AdaptiveLearner", "Finished", "bootstrap_index",
           "draw_free_candidates", "finished_from_rows", "prior_probability", "prior_share",
           "random_order_trials"]
