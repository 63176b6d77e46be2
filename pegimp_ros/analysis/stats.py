"""The paper's statistics: histogram fits, PCA, the random-subset test, k-means, MANOVA.

Every function takes plain arrays (parameters in raw units, canonical order) and returns plain
Python numbers; ``None`` stands for a value that is undefined for the data given (too few
trials, a constant column, a singular matrix).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg, stats


def _finite(value: float) -> float | None:
    number = float(value)
    return number if math.isfinite(number) else None


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line ``y = intercept + slope * x`` with the t-test of a zero slope."""

    slope: float | None
    intercept: float | None
    r2: float | None
    p: float | None
    slope_stderr: float | None
    n: int
    x_mean: float | None = None
    sxx: float | None = None
    residual_sd: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"slope": self.slope, "intercept": self.intercept, "r2": self.r2, "p": self.p,
                "slope_stderr": self.slope_stderr, "n": self.n}

    def band(self, x: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray] | None:
        """Pointwise confidence band of the fitted mean at ``x``; None if undefined."""
        if (self.slope is None or self.intercept is None or self.residual_sd is None
                or self.sxx is None or self.x_mean is None or self.n < 3):
            return None
        t = stats.t.ppf(0.5 + level / 2.0, self.n - 2)
        half = t * self.residual_sd * np.sqrt(1.0 / self.n + (x - self.x_mean) ** 2 / self.sxx)
        centre = self.intercept + self.slope * x
        return centre - half, centre + half


def linear_fit(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> LinearFit:
    """Fit a line by least squares (:func:`scipy.stats.linregress`).

    ``p`` is the two-sided p-value of the t-test against a zero slope (n - 2 degrees of
    freedom). With fewer than three points or a constant ``x`` everything is None; with a
    constant ``y`` the slope is 0 and R² and p are None (undefined).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = int(x.size)
    if n < 3 or np.ptp(x) == 0.0:
        return LinearFit(None, None, None, None, None, n)
    x_mean = float(x.mean())
    sxx = float(((x - x_mean) ** 2).sum())
    if np.ptp(y) == 0.0:
        return LinearFit(0.0, float(y[0]), None, None, 0.0, n, x_mean, sxx, 0.0)
    result = stats.linregress(x, y)
    residuals = y - (result.intercept + result.slope * x)
    residual_sd = math.sqrt(float((residuals ** 2).sum()) / (n - 2))
    return LinearFit(_finite(result.slope), _finite(result.intercept),
                     _finite(result.rvalue ** 2), _finite(result.pvalue),
                     _finite(result.stderr), n, x_mean, sxx, residual_sd)


@dataclass(frozen=True)
class HistogramFit:
    """Success rate per equal-width bin of one parameter, and the line fitted to it."""

    edges: np.ndarray
    trials: np.ndarray
    successes: np.ndarray
    fit: LinearFit

    @property
    def centres(self) -> np.ndarray:
        return (self.edges[:-1] + self.edges[1:]) / 2.0

    @property
    def rate(self) -> np.ndarray:
        """Successes / trials per bin; NaN for a bin without trials."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.trials > 0, self.successes / np.maximum(self.trials, 1), np.nan)

    def as_dict(self) -> dict[str, Any]:
        rate = [None if not math.isfinite(r) else float(r) for r in self.rate]
        return {**self.fit.as_dict(), "edges": [float(e) for e in self.edges],
                "centres": [float(c) for c in self.centres],
                "trials": [int(t) for t in self.trials],
                "successes": [int(s) for s in self.successes], "rate": rate}


def level_edges(values: np.ndarray, bins: int) -> np.ndarray | None:
    """Edges of one bin per level, centred on it, for values on an evenly spaced grid of
    fewer than ``bins`` levels from their min to their max (the damping ratios' 0.1 steps;
    a level without trials keeps its empty bin); None for any other values."""
    levels = np.unique(values)
    if levels.size < 2:
        return None
    steps = np.diff(levels)
    step = float(steps.min())
    multiples = steps / step
    count = int(round((levels[-1] - levels[0]) / step)) + 1
    if count >= bins or not np.allclose(multiples, np.round(multiples), rtol=0.0, atol=1e-6):
        return None
    return levels[0] + step * (np.arange(count + 1) - 0.5)


def histogram_fit(values: np.ndarray, success: np.ndarray, bins: int = 10) -> HistogramFit:
    """Bin ``values`` into ``bins`` equal-width bins between their min and max; fit the rate.

    Values on an evenly spaced grid of fewer than ``bins`` levels (the design's nine damping
    ratios; see :func:`level_edges`) get one bin per level, centred on it, instead:
    equal-width bins would leave some bins empty and put centres between the levels. The rate
    of a bin is successes / trials in it (the last bin includes the maximum, as in
    :func:`numpy.histogram`). The line is fitted to (bin centre in the parameter's units,
    rate as a fraction), over bins that hold at least one trial.

    :raises ValueError: for fewer than one bin or mismatched lengths.
    """
    values = np.asarray(values, dtype=np.float64)
    success = np.asarray(success, dtype=bool)
    if bins < 1:
        raise ValueError(f"bins must be at least 1, got {bins}")
    if values.shape != success.shape:
        raise ValueError("values and success differ in length")
    if values.size == 0:
        edges = np.linspace(0.0, 1.0, bins + 1)
        zeros = np.zeros(bins, dtype=np.int64)
        return HistogramFit(edges, zeros, zeros, LinearFit(None, None, None, None, None, 0))
    low, high = float(values.min()), float(values.max())
    levels = level_edges(values, bins)
    if levels is not None:
        edges = levels
    else:
        edges = np.linspace(low, high, bins + 1) if high > low else np.linspace(
            low - 0.5, low + 0.5, bins + 1)
    trials, _ = np.histogram(values, bins=edges)
    successes, _ = np.histogram(values[success], bins=edges)
    result = HistogramFit(edges, trials.astype(np.int64), successes.astype(np.int64),
                          LinearFit(None, None, None, None, None, 0))
    used = result.trials > 0
    fit = linear_fit(result.centres[used], result.rate[used])
    return HistogramFit(result.edges, result.trials, result.successes, fit)


@dataclass(frozen=True)
class PcaResult:
    """PCA of mean-centred data in raw units (columns of ``components`` are the PCs)."""

    mean: np.ndarray
    components: np.ndarray
    eigenvalues: np.ndarray

    @property
    def vaf(self) -> np.ndarray:
        """Variance accounted for per PC, percent."""
        total = self.eigenvalues.sum()
        return 100.0 * self.eigenvalues / total if total > 0 else np.full_like(
            self.eigenvalues, np.nan)

    @property
    def vaf3(self) -> float:
        return float(self.vaf[:3].sum())

    def project(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.mean) @ self.components

    def as_dict(self) -> dict[str, Any]:
        vaf = self.vaf
        return {"vaf": [_finite(v) for v in vaf],
                "cumulative": [_finite(v) for v in np.cumsum(vaf)],
                "vaf3": _finite(self.vaf3),
                "eigenvalues": [float(v) for v in self.eigenvalues],
                "mean": [float(v) for v in self.mean],
                "components": [[float(v) for v in row] for row in self.components]}


def pca(x: np.ndarray) -> PcaResult:
    """Principal components of ``x`` (n, p), mean-centred, raw units, by SVD.

    Eigenvalues are variances (divisor n - 1). Each component's sign is fixed so that its
    largest-magnitude coefficient is positive (MATLAB's ``pca`` convention).

    :raises ValueError: for fewer than two rows.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError("PCA needs at least two rows")
    mean = x.mean(axis=0)
    _, singular, vt = np.linalg.svd(x - mean, full_matrices=False)
    components = vt.T
    biggest = np.argmax(np.abs(components), axis=0)
    signs = np.sign(components[biggest, np.arange(components.shape[1])])
    signs[signs == 0] = 1.0
    components = components * signs
    eigenvalues = singular ** 2 / (x.shape[0] - 1)
    return PcaResult(mean, components, eigenvalues)


def vaf_slope(x: np.ndarray, count: int = 3) -> float:
    """Slope of the VAF (percent) of the first ``count`` PCs against PC number."""
    vaf = pca(x).vaf[:count]
    return float(np.polyfit(np.arange(1, vaf.size + 1), vaf, 1)[0])


def random_subset_test(x: np.ndarray, success: np.ndarray, repetitions: int,
                       rng: np.random.Generator) -> dict[str, Any]:
    """Compare the successes' VAF slope (first 3 PCs) with random subsets of equal size.

    Each repetition draws, without replacement, as many trials from all of ``x`` as there are
    successes and computes the same slope. The paired t-test (:func:`scipy.stats.ttest_rel`)
    pairs the successes' slope with each random slope; as the successes' slope is one number,
    it equals a one-sample t-test of the random slopes against it. A more negative slope means
    the variance falls off faster, i.e. the successes lie closer to a low-dimensional subspace.

    That t-test's p shrinks with the number of repetitions whatever the data; ``rank_p``, the
    share of random slopes at or below the successes' one, (1 + count) / (1 + repetitions), is
    the permutation-test answer to "is the successes' slope unusually steep?".
    """
    x = np.asarray(x, dtype=np.float64)
    success = np.asarray(success, dtype=bool)
    n = int(success.sum())
    if n < 4 or repetitions < 2 or x.shape[0] <= n:
        return {"n": n, "repetitions": repetitions, "success_slope": None,
                "random_slope_mean": None, "random_slope_sd": None, "t": None, "p": None,
                "rank_p": None, "random_slopes": []}
    own = vaf_slope(x[success])
    randoms = np.array([vaf_slope(x[rng.choice(x.shape[0], n, replace=False)])
                        for _ in range(repetitions)])
    if np.ptp(randoms) == 0.0:
        t_value, p_value = None, None
    else:
        test = stats.ttest_rel(np.full(repetitions, own), randoms)
        t_value, p_value = _finite(test.statistic), _finite(test.pvalue)
    return {"n": n, "repetitions": repetitions, "success_slope": own,
            "random_slope_mean": float(randoms.mean()),
            "random_slope_sd": float(randoms.std(ddof=1)), "t": t_value, "p": p_value,
            "rank_p": float((1 + int((randoms <= own).sum())) / (1 + repetitions)),
            "random_slopes": [float(v) for v in randoms]}


@dataclass(frozen=True)
class KMeansResult:
    """Mean silhouette per k and the clustering at the best k."""

    silhouette: dict[int, float]
    best_k: int | None
    labels: np.ndarray | None
    centroids: np.ndarray | None

    def as_dict(self) -> dict[str, Any]:
        sizes = (np.bincount(self.labels).tolist() if self.labels is not None else None)
        return {"best_k": self.best_k,
                "silhouette": {str(k): _finite(v) for k, v in self.silhouette.items()},
                "sizes": sizes,
                "centroids": (None if self.centroids is None else
                              [[float(v) for v in row] for row in self.centroids])}


def kmeans_silhouette(x: np.ndarray, k_values: Sequence[int] = range(2, 11),
                      replicates: int = 5, seed: int = 0) -> KMeansResult:
    """K-means (k-means++, ``replicates`` restarts) for each k; pick k by mean silhouette.

    Silhouettes use squared Euclidean distance (MATLAB's default for ``kmeans`` results, as
    the paper used). Values of k with fewer than k + 1 points are skipped; ties go to the
    smaller k. Cluster labels are renumbered by first appearance in ``x``.
    """
    from sklearn.cluster import KMeans
    from sklearn.metrics import silhouette_score
    from threadpoolctl import threadpool_limits

    x = np.asarray(x, dtype=np.float64)
    scores: dict[int, float] = {}
    fits: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    # One thread: on small data OpenMP start-up costs ~100x the work (and the machine is shared).
    with threadpool_limits(limits=1):
        for k in k_values:
            if x.shape[0] <= k:
                continue
            model = KMeans(n_clusters=k, n_init=replicates, random_state=seed).fit(x)
            labels = model.labels_
            if np.unique(labels).size < 2:
                continue
            scores[k] = float(silhouette_score(x, labels, metric="sqeuclidean"))
            fits[k] = (labels, model.cluster_centers_)
    if not scores:
        return KMeansResult({}, None, None, None)
    best = max(scores, key=lambda k: (scores[k], -k))
    labels, centroids = fits[best]
    order = list(dict.fromkeys(labels.tolist()))
    remap = np.empty(best, dtype=np.int64)
    remap[order] = np.arange(len(order))
    new_centroids = np.empty_like(centroids)
    new_centroids[remap] = centroids
    return KMeansResult(scores, best, remap[labels], new_centroids)


def manova1(x: np.ndarray, groups: np.ndarray, alpha: float = 0.05) -> dict[str, Any]:
    """One-way MANOVA with the dimensionality estimate of MATLAB's ``manova1``.

    With W the within-group and B the between-group SSCP matrices and λ_1 ≥ λ_2 ≥ ... the
    eigenvalues of W⁻¹B, for each dimension d = 0 .. min(p, k - 1) - 1 (the hypothesis "the
    group means lie in a d-dimensional space"):
    Λ_d = Π_{i>d} 1/(1 + λ_i), chi2 = -(n - 1 - (p + k)/2) ln Λ_d, dof = (p - d)(k - 1 - d),
    p-value from the chi-square distribution (Bartlett's approximation). ``dimension`` is the
    smallest d whose hypothesis is not rejected at ``alpha``.

    :raises ValueError: for fewer than two groups or mismatched lengths.
    """
    x = np.asarray(x, dtype=np.float64)
    groups = np.asarray(groups)
    if x.ndim != 2 or x.shape[0] != groups.shape[0]:
        raise ValueError("x must be (n, p) with one group label per row")
    names = list(dict.fromkeys(groups.tolist()))
    n, p = x.shape
    k = len(names)
    if k < 2:
        raise ValueError("MANOVA needs at least two groups")
    grand = x.mean(axis=0)
    within = np.zeros((p, p))
    between = np.zeros((p, p))
    for name in names:
        members = x[groups == name]
        centred = members - members.mean(axis=0)
        within += centred.T @ centred
        offset = (members.mean(axis=0) - grand)[:, None]
        between += members.shape[0] * (offset @ offset.T)
    base: dict[str, Any] = {"n": n, "variables": p, "groups": k, "alpha": alpha}
    if n - k < p:
        return {**base, "eigenvalues": None, "dimensions": [], "dimension": None,
                "note": "fewer error degrees of freedom than variables"}
    try:
        eigenvalues = linalg.eigh(between, within, eigvals_only=True)
    except linalg.LinAlgError:
        return {**base, "eigenvalues": None, "dimensions": [], "dimension": None,
                "note": "within-group SSCP matrix is singular"}
    eigenvalues = np.clip(np.sort(eigenvalues)[::-1], 0.0, None)
    count = min(p, k - 1)
    factor = n - 1 - (p + k) / 2.0
    dimensions = []
    dimension = count
    for d in range(count):
        wilks = float(np.prod(1.0 / (1.0 + eigenvalues[d:count])))
        chi2 = float(-factor * math.log(wilks)) if wilks > 0 else math.inf
        dof = (p - d) * (k - 1 - d)
        p_value = float(stats.chi2.sf(chi2, dof))
        dimensions.append({"d": d, "wilks_lambda": _finite(wilks), "chi2": _finite(chi2),
                           "dof": dof, "p": _finite(p_value)})
        if p_value >= alpha and dimension == count:
            dimension = d
    return {**base, "eigenvalues": [float(v) for v in eigenvalues[:count]],
            "dimensions": dimensions, "dimension": dimension}
