"""Predictor core: training quality, artifact round trip, determinism, suggestions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from pegimp_ros.core.impedance import ImpedanceError, renderable_bounds
from pegimp_ros.core.paper_data import read_paper_directory
from pegimp_ros.learning.artifact import (
    CARD_FILE,
    WEIGHTS_FILE,
    ModelError,
    ModelNotFoundError,
    save_model,
)
from pegimp_ros.learning.metrics import score
from pegimp_ros.learning.service import FeasibilityModel
from pegimp_ros.learning.training import fit, train_from_source


@pytest.fixture(scope="module")
def split(paper_data_dir: Path):
    from sklearn.model_selection import train_test_split

    trials = read_paper_directory(paper_data_dir)
    strata = np.char.add(trials.peg, trials.success.astype(str))
    train_rows, test_rows = train_test_split(np.arange(len(trials)), test_size=0.25,
                                             stratify=strata, random_state=7)
    return trials.select(train_rows), trials.select(test_rows)


@pytest.fixture(scope="module")
def small_model(split, tmp_path_factory) -> Path:
    train, _ = split
    network, _ = fit(train, "pegimp", seed=3, epochs=6, progress=False)
    from pegimp_ros.learning.artifact import base_card

    directory = tmp_path_factory.mktemp("model")
    save_model(directory, network, base_card("pegimp", "small", network.pegs, 3))
    return directory


def test_training_beats_trivial_baseline(split, small_model: Path) -> None:
    _, test = split
    model = FeasibilityModel.load(small_model)
    probability = np.empty(len(test))
    for peg in model.pegs:
        rows = test.peg == peg
        probability[rows] = model.predict(peg, test.x[rows])
    ours = score(probability, test.success)
    base_rate = float(test.success.mean())
    trivial = score(np.full(len(test), base_rate), test.success)
    assert ours["roc_auc"] > 0.95 > trivial["roc_auc"]
    assert ours["average_precision"] > 5 * trivial["average_precision"]
    assert ours["brier"] < trivial["brier"]


def test_artifact_round_trip_is_identical(small_model: Path, tmp_path: Path) -> None:
    model = FeasibilityModel.load(small_model)
    copy_dir = tmp_path / "copy"
    network = model._network
    save_model(copy_dir, network, model.card)
    again = FeasibilityModel.load(copy_dir)
    x = np.random.default_rng(0).uniform(*renderable_bounds(), size=(1000, 8))
    for peg in model.pegs:
        np.testing.assert_array_equal(model.predict(peg, x), again.predict(peg, x))
    assert again.model_id.startswith("small-")
    assert again.pegs == model.pegs


def test_training_is_deterministic(paper_data_dir: Path) -> None:
    trials = read_paper_directory(paper_data_dir, pegs=("square",))
    x = np.random.default_rng(1).uniform(*renderable_bounds(), size=(200, 8))
    outputs = []
    for _ in range(2):
        network, _ = fit(trials, "pegimp", seed=11, epochs=2, progress=False)
        outputs.append(network.predict("square", x))
    np.testing.assert_array_equal(outputs[0], outputs[1])


def test_paper_architecture_ignores_peg(tmp_path: Path, paper_data_dir: Path) -> None:
    network, card = train_from_source(paper_data_dir, "paper", epochs=3, progress=False)
    save_model(tmp_path / "paper", network, card)
    model = FeasibilityModel.load(tmp_path / "paper")
    x = np.random.default_rng(2).uniform(*renderable_bounds(), size=(50, 8))
    np.testing.assert_array_equal(model.predict("square", x), model.predict("triangle", x))
    with pytest.raises(ImpedanceError):
        model.predict("octagon", x)


def test_missing_and_corrupt_artifacts(tmp_path: Path, small_model: Path) -> None:
    with pytest.raises(ModelNotFoundError):
        FeasibilityModel.load(tmp_path / "nowhere")
    with pytest.raises(OSError):
        FeasibilityModel.load(tmp_path / "nowhere")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / CARD_FILE).write_text((small_model / CARD_FILE).read_text())
    (broken / WEIGHTS_FILE).write_bytes(b"\x00" * 64)
    with pytest.raises(ModelError):
        FeasibilityModel.load(broken)
    with pytest.raises(ValueError):
        FeasibilityModel.load(broken)


@pytest.fixture(scope="module")
def shipped() -> FeasibilityModel:
    return FeasibilityModel.load()


def test_shipped_model_predicts_and_checks_input(shipped: FeasibilityModel) -> None:
    assert set(shipped.pegs) == {"triangle", "square", "hexagon", "cylinder"}
    assert shipped.model_id.startswith("pegimp-feasibility-")
    x = np.random.default_rng(5).uniform(*renderable_bounds(), size=(100, 8))
    p = shipped.predict("square", x)
    assert p.shape == (100,) and np.all((p >= 0) & (p <= 1))
    with pytest.raises(ImpedanceError, match="peg"):
        shipped.predict("octagon", x)
    bad = x.copy()
    bad[3, 0] = 5000.0
    with pytest.raises(ImpedanceError):
        shipped.predict("square", bad)


def test_suggest_returns_diverse_sets_above_threshold(shipped: FeasibilityModel) -> None:
    low, high = renderable_bounds()
    result = shipped.suggest("square", count=8, min_probability=0.5, seed=4,
                             max_candidates=60_000)
    assert result.error == ""
    assert result.parameters.shape == (8, 8)
    assert np.all(result.probability >= 0.5)
    assert np.all((result.parameters >= low) & (result.parameters <= high))
    np.testing.assert_allclose(shipped.predict("square", result.parameters), result.probability,
                               rtol=1e-5)
    normalised = (result.parameters - low) / (high - low)
    distances = np.linalg.norm(normalised[:, None] - normalised[None], axis=-1)
    assert distances[np.triu_indices(8, 1)].min() > 0.05
    again = shipped.suggest("square", count=8, min_probability=0.5, seed=4, max_candidates=60_000)
    np.testing.assert_array_equal(result.parameters, again.parameters)


def test_suggest_reports_impossible_request(shipped: FeasibilityModel) -> None:
    result = shipped.suggest("triangle", count=5, min_probability=1.0, seed=0,
                             max_candidates=5_000)
    assert result.error and "5000" in result.error
    assert len(result.parameters) < 5
    assert result.candidates == 5_000
    with pytest.raises(ImpedanceError):
        shipped.suggest("octagon", count=1, min_probability=0.5, seed=0)
    with pytest.raises(ValueError):
        shipped.suggest("square", count=0, min_probability=0.5, seed=0)


def test_fast_path_equals_ensemble_mean_and_survives_reload(split, small_model: Path) -> None:
    import torch

    from pegimp_ros.learning.artifact import load_model

    network, card, _ = load_model(small_model)
    assert network.categories and card["ensemble"]["category_features"]
    _, test = split
    x = torch.as_tensor(test.x[test.peg == "hexagon"], dtype=torch.float32)
    index = network.peg_index("hexagon")
    with torch.no_grad():
        fast = network.peg_logits(x, index)
        members = network.member_logits(x, torch.full((len(x),), index))[:, :, 0].mean(0)
        reference = network.platt[0] * members + network.platt[1]
        assert torch.allclose(fast, reference, atol=1e-4)
        # New weights must not be served from the folded cache of the old ones.
        state = {k: v.clone() for k, v in network.state_dict().items()}
        state["platt"] = torch.tensor([1.0, 5.0])
        network.load_state_dict(state)
        shifted = network.peg_logits(x, index)
    assert torch.allclose(shifted, members + 5.0, atol=1e-4)
