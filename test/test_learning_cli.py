"""``pegimp predict`` / ``train`` / ``evaluate`` through the real command-line entry point."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from pegimp_ros.cli.main import main
from pegimp_ros.core.impedance import renderable_bounds
from pegimp_ros.core.paper_data import read_paper_directory, write_paper_file
from pegimp_ros.learning.service import FeasibilityModel


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_predict_csv_keeps_order_and_flags_bad_rows(tmp_path: Path) -> None:
    rng = np.random.default_rng(9)
    x = np.round(rng.uniform(*renderable_bounds(), size=(40, 8)), 2)
    pegs = [("square", "cylinder", "triangle", "hexagon")[i % 4] for i in range(40)]
    source = tmp_path / "sets.csv"
    with open(source, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["id", "k_x", "k_y", "k_z", "k_A", "k_B", "k_C", "damp_t", "damp_r",
                         "peg"])
        for i, (row, peg) in enumerate(zip(x, pegs)):
            cells = [f"{v:g}" for v in row]
            if i == 5:
                cells[2] = "5000"  # outside the renderable limits
            if i == 11:
                cells[7] = "abc"
            writer.writerow([f"r{i}", *cells, "octagon" if i == 17 else peg])
    out = tmp_path / "out.csv"
    assert main(["predict", "--input", str(source), "--output", str(out)]) == 0
    rows = _read_csv(out)
    assert [r["id"] for r in rows] == [f"r{i}" for i in range(40)]
    bad = {5, 11, 17}
    for i, row in enumerate(rows):
        assert (row["probability"] == "") == (i in bad)
        assert (row["error"] != "") == (i in bad)
    assert "k_z" in rows[5]["error"] and "octagon" in rows[17]["error"]
    model = FeasibilityModel.load()
    for i in (0, 1, 2, 3, 30):
        expected = model.predict(pegs[i], x[i:i + 1])[0]
        assert float(rows[i]["probability"]) == pytest.approx(expected, rel=1e-5)


def test_predict_authors_file_takes_peg_from_name(tmp_path: Path, paper_data_dir: Path) -> None:
    trials = read_paper_directory(paper_data_dir, pegs=("hexagon",))
    path = tmp_path / "parameters_hex.txt"
    write_paper_file(path, trials.x[:25], trials.success[:25], trials.partial[:25])
    out = tmp_path / "hex.csv"
    assert main(["predict", "--input", str(path), "--output", str(out)]) == 0
    rows = _read_csv(out)
    assert len(rows) == 25
    assert [float(r["k_x"]) for r in rows] == trials.x[:25, 0].tolist()
    expected = FeasibilityModel.load().predict("hexagon", trials.x[:25])
    np.testing.assert_allclose([float(r["probability"]) for r in rows], expected, rtol=1e-5)


def test_predict_without_peg_is_a_user_error(tmp_path: Path, capsys) -> None:
    source = tmp_path / "nopeg.csv"
    source.write_text("k_x,k_y,k_z,k_a,k_b,k_c,zeta_t,zeta_r\n100,100,800,8,100,150,0.5,0.5\n")
    assert main(["predict", "--input", str(source), "--output", str(tmp_path / "o.csv")]) == 2
    assert "peg" in capsys.readouterr().err


def test_train_then_evaluate_model(tmp_path: Path, paper_data_dir: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    trials = read_paper_directory(paper_data_dir, pegs=("square",))
    rows = np.random.default_rng(4).permutation(len(trials))
    train_rows, held_rows = np.sort(rows[:3000]), np.sort(rows[3000:])
    folders = {}
    for name, chosen in (("train", train_rows), ("held", held_rows)):
        folders[name] = tmp_path / name
        folders[name].mkdir()
        write_paper_file(folders[name] / "parameters_square.txt", trials.x[chosen],
                         trials.success[chosen], trials.partial[chosen])
    model_dir = tmp_path / "model"
    assert main(["train", "--data", str(folders["train"]), "--arch", "pegimp", "--epochs", "10",
                 "--seed", "1", "--out", str(model_dir), "--no-progress"]) == 0
    card = (model_dir / "card.yaml").read_text()
    assert "sha256" in card and "parameters_square.txt" in card
    report_path = tmp_path / "report.json"
    capsys.readouterr()
    assert main(["evaluate", "--data", str(folders["held"]), "--model", str(model_dir),
                 "--out", str(report_path), "--no-progress"]) == 0
    assert "warning" not in capsys.readouterr().err
    report = json.loads(report_path.read_text())
    assert report["held_out"] is True and report["rows"] == len(held_rows)
    metrics = next(iter(report["methods"].values()))["out_of_fold"]
    assert metrics["square"]["roc_auc"] > 0.75  # held-out rows, ten epochs; a constant scores 0.5
    assert metrics["pooled"]["n"] == len(held_rows)

    # The training data, as its folder or the file itself: refused unless asked for.
    for data in (folders["train"], folders["train"] / "parameters_square.txt"):
        assert main(["evaluate", "--data", str(data), "--model", str(model_dir),
                     "--no-progress"]) == 2
        error = capsys.readouterr().err
        assert "trained on parameters_square.txt" in error and "--allow-training-data" in error
        assert error.count("\n") == 1
    assert main(["evaluate", "--data", str(folders["train"]), "--model", str(model_dir),
                 "--allow-training-data", "--out", str(report_path), "--no-progress"]) == 0
    assert "training scores" in capsys.readouterr().err
    assert json.loads(report_path.read_text())["held_out"] is False


def test_evaluate_shipped_model_on_its_training_data_is_refused(
        paper_data_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pegimp_ros.learning.artifact import SHIPPED_MODEL_DIR

    assert main(["evaluate", "--data", str(paper_data_dir), "--model",
                 str(SHIPPED_MODEL_DIR)]) == 2
    error = capsys.readouterr().err
    assert "trained on parameters_triangle.txt" in error and "Traceback" not in error


def test_bad_options_are_one_line_errors(tmp_path: Path, paper_data_dir: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "notes.txt").write_text("keep me")
    cases = [
        (["evaluate", "--methods", "paper,forest"], "unknown method forest; choose from"),
        (["evaluate", "--methods", ","], "no method given"),
        (["evaluate", "--paper-epochs", "0", "--methods", "paper"], "--paper-epochs must be"),
        (["train", "--out", str(taken), "--epochs", "1"], "not an empty directory"),
    ]
    for argv, message in cases:
        assert main(argv + ["--data", str(paper_data_dir), "--no-progress"]) == 2, argv
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1, (argv, error)
    assert (taken / "notes.txt").read_text() == "keep me" and len(list(taken.iterdir())) == 1
