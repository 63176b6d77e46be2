"""``pegimp train --pegs``: a model of a subset of pegs, the prior of a new peg in one command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from pegimp_ros.adaptive.learner import draw_free_candidates, prior_probability
from pegimp_ros.cli.main import main
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.learning.service import FeasibilityModel


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    rng = np.random.default_rng(2)
    for stem, threshold in (("triangle", 850), ("square", 600), ("hex", 750)):
        x = draw_free_candidates(rng, 400)
        success = (x[:, 2] > threshold) & (x[:, 5] > 60)
        write_paper_file(tmp_path / f"parameters_{stem}.txt", x, success, success | (x[:, 2] > 400))
    return tmp_path


def test_train_on_a_subset_then_predict_a_new_peg_peg_agnostically(
        data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "prior"
    assert main(["train", "--data", str(data_dir), "--pegs", "square,hexagon", "--epochs", "3",
                 "--no-progress", "--out", str(out)]) == 0
    assert "800 rows" in capsys.readouterr().out
    model = FeasibilityModel.load(out)
    assert model.pegs == ("square", "hexagon")
    assert model.card["training_data"]["pegs"] == ["square", "hexagon"]
    assert set(model.card["training_data"]["per_peg"]) == {"square", "hexagon"}
    x = draw_free_candidates(np.random.default_rng(5), 200)
    with pytest.raises(ValueError, match="unknown peg"):
        model.predict("triangle", x)
    logits = [np.log(p / (1 - p)) for p in (model.predict("square", x),
                                               model.predict("hexagon", x))]
    expected = 1.0 / (1.0 + np.exp(-np.mean(logits, axis=0)))
    assert np.allclose(prior_probability(model, "triangle", x), expected, atol=1e-5)


@pytest.mark.parametrize("pegs, message", [
    ("cylinder", "peg cylinder has no rows in the training data"),
    ("square,star", "unknown peg 'star'"),
    ("square,square", "named twice"),
    (",", "no peg named"),
])
def test_bad_peg_lists_are_one_line_errors(data_dir: Path, tmp_path: Path, pegs: str,
                                           message: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "model"
    assert main(["train", "--data", str(data_dir), "--pegs", pegs, "--epochs", "1",
                 "--no-progress", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())
