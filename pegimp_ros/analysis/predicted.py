"""Predicted-success distribution of a feasibility model (the paper's Figs. 9-10).

Parameters are drawn uniformly over the robot's renderable ranges until ``target`` draws per
peg are predicted successful (probability >= 0.5) or ``max_draws`` is reached.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import PARAMETER_NAMES, renderable_bounds

THRESHOLD = 0.5


class SuccessPredictor(Protocol):
    """What the analysis needs from a model: success probabilities for rows of parameters."""

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray: ...


class PredictorUnavailable(PegimpError, RuntimeError):
    """The learning package or the requested model cannot be loaded."""


def load_predictor(path: str | None) -> SuccessPredictor:
    """Load :class:`pegimp_ros.learning.service.FeasibilityModel` (None = the shipped model).

    :raises PredictorUnavailable: when the learning package is missing or loading fails.
    """
    try:
        from pegimp_ros.learning.service import FeasibilityModel
    except ImportError as error:
        raise PredictorUnavailable(
            f"the learning package is not available ({error})") from error
    try:
        return FeasibilityModel.load(path)
    except (OSError, ValueError, RuntimeError, KeyError) as error:
        raise PredictorUnavailable(f"cannot load model {path or '(shipped)'}: {error}") from error


def predicted_successes(model: SuccessPredictor, pegs: Sequence[str], target: int,
                        rng: np.random.Generator, max_draws: int = 500_000,
                        batch: int = 20_000, bins: int = 10) -> dict[str, Any]:
    """Sample uniformly until ``target`` predicted successes per peg; summarise them.

    Per peg: draws, predicted successes (capped at ``target``), rate = successes / draws over
    the draws made, and per-parameter histograms (``bins`` equal-width bins over the renderable
    range) of the predicted successes.
    """
    low, high = renderable_bounds()
    result: dict[str, Any] = {}
    for peg in pegs:
        draws = 0
        hits = 0
        kept: list[np.ndarray] = []
        while hits < target and draws < max_draws:
            size = min(batch, max_draws - draws)
            x = rng.uniform(low, high, size=(size, len(PARAMETER_NAMES)))
            probability = np.asarray(model.predict(peg, x), dtype=np.float64).reshape(-1)
            if probability.shape[0] != size:
                raise PredictorUnavailable(
                    f"model returned {probability.shape[0]} probabilities for {size} rows")
            ok = probability >= THRESHOLD
            if hits + int(ok.sum()) >= target:
                # Stop at the draw that produced the target-th success.
                last = int(np.flatnonzero(ok)[target - hits - 1])
                x, ok, size = x[:last + 1], ok[:last + 1], last + 1
            draws += size
            hits += int(ok.sum())
            kept.append(x[ok])
        samples = np.concatenate(kept) if kept else np.zeros((0, len(PARAMETER_NAMES)))
        histograms = {}
        for column, name in enumerate(PARAMETER_NAMES):
            edges = np.linspace(low[column], high[column], bins + 1)
            counts, _ = np.histogram(samples[:, column], bins=edges)
            histograms[name] = {"edges": [float(e) for e in edges],
                                "counts": [int(c) for c in counts]}
        result[peg] = {"draws": draws, "successes": hits,
                       "rate": hits / draws if draws else None,
                       "reached_target": hits >= target, "histograms": histograms,
                       "mean": ([float(v) for v in samples.mean(axis=0)] if hits else None)}
    return result
