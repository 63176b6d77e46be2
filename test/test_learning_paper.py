"""The authors' network: their weights reproduce plain matrix products; bounds are enforced."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from pegimp_ros.learning.paper_net import PaperNetwork, load_authors_weights, normalise, train_paper  # noqa: E402

EXAMPLE = np.array([[600, 600, 800, 5, 120, 120, 0.7, 0.7]], dtype=np.float64)


@pytest.fixture(scope="module")
def authors_weights(paper_data_dir: Path) -> Path:
    path = paper_data_dir / "authors_model_no_cv1.pth"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


def _numpy_forward(state: dict, x: np.ndarray) -> np.ndarray:
    low = np.array([50, 50, 50, 5, 5, 5, 0.1, 0.1])
    high = np.array([1000, 1000, 1000, 200, 200, 200, 1.0, 1.0])
    w = {k: v.numpy().astype(np.float64) for k, v in state.items()}
    h = (x - low) / (high - low)
    h = np.maximum(h @ w["layer_1.weight"].T + w["layer_1.bias"], 0)
    h = np.maximum(h @ w["layer_2.weight"].T + w["layer_2.bias"], 0)
    z = h @ w["layer_out.weight"].T + w["layer_out.bias"]
    return 1.0 / (1.0 + np.exp(-z[:, 0]))


def test_authors_weights_match_numpy(authors_weights: Path) -> None:
    network = load_authors_weights(authors_weights)
    state = torch.load(authors_weights, weights_only=True)
    assert sorted(state) == sorted(network.state_dict())
    rng = np.random.default_rng(3)
    batch = np.vstack([EXAMPLE, rng.uniform([50] * 3 + [5] * 3 + [0.1] * 2,
                                            [1000] * 3 + [200] * 3 + [1.0] * 2, (500, 8))])
    expected = _numpy_forward(state, batch)
    got = network.predict(batch)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    assert 0.0 < got[0] < 1.0
    # The network is not constant: a batch this wide spans both decisions or at least varies.
    assert np.ptp(got) > 0.1


def test_inputs_outside_bounds_raise() -> None:
    network = PaperNetwork()
    bad = EXAMPLE.copy()
    bad[0, 3] = 4.0
    with pytest.raises(ValueError, match="k_a"):
        network.predict(bad)
    with pytest.raises(ValueError):
        normalise(np.array([[np.nan] * 8]))
    # Damping 1.0 is inside the authors' bounds (though not renderable).
    edge = EXAMPLE.copy()
    edge[0, 6] = 1.0
    assert normalise(edge)[0, 6] == pytest.approx(1.0)


def test_bad_state_dict_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "other.pth"
    torch.save({"layer_1.weight": torch.zeros(3, 3)}, path)
    with pytest.raises(ValueError, match="keys"):
        load_authors_weights(path)
    corrupt = tmp_path / "corrupt.pth"
    corrupt.write_bytes(b"not a torch file")
    with pytest.raises(ValueError):
        load_authors_weights(corrupt)


def test_recipe_is_deterministic_and_learns() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform([50] * 3 + [5] * 3 + [0.1] * 2, [1000] * 3 + [200] * 3 + [0.9] * 2, (400, 8))
    y = x[:, 2] > 500  # a threshold on k_z
    first = train_paper(x, y, epochs=300, seed=4, progress=False).predict(x)
    second = train_paper(x, y, epochs=300, seed=4, progress=False).predict(x)
    np.testing.assert_array_equal(first, second)
    assert ((first >= 0.5) == y).mean() > 0.8
