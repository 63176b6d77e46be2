"""Train a model from a data source and describe it in a card."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from pegimp_ros.core.impedance import PEGS, validate_peg
from pegimp_ros.core.paper_data import PaperTrials
from pegimp_ros.learning.artifact import base_card
from pegimp_ros.learning.datasets import load_trials, sha256_of
from pegimp_ros.learning.paper_net import PAPER_EPOCHS, PaperNetwork, train_paper
from pegimp_ros.learning.pegnet import PegNet, PegNetConfig, train_pegnet
from pegimp_ros.records import data_files

#: Threads used for training (the machines have two cores).
TRAINING_THREADS: Final = 2
MODEL_VERSION: Final = "1.0.0"


def describe_data(source: str | os.PathLike[str] | None, trials: PaperTrials) -> dict[str, Any]:
    """Provenance of a training set: files with sha256, rows and successes per peg."""
    files = [{"name": path.name, "sha256": sha256_of(path)} for path in data_files(source)]
    per_peg = {peg: {"rows": int((trials.peg == peg).sum()),
                     "successes": int(trials.success[trials.peg == peg].sum()),
                     "success_or_partial": int(trials.partial[trials.peg == peg].sum())}
               for peg in PEGS if (trials.peg == peg).any()}
    return {"files": files, "rows": len(trials), "per_peg": per_peg}


def parse_pegs(text: str) -> tuple[str, ...]:
    """``"square,hexagon"`` -> ``("square", "hexagon")``, each checked, no duplicates."""
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    if not names:
        raise ValueError("no peg named; give a comma-separated list, e.g. square,hexagon")
    for name in names:
        validate_peg(name)
    if len(set(names)) != len(names):
        raise ValueError(f"a peg is named twice in {text!r}")
    return names


def select_pegs(trials: PaperTrials, pegs: Sequence[str] | None) -> PaperTrials:
    """The rows of ``pegs`` only (all rows for ``None``).

    :raises ValueError: when a named peg has no rows in the data.
    """
    if pegs is None:
        return trials
    for peg in pegs:
        validate_peg(peg)
        if not (trials.peg == peg).any():
            present = sorted(set(trials.peg.tolist()))
            raise ValueError(f"peg {peg} has no rows in the training data (present: "
                             f"{', '.join(present) or 'none'})")
    return trials.select(np.isin(trials.peg, list(pegs)))


def fit(trials: PaperTrials, architecture: str, *, seed: int = 0, epochs: int | None = None,
        progress: bool = True) -> tuple[PaperNetwork | PegNet, dict[str, Any]]:
    """Train ``architecture`` ("paper" or "pegimp") on ``trials``; return network and summary."""
    torch.set_num_threads(TRAINING_THREADS)
    start = time.perf_counter()
    if architecture == "paper":
        n_epochs = PAPER_EPOCHS if epochs is None else epochs
        network: PaperNetwork | PegNet = train_paper(trials.x, trials.success, epochs=n_epochs,
                                                     seed=seed, progress=progress)
        summary: dict[str, Any] = {"recipe": "BCELoss, Adam lr=1e-4, full batch",
                                   "epochs_run": n_epochs}
    elif architecture == "pegimp":
        pegs = tuple(p for p in PEGS if (trials.peg == p).any())
        network, summary = train_pegnet(trials.x, trials.peg, trials.success, trials.partial,
                                        seed=seed, max_epochs=epochs, progress=progress,
                                        pegs=pegs)
        summary["config"] = PegNetConfig().__dict__
    else:
        raise ValueError(f"unknown architecture {architecture!r}; use paper or pegimp")
    summary["seconds"] = round(time.perf_counter() - start, 2)
    summary["threads"] = TRAINING_THREADS
    return network, summary


def train_from_source(source: str | os.PathLike[str] | None, architecture: str, *, seed: int = 0,
                      epochs: int | None = None, progress: bool = True, name: str | None = None,
                      command: str = "", pegs: Sequence[str] | None = None,
                      exclude_incomplete: bool = False,
                      ) -> tuple[PaperNetwork | PegNet, dict[str, Any]]:
    """Load data, train and build the model card (metrics are added by the caller).

    ``pegs`` restricts training to the rows of those pegs (e.g. all but a new peg, for a prior).
    ``exclude_incomplete`` leaves out trials with incomplete wrench data (counted in the
    card's ``training_data.excluded_incomplete``).

    :raises ValueError: for an unknown peg or a peg without rows in the data.
    """
    loaded = load_trials(source, exclude_incomplete=exclude_incomplete)
    trials = select_pegs(loaded, pegs)
    network, summary = fit(trials, architecture, seed=seed, epochs=epochs, progress=progress)
    known = (tuple(network.pegs) if isinstance(network, PegNet)
             else tuple(pegs) if pegs is not None else PEGS)
    card = base_card(architecture, name or f"pegimp-{architecture}", known, seed)
    card["version"] = MODEL_VERSION
    card["training_data"] = describe_data(source, trials)
    card["training_data"]["source"] = str(Path(source).name) if source is not None else "default"
    if pegs is not None:
        card["training_data"]["pegs"] = list(pegs)
    if exclude_incomplete:
        card["training_data"]["excluded_incomplete"] = loaded.excluded_incomplete
    card["training"] = summary
    if command:
        card["made_by"] = command
    card["training_success_rate"] = float(np.mean(trials.success))
    return network, card
