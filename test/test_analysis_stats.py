"""The analysis statistics against worked examples with published or hand-computed numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pegimp_ros.analysis import stats
from pegimp_ros.analysis.report import plain
from pegimp_ros.records import RecordsError, TrialTable

# Anscombe (1973), "Graphs in Statistical Analysis", The American Statistician 27(1):17-21,
# data set I. Published fit: y = 3.00 + 0.500 x, r = 0.816 (r² = 0.667); the t statistic of the
# slope is 4.24 on 9 degrees of freedom, two-sided p = 0.00217.
ANSCOMBE_X = [10, 8, 13, 9, 11, 14, 6, 4, 12, 7, 5]
ANSCOMBE_Y = [8.04, 6.95, 7.58, 8.81, 8.33, 9.96, 7.24, 4.26, 10.84, 4.82, 5.68]


def test_linear_fit_reproduces_anscombe_set_one() -> None:
    fit = stats.linear_fit(ANSCOMBE_X, ANSCOMBE_Y)
    assert fit.slope == pytest.approx(0.500, abs=1e-3)
    assert fit.intercept == pytest.approx(3.00, abs=2e-3)
    assert fit.r2 == pytest.approx(0.816 ** 2, abs=1e-3)
    assert fit.p == pytest.approx(0.00217, abs=2e-5)
    assert fit.slope / fit.slope_stderr == pytest.approx(4.24, abs=0.01)


def test_confidence_band_contains_the_line_and_is_narrowest_at_the_mean() -> None:
    fit = stats.linear_fit(ANSCOMBE_X, ANSCOMBE_Y)
    xs = np.linspace(4, 14, 101)
    low, high = fit.band(xs)
    line = fit.intercept + fit.slope * xs
    assert np.all(low < line) and np.all(line < high)
    assert xs[np.argmin(high - low)] == pytest.approx(np.mean(ANSCOMBE_X), abs=0.1)
    # Half-width at the mean: t(0.975, 9) * s / sqrt(n), s = 1.237 (Anscombe's residual sd).
    half = (high - low)[np.argmin(np.abs(xs - 9.0))] / 2
    assert half == pytest.approx(2.262 * 1.2366 / math.sqrt(11), rel=2e-3)


def test_linear_fit_degenerate_inputs_are_undefined_not_nan() -> None:
    assert stats.linear_fit([1, 2], [0, 1]).slope is None
    assert stats.linear_fit([1, 1, 1], [0, 1, 2]).r2 is None
    flat = stats.linear_fit([1, 2, 3], [0.5, 0.5, 0.5])
    assert flat.slope == 0.0 and flat.r2 is None and flat.p is None


def test_histogram_fit_of_a_hand_built_linear_rate() -> None:
    # One value per bin: i + 0.5 for i = 0..9, ten trials each, i of them successful.
    # Edges: 10 equal bins between min 0.5 and max 9.5 (width 0.9); value i + 0.5 falls in
    # bin i (the maximum in the last one). Rate of bin i = i/10 at centre 0.95 + 0.9 i, so the
    # line is rate = (centre - 0.95) / 9: slope 1/9, intercept -0.95/9, R² = 1.
    values = np.repeat(np.arange(10) + 0.5, 10)
    success = np.concatenate([np.arange(10) < i for i in range(10)])
    result = stats.histogram_fit(values, success, bins=10)
    assert result.edges == pytest.approx(np.linspace(0.5, 9.5, 11))
    assert result.trials.tolist() == [10] * 10
    assert result.successes.tolist() == list(range(10))
    assert result.rate == pytest.approx(np.arange(10) / 10)
    assert result.fit.slope == pytest.approx(1 / 9)
    assert result.fit.intercept == pytest.approx(-0.95 / 9)
    assert result.fit.r2 == pytest.approx(1.0)
    assert result.fit.p < 1e-10


def test_histogram_fit_skips_empty_bins() -> None:
    # Edges 0, .75, 1.5, 2.25, 3: bin 2 is empty; rates 0, 1/2, -, 1 at centres .375, 1.125, 2.625.
    values = np.array([0, 0, 1, 1, 3, 3], dtype=float)
    success = np.array([False, False, True, False, True, True])
    result = stats.histogram_fit(values, success, bins=4)
    assert result.trials.tolist() == [2, 2, 0, 2]
    assert result.as_dict()["rate"] == [0.0, 0.5, None, 1.0]
    assert result.fit.n == 3
    expected = np.polyfit([0.375, 1.125, 2.625], [0.0, 0.5, 1.0], 1)[0]
    assert result.fit.slope == pytest.approx(expected)


def test_pca_of_a_cross_has_known_variances_and_sign_convention() -> None:
    # Points (±2, 0), (0, ±1): variances 8/3 and 2/3, no covariance -> VAF 80% / 20%.
    x = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) + [10.0, -5.0]
    result = stats.pca(x)
    assert result.eigenvalues == pytest.approx([8 / 3, 2 / 3])
    assert result.vaf == pytest.approx([80.0, 20.0])
    assert np.abs(result.components) == pytest.approx(np.eye(2))
    assert np.all(result.components[np.argmax(np.abs(result.components), axis=0), [0, 1]] > 0)
    assert result.project(x)[:, 0] == pytest.approx([2, -2, 0, 0])


def test_random_subset_test_detects_a_low_dimensional_success_set() -> None:
    rng = np.random.default_rng(1)
    cloud = rng.normal(size=(400, 5))
    line = np.outer(rng.normal(size=60), [3, 1, 0, 0, 0]) + 0.05 * rng.normal(size=(60, 5))
    x = np.vstack([cloud, line])
    success = np.r_[np.zeros(400, bool), np.ones(60, bool)]
    result = stats.random_subset_test(x, success, 50, np.random.default_rng(0))
    assert result["success_slope"] < result["random_slope_mean"] - 10
    assert result["p"] < 1e-6
    assert result["rank_p"] == 1 / 51  # no random subset is as steep
    again = stats.random_subset_test(x, success, 50, np.random.default_rng(0))
    assert again == result


def test_random_subset_rank_p_of_a_typical_success_set() -> None:
    """Successes drawn like any other trials: their slope ranks among the random ones."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(500, 5)) * [5, 4, 3, 2, 1]
    success = np.zeros(500, bool)
    success[rng.choice(500, 60, replace=False)] = True
    result = stats.random_subset_test(x, success, 400, np.random.default_rng(0))
    slopes = np.asarray(result["random_slopes"])
    assert result["rank_p"] == (1 + (slopes <= result["success_slope"]).sum()) / 401
    assert 0.05 < result["rank_p"] < 0.95


def test_kmeans_finds_three_separated_blobs_and_numbers_them_by_appearance() -> None:
    rng = np.random.default_rng(2)
    centres = np.array([[100.0, 0, 0], [0, 100.0, 0], [0, 0, 100.0]])
    x = np.vstack([c + rng.normal(size=(30, 3)) for c in centres[[2, 0, 1]]])
    result = stats.kmeans_silhouette(x, range(2, 7), replicates=5, seed=0)
    assert result.best_k == 3
    assert result.labels.tolist() == [0] * 30 + [1] * 30 + [2] * 30
    assert result.centroids[0] == pytest.approx(centres[2], abs=1.0)
    assert max(result.silhouette, key=result.silhouette.get) == 3
    assert result.silhouette[3] > 0.9


# Johnson & Wichern, Applied Multivariate Statistical Analysis (6th ed.), Example 6.9: three
# treatments, two variables. Published: W = [[10, 1], [1, 24]], B = [[78, -12], [-12, 48]],
# Wilks' lambda = |W| / |B + W| = 239 / 6215 = 0.0385.
JW_X = np.array([[9, 3], [6, 2], [9, 7], [0, 4], [2, 0], [3, 8], [1, 9], [2, 7]], dtype=float)
JW_GROUPS = np.array([1, 1, 1, 2, 2, 3, 3, 3])


def test_manova_reproduces_johnson_wichern_example_6_9() -> None:
    result = stats.manova1(JW_X, JW_GROUPS)
    first, second = result["dimensions"]
    assert first["wilks_lambda"] == pytest.approx(239 / 6215)
    # Bartlett: -(n - 1 - (p + k)/2) ln Λ with n = 8, p = 2, k = 3; dof p (k - 1) = 4.
    assert first["chi2"] == pytest.approx(-(8 - 1 - 5 / 2) * math.log(239 / 6215))
    assert first["dof"] == 4
    # W⁻¹B = [[1884, -336], [-198, 492]] / 239 by hand: trace 2376/239, det 860400/239²;
    # Λ_1 = 1 / (1 + λ_2) with λ_2 the smaller root of λ² - trace λ + det.
    trace, det = 2376 / 239, 860400 / 239 ** 2
    smaller = (trace - math.sqrt(trace ** 2 - 4 * det)) / 2
    assert second["wilks_lambda"] == pytest.approx(1 / (1 + smaller))
    assert second["dof"] == (2 - 1) * (3 - 1 - 1)
    assert result["eigenvalues"][1] == pytest.approx(smaller)


def test_manova_wilks_lambda_matches_statsmodels() -> None:
    pandas = pytest.importorskip("pandas")
    from statsmodels.multivariate.manova import MANOVA

    rng = np.random.default_rng(3)
    groups = np.repeat([0, 1, 2, 3], 25)
    x = rng.normal(size=(100, 4)) + np.outer(groups, [0.5, 0.0, -0.3, 0.2])
    frame = pandas.DataFrame(x, columns=["a", "b", "c", "d"]).assign(g=groups)
    fitted = MANOVA.from_formula("a + b + c + d ~ C(g)", data=frame).mv_test()
    expected = fitted.results["C(g)"]["stat"].loc["Wilks' lambda", "Value"]
    result = stats.manova1(x, groups)
    assert result["dimensions"][0]["wilks_lambda"] == pytest.approx(float(expected), rel=1e-9)
    assert len(result["dimensions"]) == 3  # min(p, k - 1)


def test_manova_dimension_is_first_unrejected_hypothesis() -> None:
    rng = np.random.default_rng(4)
    groups = np.repeat([0, 1, 2], 40)
    # Means differ along one direction only: one dimension.
    x = rng.normal(size=(120, 3)) + np.outer(groups * 3.0, [1, 0, 0])
    assert stats.manova1(x, groups)["dimension"] == 1
    with pytest.raises(ValueError):
        stats.manova1(x, np.zeros(120))


def test_plain_turns_nan_into_null_for_strict_json() -> None:
    data = plain({"a": np.float64("nan"), "b": [np.int64(3), np.inf], "c": np.bool_(True)})
    assert json.loads(json.dumps(data, allow_nan=False)) == {"a": None, "b": [3, None],
                                                            "c": True}


def test_trial_table_excludes_aborted_and_rejected_rows() -> None:
    x = np.full((5, 8), 100.0)
    x[:, 6:] = 0.5
    table = TrialTable.from_rows(["square", "square", "triangle", "square", "triangle"], x,
                                 [1, 4, 2, 5, 3])
    assert table.outcome.tolist() == [1, 2, 3]
    assert table.success.tolist() == [True, False, False]
    assert table.partial.tolist() == [False, True, False]
    assert table.success_or_partial.tolist() == [True, True, False]
    assert table.excluded == {"square": {"aborted": 1, "rejected": 1}}
    with pytest.raises(RecordsError):
        TrialTable.from_rows(["square"], x[:1], [7])
