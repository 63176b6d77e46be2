"""The authors' network (8-64-64-1, ReLU, sigmoid) and their training recipe, reproduced.

Input order is canonical (k_x k_y k_z k_a k_b k_c zeta_t zeta_r), min-max normalised with the
fixed bounds :data:`~pegimp_ros.core.impedance.NETWORK_BOUNDS`; an input outside the bounds
raises :class:`ValueError`, as in the authors' prompt. The peg is not an input.
"""

from __future__ import annotations

import os
import pickle
import sys
from typing import Final

import numpy as np
import torch
from torch import nn

from pegimp_ros.core.impedance import NETWORK_BOUNDS, PARAMETER_NAMES

#: The authors' state_dict keys and shapes.
STATE_SHAPES: Final = {
    "layer_1.weight": (64, 8), "layer_1.bias": (64,),
    "layer_2.weight": (64, 64), "layer_2.bias": (64,),
    "layer_out.weight": (1, 64), "layer_out.bias": (1,),
}
PAPER_EPOCHS: Final = 8192
PAPER_LEARNING_RATE: Final = 1e-4
_LOW: Final = np.asarray(NETWORK_BOUNDS[0])
_HIGH: Final = np.asarray(NETWORK_BOUNDS[1])


def normalise(x: np.ndarray) -> np.ndarray:
    """Min-max normalise rows of shape (n, 8) with the authors' bounds.

    :raises ValueError: if a value is non-finite or outside the bounds, naming the first one.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 8:
        raise ValueError(f"expected an array of shape (n, 8), got {x.shape}")
    bad = ~np.isfinite(x) | (x < _LOW) | (x > _HIGH)
    if bad.any():
        row, column = (int(i[0]) for i in np.nonzero(bad))
        raise ValueError(
            f"row {row}: {PARAMETER_NAMES[column]} = {x[row, column]:g} is outside the network "
            f"bounds [{_LOW[column]:g}, {_HIGH[column]:g}]")
    return (x - _LOW) / (_HIGH - _LOW)


class PaperNetwork(nn.Module):
    """``BinaryClassificationNN(input_size=8)`` of the authors: outputs a probability."""

    def __init__(self) -> None:
        super().__init__()
        self.layer_1 = nn.Linear(8, 64)
        self.layer_2 = nn.Linear(64, 64)
        self.layer_out = nn.Linear(64, 1)

    def logits(self, x_norm: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid output for normalised inputs, shape (n,)."""
        hidden = torch.relu(self.layer_2(torch.relu(self.layer_1(x_norm))))
        return self.layer_out(hidden).squeeze(-1)

    def forward(self, x_norm: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(x_norm))

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Success probability for raw parameter rows (n, 8).

        :raises ValueError: for inputs outside :data:`NETWORK_BOUNDS`.
        """
        inputs = torch.as_tensor(normalise(x), dtype=torch.float32)
        with torch.no_grad():
            return self(inputs).numpy().astype(np.float64)


def check_state_dict(state: dict[str, torch.Tensor]) -> None:
    """Check keys and shapes against the authors' network.

    :raises ValueError: naming the first mismatch.
    """
    if set(state) != set(STATE_SHAPES):
        raise ValueError(
            f"state_dict keys {sorted(state)} are not the authors' {sorted(STATE_SHAPES)}")
    for key, shape in STATE_SHAPES.items():
        if tuple(state[key].shape) != shape:
            raise ValueError(f"{key} has shape {tuple(state[key].shape)}, expected {shape}")


def load_authors_weights(path: str | os.PathLike[str]) -> PaperNetwork:
    """Load the authors' ``.pth`` state_dict (``weights_only=True``).

    :raises OSError: if the file cannot be read.
    :raises ValueError: if it is not the authors' network.
    """
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path} not found")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as error:
        raise ValueError(f"{path}: not a readable torch state_dict ({error})") from error
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state_dict, got {type(state).__name__}")
    check_state_dict(state)
    network = PaperNetwork()
    network.load_state_dict(state)
    network.eval()
    return network


def train_paper(x: np.ndarray, y: np.ndarray, *, epochs: int = PAPER_EPOCHS, seed: int = 0,
                progress: bool = True) -> PaperNetwork:
    """Train with the authors' recipe: BCELoss, Adam(lr=1e-4), full batch, ``epochs`` epochs.

    Unlike the original run, torch is seeded, so the result is deterministic for ``seed``.
    """
    from pegimp_ros.core.progress import progress_bar

    torch.manual_seed(seed)
    network = PaperNetwork()
    inputs = torch.as_tensor(normalise(x), dtype=torch.float32)
    targets = torch.as_tensor(np.asarray(y, dtype=np.float32))
    optimiser = torch.optim.Adam(network.parameters(), lr=PAPER_LEARNING_RATE)
    loss_function = nn.BCELoss()
    network.train()
    for _ in progress_bar(range(epochs), desc="paper recipe", unit="epoch", file=sys.stderr,
                          disable=not progress, leave=False):
        optimiser.zero_grad()
        loss = loss_function(network(inputs), targets)
        loss.backward()
        optimiser.step()
    network.eval()
    return network
