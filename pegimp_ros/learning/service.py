"""ROS-free predictor core: load a feasibility model, score parameter sets, suggest new ones.

The ``predictor`` node wraps :class:`FeasibilityModel`::

    model = FeasibilityModel.load()                 # the shipped model
    p = model.predict("square", x)                  # x: (n, 8) canonical order
    s = model.suggest("square", count=10, min_probability=0.5, seed=1)
    s.parameters, s.probability, s.error            # error == "" when the request was met
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import torch

from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    PEGS,
    ImpedanceError,
    draw_candidates,
    renderable_bounds,
    validate_array,
    validate_peg,
)
from pegimp_ros.learning.artifact import ModelError, load_model
from pegimp_ros.learning.pegnet import PegNet, unknown_peg_message

#: Candidates scored per batch while searching for suggestions.
SUGGEST_BATCH: Final = 20_000
#: Threads torch uses for inference (the cell PC and CI have two cores).
INFERENCE_THREADS: Final = 2


@dataclass(frozen=True)
class Suggestion:
    """Suggested parameter sets (k, 8) with their probabilities; ``error`` explains a shortfall."""

    parameters: np.ndarray
    probability: np.ndarray
    error: str = ""
    candidates: int = field(default=0, compare=False)

    @property
    def ok(self) -> bool:
        return not self.error


class FeasibilityModel:
    """A trained success-probability model for impedance parameter sets."""

    def __init__(self, network: Any, card: dict[str, Any], digest: str) -> None:
        self._network = network
        self._card = card
        self._digest = digest
        self._peg_aware = isinstance(network, PegNet)
        self._pegs = tuple(network.pegs) if self._peg_aware else tuple(card.get("pegs", PEGS))

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None) -> FeasibilityModel:
        """Load a model directory or an authors' ``.pth``; ``None`` loads the shipped model.

        :raises ModelNotFoundError: (a ``FileNotFoundError``) if the artifact is missing.
        :raises ModelError: (a ``ValueError``) if it is corrupt.
        """
        if torch.get_num_threads() > INFERENCE_THREADS:
            torch.set_num_threads(INFERENCE_THREADS)
        return cls(*load_model(path))

    @property
    def model_id(self) -> str:
        """Name plus a short hash of the weights, e.g. ``pegimp-feasibility-1a2b3c4d5e6f``."""
        return f"{self._card.get('name', 'model')}-{self._digest}"

    @property
    def pegs(self) -> tuple[str, ...]:
        return self._pegs

    def peg_error(self, peg: str) -> str:
        """``""`` when this model knows ``peg``, else the one-line reason it cannot answer."""
        return "" if peg in self._pegs else unknown_peg_message(peg, self._pegs)

    @property
    def architecture(self) -> str:
        return str(self._card["architecture"])

    @property
    def card(self) -> dict[str, Any]:
        return dict(self._card)

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
        """Success probability of each row of ``x`` (n, 8, canonical order) for ``peg``.

        The paper-recipe network has no peg input: its output does not depend on ``peg``.

        :raises ImpedanceError: for an unknown peg or rows outside the renderable limits.
        """
        if self._peg_aware:
            index = self._network.peg_index(peg)
        else:
            validate_peg(peg)
            if peg not in self._pegs:
                raise ImpedanceError(unknown_peg_message(peg, self._pegs))
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(PARAMETER_NAMES):
            raise ImpedanceError(f"expected an array of shape (n, 8), got {x.shape}")
        if len(x) == 0:
            return np.zeros(0)
        inside = validate_array(x)
        if not inside.all():
            row = int(np.argmin(inside))
            raise ImpedanceError(f"row {row} is outside the renderable limits: {x[row].tolist()}")
        with torch.no_grad():
            inputs = torch.as_tensor(x, dtype=torch.float32)
            if self._peg_aware:
                return torch.sigmoid(self._network.peg_logits(inputs, index)).numpy().astype(
                    np.float64)
        return self._network.predict(x)

    def suggest(self, peg: str, count: int, min_probability: float, seed: int,
                max_candidates: int = 200_000) -> Suggestion:
        """Up to ``count`` diverse parameter sets with probability >= ``min_probability``.

        Candidates are drawn in batches, half uniformly over the renderable ranges and half
        from the paper's stratified design (uniform bin, then uniform within it), stiffness
        rounded to 1 and damping to 0.01. Among those that qualify, farthest-point selection in
        range-normalised space picks a spread-out set, starting from the most probable one.
        The search stops after ``max_candidates``; a shortfall is explained in ``error``.

        :raises ImpedanceError: for an unknown peg.
        :raises ValueError: for a non-positive count or a probability outside [0, 1].
        """
        if count <= 0:
            raise ValueError(f"count must be positive, got {count}")
        if not 0.0 <= min_probability <= 1.0:
            raise ValueError(f"min_probability must lie in [0, 1], got {min_probability}")
        if max_candidates <= 0:
            raise ValueError(f"max_candidates must be positive, got {max_candidates}")
        self.predict(peg, np.zeros((0, 8)))  # peg check
        rng = np.random.default_rng(seed)
        low, high = renderable_bounds()
        pool_target = max(20 * count, 2_000)
        kept_x: list[np.ndarray] = []
        kept_p: list[np.ndarray] = []
        kept = 0
        drawn = 0
        while drawn < max_candidates and kept < pool_target:
            batch = min(SUGGEST_BATCH, max_candidates - drawn)
            candidates = draw_candidates(rng, batch, damping_decimals=2, low=low, high=high)
            drawn += batch
            probability = self.predict(peg, candidates)
            good = probability >= min_probability
            kept_x.append(candidates[good])
            kept_p.append(probability[good])
            kept += int(good.sum())
        pool_x = np.concatenate(kept_x) if kept_x else np.zeros((0, 8))
        pool_p = np.concatenate(kept_p) if kept_p else np.zeros(0)
        chosen = _farthest_points((pool_x - low) / (high - low), pool_p, count)
        error = ""
        if len(chosen) < count:
            error = (f"found {len(chosen)} of {count} parameter sets with p >= "
                     f"{min_probability:g} for peg {peg} among {drawn} candidates "
                     f"(max_candidates={max_candidates})")
        return Suggestion(pool_x[chosen], pool_p[chosen], error, drawn)


def _farthest_points(points: np.ndarray, probability: np.ndarray, count: int) -> np.ndarray:
    """Indices of up to ``count`` spread-out points, starting from the most probable one."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    chosen = [int(np.argmax(probability))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < min(count, len(points)):
        nxt = int(np.argmax(distance))
        if distance[nxt] <= 0.0:
            break  # only duplicates left
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(points - points[nxt], axis=1))
    return np.asarray(chosen, dtype=np.int64)


__all__ = ["FeasibilityModel", "ModelError", "Suggestion"]
