"""The sim's outcome model: per peg, P(success) and P(partial) from a parameter set.

Both probabilities are L2-regularised logistic regressions on the same 48 features (see
:func:`features`): for each of the eight parameters, the one-hot of its paper category
(small/medium/large) and the value's centred position inside that category. Coefficients are
fitted by ``scripts/fit_sim_model`` and stored in ``config/sim_outcome_model.yaml``; evaluating
them here needs numpy only. Partial success includes success, so ``p_partial >= p_success``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import (
    CATEGORIES,
    CATEGORY_BINS,
    PARAMETER_NAMES,
    PEGS,
    validate_peg,
)

#: Environment variable naming a model YAML that replaces the committed default.
MODEL_PATH_ENV: Final = "PEGIMP_SIM_MODEL"
MODEL_FILE_NAME: Final = "sim_outcome_model.yaml"
#: Format identifier written into and checked in the YAML.
MODEL_FORMAT: Final = "pegimp-sim-outcome-model/1"
TARGETS: Final[tuple[str, ...]] = ("success", "partial")

_N_CATEGORIES: Final = len(CATEGORIES)
# Split points between neighbouring categories: the midpoint rule of ``category_of``.
_EDGES: Final = np.array(
    [[(CATEGORY_BINS[name][i].high + CATEGORY_BINS[name][i + 1].low) / 2.0
      for i in range(_N_CATEGORIES - 1)] for name in PARAMETER_NAMES])
_BIN_LOW: Final = np.array(
    [[CATEGORY_BINS[name][i].low for i in range(_N_CATEGORIES)] for name in PARAMETER_NAMES])
_BIN_HIGH: Final = np.array(
    [[CATEGORY_BINS[name][i].high for i in range(_N_CATEGORIES)] for name in PARAMETER_NAMES])

#: Feature names in model order: one-hots first, then positions inside the category.
FEATURE_NAMES: Final[tuple[str, ...]] = tuple(
    [f"{name}={category}" for name in PARAMETER_NAMES for category in CATEGORIES]
    + [f"{name}@{category}" for name in PARAMETER_NAMES for category in CATEGORIES])


class SimModelError(PegimpError, ValueError):
    """A sim outcome model file that is missing or not in the expected format."""


def categories(x: np.ndarray) -> np.ndarray:
    """Category index (0 small, 1 medium, 2 large) of every value of ``x`` (n, 8)."""
    x = np.asarray(x, dtype=np.float64)
    return (x[:, :, None] >= _EDGES[None, :, :]).sum(axis=2)


def features(x: np.ndarray) -> np.ndarray:
    """Model features of parameter rows ``x`` (n, 8), canonical order: shape (n, 48).

    Per parameter: one-hot of the category, and ``position - 0.5`` inside the category's
    interval (0 at its centre, +-0.5 at its limits) in the column of that category, else 0.
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    if x.ndim != 2 or x.shape[1] != len(PARAMETER_NAMES):
        raise ValueError(f"expected parameter rows of shape (n, 8), got {x.shape}")
    cat = categories(x)
    onehot = cat[:, :, None] == np.arange(_N_CATEGORIES)
    position = (x[:, :, None] - _BIN_LOW) / (_BIN_HIGH - _BIN_LOW) - 0.5
    position = np.where(onehot, np.clip(position, -0.5, 0.5), 0.0)
    n = x.shape[0]
    return np.hstack([onehot.reshape(n, -1).astype(np.float64), position.reshape(n, -1)])


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


@dataclass(frozen=True)
class LogisticModel:
    """One logistic regression: ``p = sigmoid(features @ coef + intercept)``."""

    coef: np.ndarray
    intercept: float

    def probability(self, feats: np.ndarray) -> np.ndarray:
        return _sigmoid(feats @ self.coef + self.intercept)


@dataclass(frozen=True)
class OutcomeModel:
    """Per-peg success and partial-success models, plus the file's metadata."""

    models: Mapping[str, Mapping[str, LogisticModel]]
    metadata: Mapping[str, Any]
    path: Path | None = None

    def probabilities(self, peg: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(p_success, p_partial)`` for rows ``x`` (n, 8) of ``peg``.

        ``p_partial`` is raised to ``p_success`` where the two separate fits cross.
        """
        models = self.models[validate_peg(peg)]
        feats = features(x)
        p_success = models["success"].probability(feats)
        p_partial = np.maximum(models["partial"].probability(feats), p_success)
        return p_success, p_partial

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: Path | None = None) -> OutcomeModel:
        """Build from the parsed YAML document.

        :raises SimModelError: wrong format, feature list or missing peg.
        """
        where = f" in {path}" if path is not None else ""
        if not isinstance(data, Mapping) or data.get("format") != MODEL_FORMAT:
            raise SimModelError(f"not a sim outcome model{where}: expected format {MODEL_FORMAT}")
        if tuple(data.get("features", ())) != FEATURE_NAMES:
            raise SimModelError(f"feature list{where} does not match this version's features")
        models: dict[str, dict[str, LogisticModel]] = {}
        pegs = data.get("pegs") or {}
        for peg in PEGS:
            if peg not in pegs:
                raise SimModelError(f"peg {peg!r} missing{where}")
            models[peg] = {}
            for target in TARGETS:
                try:
                    entry = pegs[peg][target]
                    coef = np.asarray(entry["coef"], dtype=np.float64)
                    intercept = float(entry["intercept"])
                except (KeyError, TypeError, ValueError) as error:
                    raise SimModelError(f"{peg}/{target}{where}: {error}") from error
                if coef.shape != (len(FEATURE_NAMES),) or not np.isfinite(coef).all():
                    raise SimModelError(
                        f"{peg}/{target}{where}: expected {len(FEATURE_NAMES)} finite "
                        f"coefficients, got shape {coef.shape}")
                models[peg][target] = LogisticModel(coef, intercept)
        metadata = {key: value for key, value in data.items() if key != "pegs"}
        return cls(models, metadata, path)


def _installed_share_directory() -> Path | None:
    """The installed ``share/pegimp_ros`` directory, or None outside an ament environment."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("pegimp_ros"))
    except (ImportError, LookupError, OSError, ValueError):
        return None


def default_model_path() -> Path:
    """Locate the model YAML: ``$PEGIMP_SIM_MODEL``, the source tree's ``config/``, then the
    installed ``share/pegimp_ros/config/``.

    :raises SimModelError: when none exists.
    """
    env = os.environ.get(MODEL_PATH_ENV)
    if env:
        return Path(env)
    candidates = [Path(__file__).resolve().parents[3] / "config" / MODEL_FILE_NAME]
    if candidates[0].is_file():
        return candidates[0]
    share = _installed_share_directory()
    if share is not None:
        candidates.append(share / "config" / MODEL_FILE_NAME)
        if candidates[-1].is_file():
            return candidates[-1]
    raise SimModelError(
        f"sim outcome model {MODEL_FILE_NAME} not found (looked in "
        f"{', '.join(str(c) for c in candidates)}); set {MODEL_PATH_ENV} or pass model_path")


def load_model(path: str | os.PathLike[str] | None = None) -> OutcomeModel:
    """Load the outcome model from ``path`` or the default location.

    :raises SimModelError: missing or malformed file.
    """
    import yaml

    resolved = Path(path) if path is not None else default_model_path()
    try:
        text = resolved.read_text(encoding="utf-8")
    except OSError as error:
        raise SimModelError(f"cannot read sim outcome model {resolved}: {error}") from error
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise SimModelError(f"{resolved} is not valid YAML: {error}") from error
    return OutcomeModel.from_dict(data, resolved)
