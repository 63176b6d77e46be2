"""The sim's outcome draws reproduce the published experiment on the paper's 3^8 design."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pegimp_ros.campaign.designs import paper_design
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS, ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.sim.backend import SimBackend, draw_outcome, trial_rng
from pegimp_ros.robot.sim.model import categories, features, load_model

N = 6561
#: Published successes and partial successes per peg on the full 3^8 files.
PUBLISHED = {"triangle": (101, 2718), "square": (646, 2258), "hexagon": (181, 2360),
             "cylinder": (147, 1298)}
#: Published successes per category bin (small/medium/large), published_experiment.md section 3.
PUBLISHED_BINS = {
    "triangle": {"k_x": (99, 1, 1), "k_y": (81, 18, 2), "k_z": (0, 18, 83), "k_a": (62, 25, 14),
                 "k_b": (13, 41, 47), "k_c": (5, 10, 86), "zeta_t": (39, 30, 32),
                 "zeta_r": (44, 31, 26)},
    "square": {"k_x": (289, 181, 176), "k_y": (257, 217, 172), "k_z": (7, 200, 439),
               "k_a": (215, 196, 235), "k_b": (0, 254, 392), "k_c": (0, 147, 499),
               "zeta_t": (207, 216, 223), "zeta_r": (273, 209, 164)},
    "hexagon": {"k_x": (96, 19, 66), "k_y": (67, 60, 54), "k_z": (0, 21, 160),
                "k_a": (48, 69, 64), "k_b": (0, 85, 96), "k_c": (0, 6, 175),
                "zeta_t": (45, 69, 67), "zeta_r": (81, 54, 46)},
    "cylinder": {"k_x": (147, 0, 0), "k_y": (147, 0, 0), "k_z": (0, 72, 75), "k_a": (75, 44, 28),
                 "k_b": (31, 54, 62), "k_c": (0, 34, 113), "zeta_t": (47, 51, 49),
                 "zeta_r": (50, 52, 45)},
}


def _binomial_interval(count: int, n: int) -> tuple[float, float]:
    """Normal-approximation 95% interval of a count drawn at the published rate."""
    rate = count / n
    half = 1.96 * math.sqrt(n * rate * (1.0 - rate))
    return count - half, count + half


@pytest.fixture(scope="module")
def draws() -> dict[str, np.ndarray]:
    """Outcome of every design row per peg, drawn exactly as SimBackend draws it."""
    design = paper_design(0)
    model = load_model()
    result = {}
    for peg in PEGS:
        outcomes = np.empty(N, dtype=np.int64)
        for trial_id, row in enumerate(design):
            parameters = ImpedanceParameters.from_sequence(row)
            u = float(trial_rng(0, peg, trial_id, parameters).random())
            outcomes[trial_id] = draw_outcome(model, peg, parameters, u)
        result[peg] = outcomes
    return result


@pytest.mark.parametrize("peg", PEGS)
def test_success_rate_matches_published(draws: dict[str, np.ndarray], peg: str) -> None:
    successes = int((draws[peg] == Outcome.SUCCESS).sum())
    low, high = _binomial_interval(PUBLISHED[peg][0], N)
    assert low <= successes <= high, f"{peg}: {successes} successes, published interval " \
                                     f"[{low:.0f}, {high:.0f}]"


@pytest.mark.parametrize("peg", PEGS)
def test_partial_rate_matches_published(draws: dict[str, np.ndarray], peg: str) -> None:
    partial = int(np.isin(draws[peg], (Outcome.SUCCESS, Outcome.PARTIAL)).sum())
    low, high = _binomial_interval(PUBLISHED[peg][1], N)
    assert low <= partial <= high, f"{peg}: {partial} partial, interval [{low:.0f}, {high:.0f}]"


def _bin_successes(outcomes: np.ndarray) -> dict[str, np.ndarray]:
    cat = categories(paper_design(0))
    success = outcomes == Outcome.SUCCESS
    return {name: np.array([int(success[cat[:, j] == k].sum()) for k in range(3)])
            for j, name in enumerate(PARAMETER_NAMES)}


@pytest.mark.parametrize("peg", PEGS)
def test_marginal_trends(draws: dict[str, np.ndarray], peg: str) -> None:
    bins = _bin_successes(draws[peg])
    # Higher k_z and k_C help every peg.
    assert bins["k_z"][2] > bins["k_z"][0] and bins["k_z"][1] > bins["k_z"][0]
    assert bins["k_c"][2] > bins["k_c"][1] >= bins["k_c"][0]
    if peg in ("triangle", "cylinder"):
        # Low lateral stiffness helps the triangle and the cylinder.
        for name in ("k_x", "k_y"):
            assert bins[name][0] > 2 * bins[name][2], f"{peg} {name} {bins[name]}"
    # Translational damping matters little: no bin holds more than half the successes.
    assert bins["zeta_t"].max() < 0.5 * bins["zeta_t"].sum(), f"{peg} zeta_t {bins['zeta_t']}"


@pytest.mark.parametrize("peg", PEGS)
def test_per_bin_table_agrees_with_published(draws: dict[str, np.ndarray], peg: str) -> None:
    """Each parameter's successes per bin are homogeneous with the published table."""
    from scipy.stats import chi2_contingency

    bins = _bin_successes(draws[peg])
    for name, published in PUBLISHED_BINS[peg].items():
        table = np.array([bins[name], published]) + 0.5  # continuity for the empty bins
        p_value = chi2_contingency(table)[1]
        assert p_value > 1e-3, f"{peg} {name}: sim {bins[name]} vs published {published}"


def test_backend_draws_the_same_outcome(draws: dict[str, np.ndarray]) -> None:
    """The full backend path gives the outcome drawn above for the same trial."""
    design = paper_design(0)
    with SimBackend(seed=0, wrench_rate_hz=0.0) as backend:
        for trial_id in (0, 1234, 4000, 6560):
            report = backend.run_trial(TrialRequest(
                trial_id, "square", ImpedanceParameters.from_sequence(design[trial_id])))
            assert report.outcome == draws["square"][trial_id]


def test_model_probabilities_are_ordered() -> None:
    model = load_model()
    x = np.random.default_rng(3).uniform(
        [50, 50, 50, 5, 5, 5, 0.1, 0.1], [1000, 1000, 1000, 200, 200, 200, 0.9, 0.9], (2000, 8))
    assert features(x).shape == (2000, 48)
    for peg in PEGS:
        p_success, p_partial = model.probabilities(peg, x)
        assert np.all((p_success >= 0) & (p_success <= p_partial) & (p_partial <= 1))


@pytest.mark.slow
def test_fit_script_reproduces_committed_coefficients(paper_data_dir, tmp_path) -> None:
    """Refitting from the published files gives the committed model (same data, same code)."""
    import subprocess
    import sys
    from pathlib import Path

    import yaml

    repo = Path(__file__).resolve().parent.parent
    out = tmp_path / "model.yaml"
    subprocess.run([sys.executable, str(repo / "scripts" / "fit_sim_model"), "--data",
                    str(paper_data_dir), "--out", str(out)], check=True, capture_output=True,
                   timeout=170)
    refit = yaml.safe_load(out.read_text())
    committed = yaml.safe_load((repo / "config" / "sim_outcome_model.yaml").read_text())
    assert refit["provenance"]["data_files"] == committed["provenance"]["data_files"]
    for peg in PEGS:
        for target in ("success", "partial"):
            np.testing.assert_allclose(refit["pegs"][peg][target]["coef"],
                                       committed["pegs"][peg][target]["coef"], atol=1e-3)
