"""What the report's figures show, checked on matplotlib's artists (not pixels): no "all" that
repeats the one peg, damping bins on its levels, the band under the bars, labels inside the
figure, legends beside the data, the FRI trial plot on the robot's trial time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from pegimp_ros.adaptive import report as adaptive_report
from pegimp_ros.analysis import figures, stats
from pegimp_ros.analysis.report import AnalysisOptions, run_analysis
from pegimp_ros.core.impedance import PARAMETER_NAMES, renderable_bounds
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.records import read_table

LEVELS = np.round(np.arange(1, 10) / 10, 1)  # the design's damping ratios


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The figures the analysis would save, by file name, drawn with the Agg renderer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    kept: dict[str, Any] = {}

    def keep(figure: Any, path: Path) -> Path:
        FigureCanvasAgg(figure).draw()
        kept[Path(path).name] = figure
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return kept


def _overlap(a: Any, b: Any) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _synthetic(rows: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer stiffness, damping on its nine levels; success likelier with high k_z, k_c."""
    rng = np.random.default_rng(seed)
    low, high = renderable_bounds()
    x = np.round(rng.uniform(low, high, size=(rows, 8)))
    x[:, 6:] = rng.choice(LEVELS, size=(rows, 2))
    success = rng.uniform(size=rows) < 0.3 * ((x[:, 2] - 50) / 950 + (x[:, 5] - 5) / 195)
    return x, success, success | (rng.uniform(size=rows) < 0.3)


def _analyse(tmp_path: Path, pegs: tuple[str, ...]) -> str:
    folder = tmp_path / "txt"
    folder.mkdir()
    for seed, peg in enumerate(pegs):
        write_paper_file(folder / f"parameters_{peg}.txt", *_synthetic(600, seed))
    run_analysis(read_table(folder), tmp_path / "out",
                 AnalysisOptions(repetitions=40, progress=False))
    return (tmp_path / "out" / "report.md").read_text()


def _legend(axes: Any) -> list[str]:
    return [t.get_text() for t in axes.get_legend().get_texts()]


def test_single_peg_report_has_no_all_duplicate(drawn: dict[str, Any], tmp_path: Path) -> None:
    report = _analyse(tmp_path, ("square",))
    assert not [name for name in drawn if "_all" in name]
    assert "| all |" not in report and "### all" not in report and "all 1" not in report
    assert "`all` rows, which would repeat it" in report
    assert [t.get_text() for t in drawn["success_rates.png"].axes[0].get_xticklabels()] == [
        "square"]
    assert _legend(drawn["pca_vaf.png"].axes[0]) == ["square"]
    assert [line.get_label() for line in drawn["kmeans_silhouette.png"].axes[0].get_lines()
            if not line.get_label().startswith("_")][0].startswith("square")
    assert len(drawn["kmeans_silhouette.png"].axes[0].get_lines()) == 2  # the line, the star
    assert [a.get_title().split(":")[0] for a in drawn["random_subsets.png"].axes
            if a.get_visible()] == ["square"]
    # results.json keeps every group
    import json
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert "all" in results["success_rate"] and "all" in results["pca"]


def test_all_pegs_line_is_apart_from_the_pegs(drawn: dict[str, Any], tmp_path: Path) -> None:
    from matplotlib.colors import to_rgba

    _analyse(tmp_path, ("triangle", "square"))
    for name in ("pca_vaf.png", "kmeans_silhouette.png"):
        lines = {line.get_label().split(" ")[0]: line
                 for line in drawn[name].axes[0].get_lines() if line.get_marker() == "o"}
        assert set(lines) == {"triangle", "square", "all"}, name
        everyone = lines["all"]
        assert everyone.get_linestyle() == "--" and to_rgba(everyone.get_color()) == (0, 0, 0, 1)
        assert all(everyone.get_zorder() < lines[p].get_zorder() for p in ("triangle", "square"))
    panels = {a.get_title().split(":")[0]: a for a in drawn["random_subsets.png"].axes
              if a.get_visible()}
    bars = to_rgba(panels["all"].patches[0].get_facecolor())
    line = to_rgba(panels["all"].get_lines()[0].get_color())
    assert line == (0, 0, 0, 1) and line != bars
    title = drawn["random_subsets.png"]._suptitle.get_text()
    assert "coloured" not in title and "black for all pegs" in title


def test_damping_bins_are_centred_on_its_levels(drawn: dict[str, Any], tmp_path: Path) -> None:
    x, success, _ = _synthetic(900, 4)
    fit = stats.histogram_fit(x[:, 6], success, bins=10)
    assert fit.centres == pytest.approx(LEVELS)
    assert fit.edges == pytest.approx(np.arange(0.05, 1.0, 0.1))
    assert (fit.trials > 0).all() and fit.fit.n == 9
    # stiffness keeps ten equal bins between its observed min and max
    stiffness = stats.histogram_fit(x[:, 2], success, bins=10)
    assert stiffness.edges == pytest.approx(np.linspace(x[:, 2].min(), x[:, 2].max(), 11))
    # a level without trials keeps its (empty) bin; an uneven set of values is not a grid
    gap = stats.histogram_fit(np.array([0.1, 0.2, 0.4, 0.5]), np.array([1, 0, 1, 0], bool), 10)
    assert gap.centres == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5]) and gap.trials[2] == 0
    assert stats.level_edges(np.array([0.0, 1.0, 2.5]), 10) is None


def test_histogram_band_is_under_the_bars(drawn: dict[str, Any], tmp_path: Path) -> None:
    x, success, _ = _synthetic(900, 5)
    fits = {name: stats.histogram_fit(x[:, i], success, 10)
            for i, name in enumerate(PARAMETER_NAMES)}
    figures.histogram_fits("square", fits, tmp_path / "h.png")
    for axes in drawn["h.png"].axes:
        if not axes.collections:
            continue
        band = max(c.get_zorder() for c in axes.collections)
        assert all(band < bar.get_zorder() for bar in axes.patches)


def test_silhouette_label_is_inside_the_figure(drawn: dict[str, Any], tmp_path: Path) -> None:
    # close scores: tick labels of five characters (0.515), as real silhouettes give
    kmeans = {"square": {"silhouette": {str(k): 0.52 - 0.0012 * k for k in range(2, 11)},
                         "best_k": 2}}
    figures.silhouettes(kmeans, tmp_path / "k.png")
    figure = drawn["k.png"]
    renderer = figure.canvas.get_renderer()
    label = figure.axes[0].yaxis.label.get_window_extent(renderer)
    box = figure.get_window_extent(renderer)
    assert box.x0 <= label.x0 and label.x1 <= box.x1
    assert box.y0 <= label.y0 and label.y1 <= box.y1


def test_adaptive_map_legend_beside_it_and_markers_edged(drawn: dict[str, Any],
                                                         tmp_path: Path) -> None:
    from matplotlib.colors import to_rgba

    grid = [list(np.linspace(50, 1000, 20)), list(np.linspace(5, 200, 20))]
    a, b = np.meshgrid(np.linspace(0, 1, 20), np.linspace(0, 1, 20))
    feasibility = {"axes": ["k_z", "k_c"], "grid": grid, "predicted": (a * b).tolist(),
                   "trials": {"x": [[990, 195], [60, 10], [500, 100]],
                              "outcome_value": [0.0, 1.0, 2.0]}}
    adaptive_report._map_figure("square", feasibility, tmp_path / "m.png")
    figure = drawn["m.png"]
    axes = figure.axes[0]
    renderer = figure.canvas.get_renderer()
    legend = axes.get_legend().get_window_extent(renderer)
    assert not _overlap(legend, axes.get_window_extent(renderer))
    assert figure.get_window_extent(renderer).contains(legend.x0, legend.y0)
    assert _legend(axes) == ["failure", "partial", "success"]
    for points in axes.collections[1:]:  # the outcome markers, after the map's mesh
        assert to_rgba(points.get_edgecolor()[0]) == (0, 0, 0, 1)
        assert points.get_linewidths()[0] > 0
        assert to_rgba(points.get_facecolor()[0]) != (0, 0, 0, 1)


def _trial_bag(directory: Path, time_scale: float) -> float:
    """One FRI trial recorded at ``time_scale``: receive times run at that rate, the bridge's
    wrench stamps and the result's duration in the robot's time. Returns the duration."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from pegimp_msgs.msg import TrialCommand, TrialResult
    from pegimp_ros.bag import BagWriter

    duration = 22.0
    start = 1_700_000_000 * 10**9
    with BagWriter(directory) as bag:
        for topic, kind in (("/pegimp/trial_command", "pegimp_msgs/msg/TrialCommand"),
                            ("/pegimp/trial_result", "pegimp_msgs/msg/TrialResult"),
                            ("/pegimp/wrench", "geometry_msgs/msg/WrenchStamped"),
                            ("/pegimp/fri/external_torque", "sensor_msgs/msg/JointState"),
                            ("/pegimp/joint_states", "sensor_msgs/msg/JointState")):
            bag.add_topic(topic, kind)
        command = TrialCommand()
        command.trial_id, command.attempt = 1, 1
        bag.write("/pegimp/trial_command", serialize_message(command), start)
        robot_start = start + 5_000_000  # the bridge starts the trial 5 ms later
        for step in range(221):  # every 0.1 s of robot time, received scaled
            t = step * 0.1
            at = robot_start + int(t * time_scale * 1e9) + 2_000_000
            wrench = WrenchStamped()
            stamp = robot_start + int(t * 1e9)
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = divmod(stamp, 10**9)
            wrench.wrench.force.z = t
            bag.write("/pegimp/wrench", serialize_message(wrench), at)
            torque = JointState()  # filled as fri_monitor fills it
            torque.name = [f"A{joint}" for joint in range(1, 8)]
            torque.position = torque.velocity = [0.0] * 7
            torque.effort = [t] * 7
            for topic in ("/pegimp/fri/external_torque", "/pegimp/joint_states"):
                bag.write(topic, serialize_message(torque), at + 1_000_000)
        result = TrialResult()
        result.trial_id, result.attempt = 1, 1
        result.outcome = TrialResult.FAILURE
        result.duration_s = duration
        stamp = robot_start + int(duration * 1e9)
        result.header.stamp.sec, result.header.stamp.nanosec = divmod(stamp, 10**9)
        bag.write("/pegimp/trial_result", serialize_message(result),
                  robot_start + int(duration * time_scale * 1e9) + 10_000_000)
    return duration


def test_fri_trial_plot_reads_robot_time(tmp_path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from pegimp_ros.analysis.trial_plot import draw_trial, load_trial

    duration = _trial_bag(tmp_path / "bag", time_scale=0.1)
    streams = load_trial([tmp_path / "bag"], 1)
    figure = draw_trial(streams)
    FigureCanvasAgg(figure).draw()
    assert figure._suptitle.get_text() == "trial 1: FAILURE, 22.0 s on the robot"
    renderer = figure.canvas.get_renderer()
    for axes in figure.axes:
        xs = np.concatenate([line.get_xdata() for line in axes.get_lines()])
        assert xs.min() == pytest.approx(0.0, abs=0.2)
        assert xs.max() == pytest.approx(duration, abs=0.2)  # not 2.2 s of wall time
        # each sample where the robot had it: the trace's value is its trial time
        line = axes.get_lines()[0] if axes is not figure.axes[2] else axes.get_lines()[2]
        assert line.get_ydata() == pytest.approx(line.get_xdata(), abs=0.05)
        legend = axes.get_legend().get_window_extent(renderer)
        assert not _overlap(legend, axes.get_window_extent(renderer))
        assert figure.get_window_extent(renderer).contains(legend.x1, legend.y0)
    assert figure.axes[2].get_xlabel() == "trial time on the robot (s)"
