"""``pegimp analyze`` on small synthetic campaigns: options, errors, predicted section."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.analysis.predicted import PredictorUnavailable, predicted_successes
from pegimp_ros.analysis.report import AnalysisOptions, run_analysis
from pegimp_ros.cli.main import main
from pegimp_ros.core.impedance import PARAMETER_NAMES, renderable_bounds
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.records import read_bag, read_campaign, read_table


def _synthetic(rows: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer stiffness, 0.1-step damping; success more likely with high k_z and k_c."""
    rng = np.random.default_rng(seed)
    low, high = renderable_bounds()
    x = rng.uniform(low, high, size=(rows, 8))
    x[:, :6] = np.round(x[:, :6])
    x[:, 6:] = np.round(x[:, 6:], 1)
    score = (x[:, 2] - 50) / 950 + (x[:, 5] - 5) / 195
    success = rng.uniform(size=rows) < 0.3 * score
    partial = success | (rng.uniform(size=rows) < 0.3)
    return x, success, partial


@pytest.fixture
def txt_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "txt"
    folder.mkdir()
    for seed, stem in enumerate(("triangle", "cylinder")):
        write_paper_file(folder / f"parameters_{stem}.txt", *_synthetic(600, seed))
    return folder


class ThresholdModel:
    """Predicts success exactly when k_z > 700 N/m and k_c > 80 Nm/rad."""

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
        return ((x[:, 2] > 700) & (x[:, 5] > 80)).astype(float)


def test_subset_of_pegs_and_bins_option(txt_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["analyze", str(txt_dir), "--out", str(out), "--bins", "5", "--seed", "3",
                 "--repetitions", "50", "--no-progress"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["pegs"] == ["triangle", "cylinder"]
    assert set(results["success_rate"]) == {"triangle", "cylinder", "all"}
    assert results["settings"]["bins"] == 5 and results["settings"]["seed"] == 3
    for peg in ("triangle", "cylinder", "all"):
        assert len(results["histogram_fits"][peg]["k_z"]["edges"]) == 6
    assert (out / "histograms_cylinder.png").is_file()
    assert not (out / "histograms_square.png").exists()
    assert "Not computed" in (out / "report.md").read_text()


def test_seed_changes_random_parts_only(txt_dir: Path, tmp_path: Path) -> None:
    table = read_table(txt_dir)
    options = dict(repetitions=30, progress=False, draw_figures=False)
    first = run_analysis(table, tmp_path / "a", AnalysisOptions(seed=1, **options))
    second = run_analysis(table, tmp_path / "b", AnalysisOptions(seed=2, **options))
    assert first["histogram_fits"] == second["histogram_fits"]
    assert first["pca"] == second["pca"]
    assert (first["random_subset"]["all"]["random_slopes"]
            != second["random_subset"]["all"]["random_slopes"])


def test_progress_lines_go_to_stderr(txt_dir: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(txt_dir), "--out", str(tmp_path / "o"), "--repetitions",
                 "20", "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "analyze [4/7] k-means" in captured.err
    assert not list((tmp_path / "o").glob("*.png"))
    assert "report:" in captured.out and "analyze [" not in captured.out


@pytest.mark.parametrize("setup, message", [
    ("missing", "does not exist"),
    ("empty", "neither"),
    ("columns", "missing columns"),
    ("outcome", "outcome 'MAYBE'"),
    ("peg", "unknown peg"),
])
def test_bad_inputs_are_user_errors(setup: str, message: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "input"
    if setup != "missing":
        target.mkdir()
    header = ["trial_id", "peg", *PARAMETER_NAMES, "outcome"]
    row = ["1", "square", *(["100"] * 6), "0.5", "0.5", "SUCCESS"]
    if setup == "columns":
        (target / "results.csv").write_text("trial_id,peg,k_x\n1,square,100\n")
    elif setup in ("outcome", "peg"):
        if setup == "outcome":
            row[-1] = "MAYBE"
        else:
            row[1] = "octagon"
        with open(target / "results.csv", "w", newline="") as handle:
            csv.writer(handle).writerows([header, row])
    assert main(["analyze", str(target), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error


def test_predicted_distribution_of_a_known_model(txt_dir: Path, tmp_path: Path) -> None:
    table = read_table(txt_dir)
    options = AnalysisOptions(repetitions=20, predicted_samples=2000, progress=False)
    results = run_analysis(table, tmp_path / "out", options,
                           predictor_factory=lambda path: ThresholdModel())
    predicted = results["predicted"]
    assert predicted["enabled"] and predicted["target"] == 2000
    # P(k_z > 700) * P(k_c > 80) under uniform draws = (300/950) * (120/195) = 0.1943.
    for peg in ("triangle", "cylinder"):
        summary = predicted["pegs"][peg]
        assert summary["successes"] == 2000 and summary["reached_target"]
        assert summary["rate"] == pytest.approx(0.1943, abs=0.012)
        k_z = summary["histograms"]["k_z"]
        below = [c for c, e in zip(k_z["counts"], k_z["edges"][1:]) if e <= 700]
        assert sum(below) == 0 and sum(k_z["counts"]) == 2000
        assert (tmp_path / "out" / f"predicted_{peg}.png").is_file()
    assert "Predicted-success" in (tmp_path / "out" / "report.md").read_text()


def test_predicted_sampling_stops_at_max_draws() -> None:
    summary = predicted_successes(ThresholdModel(), ["square"], target=10_000,
                                  rng=np.random.default_rng(0), max_draws=5_000, batch=1_000)
    assert summary["square"]["draws"] == 5_000
    assert not summary["square"]["reached_target"]
    # The same five batches of draws, counted here: every predicted success is kept.
    rng = np.random.default_rng(0)
    low, high = renderable_bounds()
    x = np.concatenate([rng.uniform(low, high, size=(1_000, 8)) for _ in range(5)])
    expected = int(ThresholdModel().predict("square", x).sum())
    assert 800 < expected < 1200  # P = 0.1943 of 5000 draws
    assert summary["square"]["successes"] == expected
    assert summary["square"]["rate"] == expected / 5_000


def test_predicted_section_reports_an_unavailable_model(txt_dir: Path, tmp_path: Path) -> None:
    def unavailable(path: str | None) -> ThresholdModel:
        raise PredictorUnavailable("the learning package is not available (test)")

    results = run_analysis(read_table(txt_dir), tmp_path / "out",
                           AnalysisOptions(repetitions=20, model="missing.pt", progress=False,
                                           draw_figures=False),
                           predictor_factory=unavailable)
    assert results["predicted"]["enabled"] is False
    assert results["settings"]["predicted_target"] == 1000
    assert "learning package is not available" in (tmp_path / "out" / "report.md").read_text()


def test_predicted_section_with_the_shipped_model(txt_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("torch", reason="the learning extras (torch) are not installed")
    out = tmp_path / "out"
    assert main(["analyze", str(txt_dir), "--out", str(out), "--repetitions", "20",
                 "--predicted-samples", "5", "--predicted-max-draws", "20000",
                 "--no-progress", "--no-figures"]) == 0
    predicted = json.loads((out / "results.json").read_text())["predicted"]
    assert predicted["enabled"] is True, predicted.get("reason")
    assert predicted["model"] == "shipped" and predicted["target"] == 5
    assert set(predicted["pegs"]) == {"triangle", "cylinder"}
    for summary in predicted["pegs"].values():
        assert summary["successes"] == 5 and summary["reached_target"]
        assert 5 <= summary["draws"] <= 20000
    assert "Model: shipped" in (out / "report.md").read_text()


def test_predicted_section_off_by_default(txt_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["analyze", str(txt_dir), "--out", str(out), "--repetitions", "20",
                 "--no-progress", "--no-figures"]) == 0
    predicted = json.loads((out / "results.json").read_text())["predicted"]
    assert predicted["enabled"] is False and "off" in predicted["reason"]


def test_campaign_csv_with_a_torn_last_row(tmp_path: Path) -> None:
    header = "trial_id,peg," + ",".join(PARAMETER_NAMES) + ",outcome\n"
    row = "{},square,100.0,200.0,800.0,50.0,90.0,150.0,0.5,0.2,{}\n"
    text = header + row.format(0, "SUCCESS") + row.format(1, "FAILURE") + "2,square,100.0,2"
    (tmp_path / "results.csv").write_text(text)
    table = read_campaign(tmp_path)
    assert table.outcome.tolist() == [1, 3]
    assert table.x[0].tolist() == [100.0, 200.0, 800.0, 50.0, 90.0, 150.0, 0.5, 0.2]


def test_bags_left_by_a_killed_recording(txt_dir: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """No metadata.yaml: analysed from the MCAP files; a torn file: the recover command that
    works, and after it the full analysis."""
    import shutil

    bag = tmp_path / "bag"
    assert main(["bag", "import-paper", str(txt_dir), "--out", str(bag)]) == 0
    assert main(["analyze", str(bag), "--out", str(tmp_path / "whole"), "--repetitions", "20",
                 "--no-progress", "--no-figures"]) == 0
    expected = json.loads((tmp_path / "whole" / "results.json").read_text())["success_rate"]
    killed = tmp_path / "killed"
    shutil.copytree(bag, killed)
    (killed / "metadata.yaml").unlink()
    capsys.readouterr()
    assert main(["analyze", str(killed), "--out", str(tmp_path / "a"), "--repetitions", "20",
                 "--no-progress", "--no-figures"]) == 0
    assert json.loads((tmp_path / "a" / "results.json").read_text())["success_rate"] == expected
    assert main(["bag", "info", str(killed)]) == 0
    assert f"metadata.yaml:     no (ros2 bag needs it; `pegimp bag recover {killed}` writes it)" \
        in capsys.readouterr().out

    mcap = next(killed.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-100])  # the summary and end magic never written
    capsys.readouterr()
    for argv in (["analyze", str(killed), "--out", str(tmp_path / "b")],
                 ["analyze", str(mcap), "--out", str(tmp_path / "b")],
                 ["bag", "info", str(mcap)],
                 ["bag", "info", str(killed)],
                 ["bag", "recover", str(mcap)]):
        assert main(argv) == 2, argv
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and "Traceback" not in error, (argv, error)
        hint = error.split("`")[1]
        assert hint == f"pegimp bag recover {killed}", (argv, error)
        prefix = "pegimp bag " + argv[1] if argv[0] == "bag" else "pegimp analyze"
        assert error.startswith(f"{prefix}: error: "), error
    assert not (tmp_path / "b" / "results.json").exists()
    assert main(hint.split()[1:]) == 0
    assert main(["analyze", str(killed), "--out", str(tmp_path / "c"), "--repetitions", "20",
                 "--no-progress", "--no-figures"]) == 0
    assert json.loads((tmp_path / "c" / "results.json").read_text())["success_rate"] == expected

    # metadata.yaml present, a file torn all the same: the same repair is named.
    torn = tmp_path / "torn"
    shutil.copytree(bag, torn)
    mcap = next(torn.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-100])
    capsys.readouterr()
    assert main(["analyze", str(torn), "--out", str(tmp_path / "d")]) == 2
    assert f"`pegimp bag recover {torn}`" in capsys.readouterr().err


def test_summary_line_counts_in_words(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = "trial_id,peg," + ",".join(PARAMETER_NAMES) + ",outcome\n"
    row = "{},square,{}.0,200.0,800.0,50.0,90.0,150.0,0.5,0.2,{}\n"
    outcomes = ["SUCCESS", "PARTIAL", "PARTIAL", "FAILURE", "FAILURE", "FAILURE", "ABORTED"]
    (tmp_path / "results.csv").write_text(
        header + "".join(row.format(i, 100 + i, o) for i, o in enumerate(outcomes)))
    capsys.readouterr()
    assert main(["analyze", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress",
                 "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("analysed 6 trials (1 success, 2 partials, 3 failures) from campaign")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| square | 6 | 1 | 2 | 3 | 16.67% | 50.00% | 1 | 0 |" in report


def test_bad_options_name_the_option(txt_dir: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    for option in ("--bins", "--repetitions"):
        with pytest.raises(SystemExit) as exit_info:
            main(["analyze", str(txt_dir), "--out", str(tmp_path / "o"), option, "1"])
        assert exit_info.value.code == 2
        assert f"argument {option}: must be at least 2, got 1" in capsys.readouterr().err
    a_file = tmp_path / "taken"
    a_file.write_text("")
    assert main(["analyze", str(txt_dir), "--out", str(a_file), "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"--out {a_file} is a file" in error


def test_unloadable_model_is_reported_on_stderr(txt_dir: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(txt_dir), "--out", str(tmp_path / "o"), "--repetitions", "20",
                 "--model", str(tmp_path / "no_model"), "--no-progress", "--no-figures"]) == 0
    error = capsys.readouterr().err
    assert "warning: predicted-success section not computed" in error
    assert "no_model" in error
    assert main(["analyze", str(txt_dir), "--out", str(tmp_path / "p"), "--repetitions", "20",
                 "--no-progress", "--no-figures"]) == 0
    assert "warning" not in capsys.readouterr().err  # the section is off, as asked


def test_a_trial_that_ran_again_counts_once_in_a_bag(tmp_path: Path) -> None:
    """Two final results of one (campaign, trial) in a bag: the last one counts, as in the
    ledger; an aborted attempt is counted apart and another campaign's trial 1 stays."""
    from rclpy.serialization import serialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag import BagWriter

    def result(campaign: str, trial_id: int, outcome: int) -> bytes:
        msg = TrialResult()
        msg.campaign_id, msg.trial_id, msg.peg, msg.outcome = campaign, trial_id, "square", outcome
        for name, value in zip(("k_x", "k_y", "k_z", "k_a", "k_b", "k_c", "zeta_t", "zeta_r"),
                               (500, 500, 500, 50, 50, 50, 0.5, 0.5)):
            setattr(msg.parameters, name, float(value))
        return serialize_message(msg)

    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/pegimp/trial_result", "pegimp_msgs/msg/TrialResult")
        for stamp, (campaign, trial_id, outcome) in enumerate([
                ("c", 1, TrialResult.ABORTED), ("c", 1, TrialResult.SUCCESS),
                ("c", 2, TrialResult.FAILURE), ("c", 1, TrialResult.FAILURE),
                ("d", 1, TrialResult.PARTIAL)], start=1):
            bag.write("/pegimp/trial_result", result(campaign, trial_id, outcome), stamp)
    table = read_bag(tmp_path / "bag")
    assert len(table.success) == 3  # c/1 (last: FAILURE), c/2, d/1
    assert int(table.success.sum()) == 0 and int(table.partial.sum()) == 1
    assert table.excluded["square"]["aborted"] == 1
