"""scripts/loo_physics: the shared fit factor of a held-out peg is fitted to the other pegs'
published rates only, and the held-out rate is read off its own curve (synthetic tables)."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import math
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "loo_physics"
N = 10**9  # the 0.5/n smoothing vanishes: the log rates are exactly linear below


def _module() -> ModuleType:
    loader = importlib.machinery.SourceFileLoader("loo_physics", str(SCRIPT))
    spec = importlib.util.spec_from_loader("loo_physics", loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


#: Per peg, log rate(f) = A - log2(f): each doubling of the fit divides the rate by e.
A = {"triangle": math.log(0.04), "square": math.log(0.12), "hexagon": math.log(0.06),
     "cylinder": math.log(0.05)}
PUBLISHED = {"triangle": 0.02, "square": 0.10, "hexagon": 0.03, "cylinder": 0.02}
GRID = (-1.0, 0.0, 0.5, 1.0, 1.5, 2.0)


def _table(pegs: tuple[str, ...] = tuple(A)) -> dict[str, dict[float, float]]:
    return {peg: {2.0 ** x: math.exp(A[peg] - x) for x in GRID} for peg in pegs}


def _optimum(held: str, published: dict[str, float] = PUBLISHED) -> float:
    """log2 f minimising Σ_others (A_p - x - log pub_p)²: the mean of A_p - log pub_p."""
    others = [p for p in A if p != held]
    return sum(A[p] - math.log(published[p]) for p in others) / len(others)


def test_each_held_out_peg_gets_the_factor_fitted_to_the_other_three_only() -> None:
    loo = _module()
    result = loo.leave_one_out(_table(), N, PUBLISHED)
    assert set(result) == set(A)
    for held, item in result.items():
        assert held not in item["fitted_on"] and len(item["fitted_on"]) == 3
        # The fine search steps 1/64 in log2 f.
        assert abs(math.log2(item["factor"]) - _optimum(held)) <= 1 / 128 + 1e-12
        expected = math.exp(A[held] - math.log2(item["factor"]))
        assert item["predicted_rate"] == pytest.approx(expected, rel=1e-6)
        assert item["within_factor_2"] == (PUBLISHED[held] / 2 <= expected
                                           <= 2 * PUBLISHED[held])
        assert not item["at_edge"]
    # The held-out peg's own published rate plays no part in its fit.
    moved = dict(PUBLISHED, square=0.5)
    again = loo.leave_one_out(_table(), N, moved)
    assert again["square"]["factor"] == result["square"]["factor"]
    assert again["triangle"]["factor"] != result["triangle"]["factor"]


def test_the_fit_searches_only_where_every_fitted_peg_was_measured() -> None:
    """No fitted peg's rate is extrapolated beyond its measured factors."""
    loo = _module()
    table = _table()
    del table["hexagon"][2.0 ** 2.0]  # hexagon measured up to 2^1.5 only
    fit = loo.fit_shared_factor(table, ["triangle", "hexagon"], N, PUBLISHED)
    assert fit["high"] == 2.0 ** 1.5 and fit["low"] == 0.5
    # Published rates far below every measured one: the optimum lies past the grid's end.
    low = {peg: rate / 100 for peg, rate in PUBLISHED.items()}
    edge = loo.fit_shared_factor(table, ["triangle", "hexagon"], N, low)
    assert edge["at_edge"] and edge["factor"] == pytest.approx(2.0 ** 1.5)
    with pytest.raises(ValueError, match="common range"):
        loo.fit_shared_factor({"triangle": {1.0: 0.1}, "square": {1.0: 0.1, 2.0: 0.05}},
                              ["triangle", "square"], N, PUBLISHED)


def test_rate_at_interpolates_the_smoothed_log_rate_and_clamps_at_the_ends() -> None:
    loo = _module()
    cells = {1.0: 0.10, 4.0: 0.0}
    n = 200
    middle = math.exp((math.log(0.10 + 0.5 / n) + math.log(0.5 / n)) / 2) - 0.5 / n
    assert loo.rate_at(cells, 2.0, n) == pytest.approx(middle)
    assert loo.rate_at(cells, 8.0, n) == pytest.approx(0.0, abs=1e-12)
    assert loo.rate_at(cells, 0.5, n) == pytest.approx(0.10)


def test_calibration_cells_are_reused_only_at_the_same_settings() -> None:
    loo = _module()
    defaults = {"fit_friction_n_per_m": 400.0, "load_moment_nm": 1.0, "fit_factor_square": 0.4}
    calibration = {"trials_per_peg_and_value": 200, "seed": 1,
                   "chosen": dict(defaults, fit_factor_square=0.7),
                   "fit_per_peg": [{"square": {"fit_factor": 1.0, "rate": 0.05}},
                                   {"square": {"fit_factor": 0.5, "rate": 0.09}}]}
    cells = loo.calibration_cells(calibration, defaults, 200, 1)
    assert {c["factor"]: c["success"] for c in cells["square"].values()} == {1.0: 10, 0.5: 18}
    assert loo.calibration_cells(calibration, defaults, 150, 1) == {}
    assert loo.calibration_cells(calibration, defaults, 200, 0) == {}
    other = dict(calibration, chosen=dict(defaults, load_moment_nm=0.3))
    assert loo.calibration_cells(other, defaults, 200, 1) == {}
