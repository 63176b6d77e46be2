"""Model artifacts: a directory with ``model.safetensors`` (weights) and ``card.yaml``.

The card records the architecture, input order, bounds, pegs, the training data (file names,
sha256, row counts), metrics, seed, version and the command that made the model. The authors'
``.pth`` state_dict is accepted too (loaded with ``weights_only=True``).
"""

from __future__ import annotations

import datetime
import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
import yaml

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import NETWORK_BOUNDS, PARAMETER_NAMES, PEGS, RENDERABLE_LIMITS
from pegimp_ros.learning.paper_net import PaperNetwork, check_state_dict, load_authors_weights
from pegimp_ros.learning.pegnet import PegNet

WEIGHTS_FILE: Final = "model.safetensors"
CARD_FILE: Final = "card.yaml"
FORMAT_VERSION: Final = 1
ARCHITECTURES: Final = ("paper", "pegimp")
#: The model shipped with the package, made by scripts/train_shipped_model.
SHIPPED_MODEL_DIR: Final = Path(__file__).resolve().parent.parent / "models" / "pegimp_feasibility"


class ModelError(PegimpError, ValueError):
    """A model artifact that is corrupt, inconsistent or of an unknown kind."""


class ModelNotFoundError(ModelError, FileNotFoundError):
    """A model path that does not exist or lacks the artifact files."""


def content_hash(path: str | os.PathLike[str]) -> str:
    """Short (12 hex digit) sha256 of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def base_card(architecture: str, name: str, pegs: tuple[str, ...], seed: int) -> dict[str, Any]:
    """The fields every card carries."""
    if architecture == "paper":
        bounds = {"kind": "network min-max normalisation (inputs outside raise ValueError)",
                  "low": list(NETWORK_BOUNDS[0]), "high": list(NETWORK_BOUNDS[1])}
    else:
        bounds = {"kind": "renderable limits",
                  "low": [RENDERABLE_LIMITS[n].low for n in PARAMETER_NAMES],
                  "high": [RENDERABLE_LIMITS[n].high for n in PARAMETER_NAMES]}
    return {
        "format_version": FORMAT_VERSION,
        "name": name,
        "architecture": architecture,
        "input_order": list(PARAMETER_NAMES),
        "bounds": bounds,
        "pegs": list(pegs),
        "peg_input": architecture != "paper",
        "output": "probability of success (final TCP z below -200 mm)",
        "seed": seed,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "torch_version": str(torch.__version__),
    }


def save_model(directory: str | os.PathLike[str], network: PaperNetwork | PegNet,
               card: dict[str, Any]) -> Path:
    """Write weights and card into ``directory`` (created if needed); return the directory."""
    from safetensors.torch import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().cpu() for k, v in network.state_dict().items()}
    save_file(state, str(directory / WEIGHTS_FILE), metadata={"architecture": card["architecture"]})
    card = dict(card)
    if isinstance(network, PegNet):
        card["ensemble"] = {"members": network.members, "hidden": int(network.w_2.shape[-1]),
                            "category_features": network.categories,
                            "category_pairs": [list(pair) for pair in network.pairs]}
    card["weights_sha256"] = hashlib.sha256((directory / WEIGHTS_FILE).read_bytes()).hexdigest()
    with open(directory / CARD_FILE, "w", encoding="utf-8") as handle:
        yaml.safe_dump(_plain(card), handle, sort_keys=False, width=100)
    return directory


def _plain(value: Any) -> Any:
    """Turn numpy scalars and tuples into YAML-safe Python values."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, str):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _resolve(path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    if path.is_file() and path.name in (WEIGHTS_FILE, CARD_FILE):
        path = path.parent
    if not path.exists():
        raise ModelNotFoundError(f"model {path} does not exist")
    return path


def _authors_card(path: Path) -> dict[str, Any]:
    """The card of the authors' ``.pth``: their network, trained on all four pegs."""
    if path.suffix not in (".pth", ".pt"):
        raise ModelError(f"{path}: expected a model directory or an authors' .pth file")
    card = base_card("paper", f"authors-{path.stem}", PEGS, seed=-1)
    card["training_data"] = "the authors' run (see published_experiment.md section 6)"
    return card


def _directory_card(path: Path) -> dict[str, Any]:
    """A model directory's ``card.yaml``, checked for a known architecture."""
    card_path = path / CARD_FILE
    if not card_path.is_file():
        raise ModelNotFoundError(f"model {path}: {CARD_FILE} missing")
    try:
        card = yaml.safe_load(card_path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise ModelError(f"{card_path}: not valid YAML ({error})") from error
    if not isinstance(card, dict) or card.get("architecture") not in ARCHITECTURES:
        raise ModelError(f"{card_path}: no known 'architecture' (one of {ARCHITECTURES})")
    return card


def read_card(path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The card of a model directory (or of the authors' ``.pth``), without the weights.

    :raises ModelNotFoundError: if the path or its card is missing.
    :raises ModelError: if the card is not valid YAML or names no known architecture.
    """
    path = _resolve(SHIPPED_MODEL_DIR if path is None else path)
    return _authors_card(path) if path.is_file() else _directory_card(path)


def trained_pegs(card: Mapping[str, Any]) -> tuple[str, ...] | None:
    """The pegs whose data the card says the model was trained on, in :data:`PEGS` order.

    Every field of the card that names pegs counts: ``pegs`` (the pegs the model knows),
    ``training_data.pegs`` (``pegimp train --pegs``) and ``training_data.per_peg`` (the rows of
    each peg). ``None`` when the card has none of them: it does not say.
    """
    named: set[str] = set()
    said = False
    training = card.get("training_data")
    training = training if isinstance(training, Mapping) else {}
    for value in (card.get("pegs"), training.get("pegs"), training.get("per_peg")):
        if isinstance(value, (list, tuple, Mapping)):
            said = True
            named.update(str(peg) for peg in value)
    if not said:
        return None
    return tuple(peg for peg in PEGS if peg in named) + tuple(sorted(named - set(PEGS)))


def load_model(path: str | os.PathLike[str] | None = None
               ) -> tuple[PaperNetwork | PegNet, dict[str, Any], str]:
    """Load a model directory (or the authors' ``.pth``): network, card and content hash.

    :raises ModelNotFoundError: if the path or its files are missing.
    :raises ModelError: if the artifact is corrupt or inconsistent.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = _resolve(SHIPPED_MODEL_DIR if path is None else path)
    if path.is_file():
        card = _authors_card(path)
        try:
            authors_network = load_authors_weights(path)
        except ValueError as error:
            raise ModelError(str(error)) from error
        return authors_network, card, content_hash(path)
    weights = path / WEIGHTS_FILE
    if not weights.is_file():
        raise ModelNotFoundError(f"model {path}: {weights.name} missing")
    card = _directory_card(path)
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as error:
        raise ModelError(f"{weights}: not a readable safetensors file ({error})") from error
    try:
        if card["architecture"] == "paper":
            check_state_dict(state)
            network: PaperNetwork | PegNet = PaperNetwork()
        else:
            pegs = tuple(card["pegs"])
            ensemble = card["ensemble"]
            pairs = tuple((int(i), int(j)) for i, j in ensemble.get("category_pairs", ()))
            network = PegNet(pegs, members=int(ensemble["members"]),
                             hidden=int(ensemble["hidden"]), knots=state["knots"].numpy(),
                             categories=bool(ensemble.get("category_features", False)),
                             pairs=pairs)
        network.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ModelError(f"model {path}: weights do not match the card ({error})") from error
    network.eval()
    return network, card, content_hash(weights)
