"""PNG figures of the analyses (matplotlib's Agg canvas, no display, no pyplot state)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pegimp_ros.analysis.stats import HistogramFit, PcaResult
from pegimp_ros.core.impedance import PARAMETER_NAMES, UNITS

DPI = 110
PEG_COLOURS = {"triangle": "tab:blue", "square": "tab:orange", "hexagon": "tab:green",
               "cylinder": "tab:red", "all": "tab:gray"}
#: Lines of all pegs together: black and dashed, under the pegs' lines (never hiding one).
ALL_LINE: Mapping[str, Any] = {"color": "black", "ls": "--", "zorder": 1.5}


def _line_style(peg: str) -> dict[str, Any]:
    """Colour (and for "all" dash and drawing order) of a peg's line."""
    return dict(ALL_LINE) if peg == "all" else {"color": PEG_COLOURS.get(peg), "zorder": 2}


def _figure(width: float, height: float, **adjust: float) -> Any:
    """A figure with fixed margins (a layout engine would double the drawing time)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=DPI)
    figure.subplots_adjust(**{"left": 0.1, "right": 0.97, "bottom": 0.13, "top": 0.88,
                              **adjust})
    return figure


def _keep_ylabel_inside(figure: Any, axes: Any, margin_px: float = 4.0) -> None:
    """Widen the left margin until the y label (beside tick labels of any width) fits."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(figure).get_renderer()
    left = axes.yaxis.label.get_window_extent(renderer).x0
    if left < margin_px:
        shift = (margin_px - left) / figure.bbox.width
        figure.subplots_adjust(left=figure.subplotpars.left + shift)


def _save(figure: Any, path: Path) -> Path:
    figure.savefig(path, format="png")
    return path


#: Below this a p-value is shown as a bound: double precision cannot resolve it further.
P_FLOOR = 1e-16


def format_p(value: float, digits: int = 2, relation: bool = False) -> str:
    """``< 1e-16`` for p-values below double precision's resolution, else ``digits``
    significant digits; with ``relation`` the equal sign is written too (``= 0.034``)."""
    if value < P_FLOOR:
        return "< 1e-16"
    text = f"{value:.{digits}g}"
    return f"= {text}" if relation else text


def _label(name: str) -> str:
    unit = UNITS[name]
    return f"{name} ({unit})" if unit else name


def success_rates(rates: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Bar chart of the success and the success-or-partial rate per peg (Table I)."""
    figure = _figure(6.0, 3.5, top=0.8)
    axes = figure.add_subplot()
    pegs = list(rates)
    positions = np.arange(len(pegs))
    success = [100.0 * (rates[p]["rate"] or 0.0) for p in pegs]
    reached = [100.0 * (rates[p]["success_or_partial_rate"] or 0.0) for p in pegs]
    for offset, values, label in ((-0.2, success, "success"),
                                  (0.2, reached, "success or partial")):
        axes.bar(positions + offset, values, 0.4, label=label)
        for position, value in zip(positions, values):
            axes.annotate(f"{value:.1f}%", (position + offset, value), ha="center",
                          va="bottom", fontsize=7)
    axes.set_xticks(positions, pegs)
    axes.set_ylabel("rate (%)")
    axes.set_ylim(0, max(10.0, 1.12 * max(success + reached, default=0.0)))
    axes.set_title("Success rate per peg", pad=22)
    # Above the plot area, so that it never covers a bar.
    axes.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, fontsize=8,
                frameon=False)
    return _save(figure, path)


def histogram_fits(peg: str, fits: Mapping[str, HistogramFit], path: Path) -> Path:
    """Success rate per bin and fitted line with its 95% band, one panel per parameter."""
    figure = _figure(14.0, 6.5, left=0.05, right=0.99, bottom=0.09, top=0.9, wspace=0.3,
                     hspace=0.42)
    grid = figure.subplots(2, 4)
    for axes, name in zip(grid.ravel(), PARAMETER_NAMES):
        fit = fits[name]
        widths = np.diff(fit.edges)
        rate = np.nan_to_num(fit.rate) * 100.0
        axes.bar(fit.centres, rate, widths * 0.9, color=PEG_COLOURS.get(peg, "tab:gray"),
                 alpha=0.6, zorder=1)
        empty = fit.trials == 0  # no trial in the bin: no rate (unlike a rate of 0%)
        if empty.any():
            axes.plot(fit.centres[empty], np.zeros(int(empty.sum())), "x", color="0.3", ms=5,
                      clip_on=False)
        line = fit.fit
        if line.slope is not None and line.intercept is not None:
            xs = np.linspace(fit.edges[0], fit.edges[-1], 200)
            axes.plot(xs, 100.0 * (line.intercept + line.slope * xs), color="black", lw=1.2)
            band = line.band(xs)
            if band is not None:
                # Under the bars: the band must not grey them out.
                axes.fill_between(xs, 100.0 * band[0], 100.0 * band[1], color="black",
                                  alpha=0.15, lw=0, zorder=0.5)
            r2 = "n/a" if line.r2 is None else f"{line.r2:.2f}"
            p = "p n/a" if line.p is None else "p " + format_p(line.p, relation=True)
            axes.set_title(f"{name}: R² = {r2}, {p}", fontsize=9)
        else:
            axes.set_title(f"{name}: no fit", fontsize=9)
        # A rate is never negative: the line and band leave the plot where they drop below 0%.
        axes.set_ylim(bottom=0.0)
        axes.set_xlabel(_label(name), fontsize=8)
        axes.set_ylabel("success rate (%)", fontsize=8)
        axes.tick_params(labelsize=7)
    figure.suptitle(f"Success rate per bin with linear fit and 95% band: {peg}"
                    + (" (× = bin without trials)" if any((f.trials == 0).any()
                                                          for f in fits.values()) else ""))
    return _save(figure, path)


def vaf(pcas: Mapping[str, PcaResult], path: Path) -> Path:
    """VAF per PC and cumulative VAF of the successes, per peg."""
    figure = _figure(10.0, 3.8, left=0.07, wspace=0.25)
    left, right = figure.subplots(1, 2)
    for peg, result in pcas.items():
        values = result.vaf
        pcs = np.arange(1, values.size + 1)
        left.plot(pcs, values, marker="o", label=peg, **_line_style(peg))
        right.plot(pcs, np.cumsum(values), marker="o", label=peg, **_line_style(peg))
    left.set_xlabel("principal component")
    left.set_ylabel("VAF (%)")
    left.set_title("VAF per PC (successes, raw units)")
    right.set_xlabel("number of PCs")
    right.set_ylabel("cumulative VAF (%)")
    right.axvline(3, color="gray", ls=":")
    right.annotate("3 PCs (VAF3)", (3, 0.02), xycoords=("data", "axes fraction"),
                   xytext=(4, 0), textcoords="offset points", fontsize=8, color="gray")
    right.set_title("Cumulative VAF")
    left.legend(fontsize=8)
    return _save(figure, path)


def _pc_axes(figure: Any, title: str) -> Any:
    """3-D axes for PC scores, with room for the PC3 label beside its tick labels."""
    axes = figure.add_subplot(projection="3d")
    axes.set_box_aspect(None, zoom=0.88)
    axes.set_xlabel("PC1", labelpad=8)
    axes.set_ylabel("PC2", labelpad=8)
    axes.set_zlabel("PC3", labelpad=14)
    axes.tick_params(labelsize=8)
    axes.tick_params(axis="z", pad=6)
    axes.set_title(title)
    return axes


def projection(peg: str, result: PcaResult, success_x: np.ndarray, failure_x: np.ndarray,
               path: Path, max_failures: int = 3000, seed: int = 0) -> Path:
    """Successes and the other kept trials projected into the successes' first three PCs."""
    figure = _figure(6.5, 5.5, left=0.0, right=0.93, bottom=0.02, top=0.93)
    axes = _pc_axes(figure, f"Trials in the successes' 3-PC space: {peg}")
    total_failures = failure_x.shape[0]
    if total_failures > max_failures:
        chosen = np.random.default_rng(seed).choice(total_failures, max_failures,
                                                    replace=False)
        failure_x = failure_x[np.sort(chosen)]
    failures = result.project(failure_x)
    successes = result.project(success_x)
    dims = min(3, successes.shape[1])
    if dims == 3:
        shown = (f"{failure_x.shape[0]} of {total_failures} shown"
                 if failure_x.shape[0] < total_failures else f"{total_failures}")
        axes.scatter(failures[:, 0], failures[:, 1], failures[:, 2], s=4, c="0.25",
                     alpha=0.35, linewidths=0, depthshade=False,
                     label=f"failure or partial ({shown})")
        axes.scatter(successes[:, 0], successes[:, 1], successes[:, 2], s=9,
                     c=PEG_COLOURS.get(peg, "tab:blue"), edgecolors="white", linewidths=0.3,
                     depthshade=False, label=f"success ({success_x.shape[0]})")
    axes.legend(fontsize=8, loc="upper left", markerscale=2.5)
    return _save(figure, path)


def random_subsets(tests: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Distribution of random-subset VAF slopes against the successes' slope, per peg."""
    from matplotlib.ticker import MaxNLocator

    pegs = [p for p in tests if tests[p]["success_slope"] is not None]
    columns = min(3, max(1, len(pegs)))
    rows = max(1, -(-len(pegs) // columns))
    figure = _figure(3.6 * columns, 0.6 + 2.9 * rows, left=0.08 if columns > 1 else 0.16,
                     right=0.98, bottom=0.12 if rows > 1 else 0.17,
                     top=1.0 - 0.85 / (0.6 + 2.9 * rows), wspace=0.3, hspace=0.6)
    panels = figure.subplots(rows, columns, squeeze=False).ravel()
    for axes in panels[len(pegs):]:
        axes.set_visible(False)
    for axes, peg in zip(panels, pegs):
        test = tests[peg]
        axes.hist(test["random_slopes"], bins=30, color="lightgray", edgecolor="gray")
        colour = "black" if peg == "all" else PEG_COLOURS.get(peg, "black")
        axes.axvline(test["success_slope"], color=colour, lw=2)
        p = "n/a" if test["p"] is None else format_p(test["p"], relation=True)
        rank = "" if test.get("rank_p") is None else f", rank p = {test['rank_p']:.2g}"
        axes.set_title(f"{peg}: t-test p {p}{rank}", fontsize=9)
        axes.set_xlabel("slope of VAF, PCs 1-3 (%/PC)", fontsize=8)
        axes.set_ylabel("random subsets", fontsize=8)
        axes.xaxis.set_major_locator(MaxNLocator(5))
        axes.tick_params(labelsize=7)
    figure.suptitle("Successes (vertical line; black for all pegs) vs random subsets of equal "
                    "size (grey bars)", fontsize=10)
    return _save(figure, path)


def silhouettes(kmeans: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Mean silhouette (squared Euclidean) against k, per peg; the best k marked."""
    figure = _figure(6.5, 4.0, left=0.13)
    axes = figure.add_subplot()
    for peg, result in kmeans.items():
        ks = [int(k) for k in result["silhouette"]]
        values = [result["silhouette"][str(k)] for k in ks]
        style = _line_style(peg)
        axes.plot(ks, values, marker="o", label=f"{peg} (k={result['best_k']})", **style)
        if result["best_k"] is not None:
            axes.plot([result["best_k"]], [result["silhouette"][str(result["best_k"])]],
                      marker="*", ms=14, color=style["color"], zorder=style["zorder"])
    axes.set_xlabel("k")
    axes.set_ylabel("mean silhouette\n(squared Euclidean)")
    axes.set_title("K-means on successful trials")
    axes.legend(fontsize=8)
    _keep_ylabel_inside(figure, axes)
    return _save(figure, path)


def clusters(peg: str, result: PcaResult, success_x: np.ndarray, labels: np.ndarray,
             path: Path) -> Path:
    """K-means clusters of the successes drawn in their 3-PC space."""
    figure = _figure(6.5, 5.5, left=0.0, right=0.93, bottom=0.02, top=0.93)
    axes = _pc_axes(figure, f"K-means clusters in PC space: {peg}")
    scores = result.project(success_x)
    if scores.shape[1] >= 3:
        for label in np.unique(labels):
            members = scores[labels == label]
            axes.scatter(members[:, 0], members[:, 1], members[:, 2], s=9,
                         edgecolors="white", linewidths=0.3, depthshade=False,
                         label=f"cluster {label + 1} ({members.shape[0]})")
    axes.legend(fontsize=8, loc="upper left", markerscale=1.5)
    return _save(figure, path)


def predicted(peg: str, summary: Mapping[str, Any], observed: np.ndarray, path: Path) -> Path:
    """Histograms of predicted successes per parameter, with the observed successes overlaid."""
    figure = _figure(14.0, 6.5, left=0.05, right=0.99, bottom=0.09, top=0.9, wspace=0.3,
                     hspace=0.42)
    grid = figure.subplots(2, 4)
    for column, (axes, name) in enumerate(zip(grid.ravel(), PARAMETER_NAMES)):
        histogram = summary["histograms"][name]
        edges = np.asarray(histogram["edges"])
        counts = np.asarray(histogram["counts"], dtype=float)
        total = counts.sum()
        axes.stairs(counts / total if total else counts, edges, fill=True, alpha=0.5,
                    label=f"predicted successes ({int(total)})")
        if observed.shape[0]:
            seen, _ = np.histogram(np.clip(observed[:, column], edges[0], edges[-1]),
                                   bins=edges)
            axes.stairs(seen / seen.sum(), edges, color="black",
                        label=f"observed successes ({observed.shape[0]})")
        axes.set_xlabel(_label(name), fontsize=8)
        axes.set_ylabel("fraction", fontsize=8)
        axes.tick_params(labelsize=7)
    grid[0, 0].legend(fontsize=7)
    figure.suptitle(f"Predicted successes (uniform draws, p ≥ 0.5): {peg}, "
                    f"{summary['successes']} of {summary['draws']} draws")
    return _save(figure, path)


def is_png(path: Path) -> bool:
    """Whether ``path`` starts with the PNG signature."""
    with open(path, "rb") as handle:
        return handle.read(8) == b"\x89PNG\r\n\x1a\n"


__all__: Sequence[str] = (
    "clusters", "histogram_fits", "is_png", "predicted", "projection", "random_subsets",
    "silhouettes", "success_rates", "vaf",
)
