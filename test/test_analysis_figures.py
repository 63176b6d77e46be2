"""What a reader sees in the analysis figures: nothing hidden, nothing impossible drawn."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from pegimp_ros.analysis import figures, stats  # noqa: E402
from pegimp_ros.core.impedance import PARAMETER_NAMES, renderable_bounds  # noqa: E402


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures the functions would save, drawn with the Agg renderer."""
    kept: list[Any] = []

    def keep(figure: Any, path: Path) -> Path:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(figure).draw()
        kept.append(figure)
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return kept


def _overlap(a: Any, b: Any) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_p_values_read_as_a_reader_expects() -> None:
    assert figures.format_p(0.0) == "< 1e-16"
    assert figures.format_p(3e-300) == "< 1e-16"
    assert figures.format_p(2.5e-17, relation=True) == "< 1e-16"
    assert figures.format_p(0.0342, relation=True) == "= 0.034"
    assert figures.format_p(1.23e-5, digits=3) == "1.23e-05"


def test_success_rate_legend_covers_no_bar(drawn: list[Any], tmp_path: Path) -> None:
    # The tallest bar last, where a legend in the best corner used to sit on it.
    rates = {peg: {"rate": r / 100, "success_or_partial_rate": q / 100} for peg, r, q in
             (("triangle", 1.5, 41.1), ("square", 9.8, 34.6), ("all", 4.1, 42.0))}
    figures.success_rates(rates, tmp_path / "s.png")
    figure = drawn[-1]
    axes = figure.axes[0]
    renderer = figure.canvas.get_renderer()
    legend = axes.get_legend().get_window_extent(renderer)
    bars = [patch.get_window_extent(renderer) for patch in axes.patches]
    labels = [text.get_window_extent(renderer) for text in axes.texts]
    assert len(bars) == 6 and len(labels) == 6
    assert not any(_overlap(legend, box) for box in bars + labels)
    assert [t.get_text() for t in axes.get_legend().get_texts()] == ["success",
                                                                    "success or partial"]


def test_histogram_fit_never_shows_negative_rates(drawn: list[Any], tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    low, high = renderable_bounds()
    x = rng.uniform(low, high, size=(2000, 8))
    success = rng.uniform(size=2000) < np.clip((x[:, 2] - 500) / 1000, 0, 1)  # 0 below 500
    fits = {name: stats.histogram_fit(x[:, i], success, 10)
            for i, name in enumerate(PARAMETER_NAMES)}
    line = fits["k_z"].fit
    assert line.intercept + line.slope * low[2] < 0  # the fitted line does dip below 0
    figures.histogram_fits("square", fits, tmp_path / "h.png")
    for axes in drawn[-1].axes:
        assert axes.get_ylim()[0] == 0.0
    assert "p = " in drawn[-1].axes[2].get_title() or "p < 1e-16" in drawn[-1].axes[2].get_title()


def _pca_case(rng: np.random.Generator) -> tuple[stats.PcaResult, np.ndarray, np.ndarray]:
    low, high = renderable_bounds()
    x = rng.uniform(low, high, size=(3000, 8))
    success = x[:, 2] > 800
    return stats.pca(x[success]), x[success], x[~success]


def test_projection_shows_failures_and_a_clear_pc3_label(drawn: list[Any],
                                                         tmp_path: Path) -> None:
    from matplotlib.colors import to_rgba

    result, successes, failures = _pca_case(np.random.default_rng(1))
    figures.projection("square", result, successes, failures, tmp_path / "p.png",
                       max_failures=1000)
    figure = drawn[-1]
    axes = figure.axes[0]
    renderer = figure.canvas.get_renderer()
    failure_points = axes.collections[0]
    red, green, blue, alpha = to_rgba(failure_points.get_facecolor()[0])
    luminance = 0.2126 * red + 0.7152 * green + 0.0722 * blue
    # Visible on the light 3-D panes: dark enough and not too transparent.
    assert luminance * alpha + (1 - alpha) * 0.95 < 0.8
    assert failure_points.get_sizes()[0] >= 3
    label = axes.zaxis.label.get_window_extent(renderer)
    ticks = [t.get_window_extent(renderer) for t in axes.zaxis.get_ticklabels()
             if t.get_visible() and t.get_text()]
    assert ticks and not any(_overlap(label, box) for box in ticks)
    legend = [t.get_text() for t in axes.get_legend().get_texts()]
    assert legend[0] == f"failure or partial (1000 of {failures.shape[0]} shown)"
    assert legend[1] == f"success ({successes.shape[0]})"
    assert figure.get_window_extent(renderer).contains(label.x1, label.y1)


def test_random_subset_panels_wrap_and_name_both_tests(drawn: list[Any],
                                                       tmp_path: Path) -> None:
    tests = {peg: {"success_slope": -20.0, "random_slopes": list(np.linspace(-8, -2, 50)),
                   "p": 0.0, "rank_p": 1 / 51}
             for peg in ("triangle", "square", "hexagon", "cylinder", "all")}
    figures.random_subsets(tests, tmp_path / "r.png")
    figure = drawn[-1]
    visible = [axes for axes in figure.axes if axes.get_visible()]
    assert len(visible) == 5 and figure.get_size_inches()[0] <= 11.0  # two rows of three
    assert visible[0].get_title() == "triangle: t-test p < 1e-16, rank p = 0.02"
