"""The peg-aware feasibility network ("pegimp" architecture).

Design (see docs/learning.md):

* Inputs: each of the eight parameters through a piecewise-linear encoding (PLE) on fixed knots
  (each paper category bin split into two equal parts; damping evenly over its range), the peg
  one-hot, and the PLE features multiplied by the one-hot, so each peg gets its own first layer
  on top of a shared one. Category steps (the paper's small/medium/large bins) and the step
  products of k_x x k_y and k_z x k_c are extra inputs.
* Distillation: the success head also fits out-of-fold gradient-boosting probabilities of the
  training rows (the booster is used only while training). The booster is constrained to be
  non-decreasing in k_z, k_B and k_C, the stiffnesses whose success trend is positive on every
  peg in the published data.
* An ensemble of ``members`` small MLPs (two hidden ReLU layers) with two heads: success and
  partial success (an auxiliary target with 10x more positives). Member ``m`` trains on all rows
  but fold ``m`` of a peg-and-label stratified k-fold split and early-stops on fold ``m``.
* The ensemble logit is the mean of the members' success logits; a Platt scaling (``a*z + b``)
  fitted on the out-of-fold logits (every row is validation data of exactly one member) gives
  calibrated probabilities.

All members train together in one loop (batched matrix products), so the ensemble costs about as
much as one network.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import torch
from torch import nn

from pegimp_ros.core.impedance import (
    CATEGORY_BINS,
    PARAMETER_NAMES,
    PEGS,
    RENDERABLE_LIMITS,
    ImpedanceError,
)

SEGMENTS_PER_BIN: Final = 2
#: Parameters (canonical indices) in which the distillation teacher is non-decreasing.
TEACHER_INCREASING: Final = tuple(PARAMETER_NAMES.index(n) for n in ("k_z", "k_b", "k_c"))
#: Rows per chunk at inference (keeps the hidden activations in cache).
INFERENCE_CHUNK: Final = 4096


def default_knots(segments_per_bin: int = SEGMENTS_PER_BIN) -> np.ndarray:
    """PLE knots, shape (8, 3 * segments + 1): category bins split in equal parts; damping
    evenly."""
    rows = []
    for name in PARAMETER_NAMES:
        limits = RENDERABLE_LIMITS[name]
        if name.startswith("zeta"):
            rows.append(np.linspace(limits.low, limits.high, 3 * segments_per_bin + 1))
            continue
        bins = CATEGORY_BINS[name]
        # Bin boundaries at the midpoints between one bin's top and the next bin's bottom.
        cuts = [limits.low] + [(a.high + b.low) / 2 for a, b in zip(bins, bins[1:])] + [limits.high]
        knots = np.concatenate([np.linspace(lo, hi, segments_per_bin + 1)[:-1]
                                for lo, hi in zip(cuts, cuts[1:])] + [np.array([cuts[-1]])])
        rows.append(knots)
    return np.stack(rows)


def unknown_peg_message(peg: str, known: Sequence[str]) -> str:
    """The one-line error for a peg that a model was not trained on, naming the ones it was."""
    return f"unknown peg {peg!r}; this model knows {', '.join(known)}"


@dataclass(frozen=True)
class PegNetConfig:
    """Hyper-parameters of the peg-aware ensemble."""

    members: int = 5
    hidden: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 1e-3
    batch_size: int = 256
    max_epochs: int = 100
    patience: int = 12
    partial_weight: float = 0.5
    segments_per_bin: int = SEGMENTS_PER_BIN
    #: Weight of the distillation term: BCE against out-of-fold gradient-boosting probabilities.
    distill_weight: float = 0.5
    #: Add the paper's category one-hots and the category interactions of ``category_pairs``.
    category_features: bool = True
    category_pairs: tuple[tuple[int, int], ...] = ((0, 1), (2, 5))
    #: Parameters in which the distillation teacher is constrained to be non-decreasing.
    teacher_increasing: tuple[int, ...] = TEACHER_INCREASING


#: Parameter pairs whose category interactions are extra inputs (indices in canonical order).
CATEGORY_PAIRS: Final = ((0, 1), (2, 5))


def category_cuts() -> np.ndarray:
    """Category boundaries per parameter, shape (8, 2): midpoints between neighbouring bins."""
    return np.array([[(a.high + b.low) / 2 for a, b in zip(CATEGORY_BINS[n], CATEGORY_BINS[n][1:])]
                     for n in PARAMETER_NAMES])


def category_encoding(x: torch.Tensor, cuts: torch.Tensor,
                      pairs: tuple[tuple[int, int], ...] = CATEGORY_PAIRS) -> torch.Tensor:
    """Category steps and their pairwise products, shape (n, 16 + 4 * len(pairs)).

    Step ``(j, c)`` is 1 where parameter ``j`` lies at or above its ``c``-th category boundary.
    With a bias, the steps span the paper's per-parameter category one-hots and the products
    of a pair's steps span the one-hots of that pair's 3 x 3 category combinations.
    """
    above = (x.unsqueeze(-1) >= cuts).to(x.dtype)  # (n, 8, 2)
    parts = [above.flatten(1)]
    for i, j in pairs:
        parts.append((above[:, i, :, None] * above[:, j, None, :]).flatten(1))
    return torch.cat(parts, 1)


def category_width(pairs: tuple[tuple[int, int], ...]) -> int:
    """Number of category features for ``pairs``."""
    return 2 * len(PARAMETER_NAMES) + 4 * len(pairs)


class PegNet(nn.Module):
    """Ensemble of peg-aware MLPs over piecewise-linear encoded parameters."""

    # Buffers (registered in __init__): PLE knots (8, segments + 1), category boundaries (8, 2)
    # when ``categories``, and the Platt scaling (a, b).
    knots: torch.Tensor
    cuts: torch.Tensor
    platt: torch.Tensor

    def __init__(self, pegs: tuple[str, ...] = PEGS, members: int = 5, hidden: int = 32,
                 knots: np.ndarray | None = None, categories: bool = False,
                 pairs: tuple[tuple[int, int], ...] = CATEGORY_PAIRS) -> None:
        super().__init__()
        knots = default_knots() if knots is None else np.asarray(knots, dtype=np.float64)
        self.pegs = tuple(pegs)
        self.categories = bool(categories)
        self.pairs = tuple((int(i), int(j)) for i, j in pairs) if self.categories else ()
        if any(not (0 <= k < len(PARAMETER_NAMES)) for pair in self.pairs for k in pair):
            raise ValueError(f"category pairs must index the 8 parameters, got {self.pairs}")
        n_pegs = len(self.pegs)
        features = knots.shape[0] * (knots.shape[1] - 1)
        self.register_buffer("knots", torch.as_tensor(knots, dtype=torch.float32))
        if self.categories:
            self.register_buffer("cuts", torch.as_tensor(category_cuts(), dtype=torch.float32))
            features += category_width(self.pairs)
        self.register_buffer("platt", torch.tensor([1.0, 0.0]))
        scale = 1.0 / math.sqrt(features * 2)
        self.w_shared = nn.Parameter(torch.randn(members, features, hidden) * scale)
        self.w_peg = nn.Parameter(torch.randn(members, n_pegs, features, hidden) * scale)
        self.b_peg = nn.Parameter(torch.zeros(members, n_pegs, hidden))
        self.w_2 = nn.Parameter(torch.randn(members, hidden, hidden) / math.sqrt(hidden))
        self.b_2 = nn.Parameter(torch.zeros(members, 1, hidden))
        self.w_out = nn.Parameter(torch.randn(members, hidden, 2) / math.sqrt(hidden))
        self.b_out = nn.Parameter(torch.zeros(members, 1, 2))

    @property
    def members(self) -> int:
        return int(self.w_shared.shape[0])

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Piecewise-linear encoding of raw parameters (n, 8) -> (n, 8 * segments)."""
        low, high = self.knots[:, :-1], self.knots[:, 1:]
        fraction = ((x.unsqueeze(-1) - low) / (high - low)).clamp(0.0, 1.0).flatten(1)
        if not self.categories:
            return fraction
        return torch.cat([fraction, category_encoding(x, self.cuts, self.pairs)], 1)

    def member_logits(self, x: torch.Tensor, peg_index: torch.Tensor) -> torch.Tensor:
        """Logits of every member and head, shape (members, n, 2), for mixed pegs."""
        z = self.encode(x)
        hidden = torch.einsum("nd,mdh->mnh", z, self.w_shared)
        for p in range(len(self.pegs)):
            rows = peg_index == p
            if bool(rows.any()):
                zp = z[rows]
                hidden[:, rows] += torch.einsum("nd,mdh->mnh", zp, self.w_peg[:, p]) \
                    + self.b_peg[:, p].unsqueeze(1)
        hidden = torch.relu(hidden)
        hidden = torch.relu(torch.bmm(hidden, self.w_2) + self.b_2)
        return torch.bmm(hidden, self.w_out) + self.b_out

    def train(self, mode: bool = True) -> PegNet:
        """Switch mode; drops the folded inference weights (they are rebuilt when needed)."""
        self._folded: dict[int, tuple[torch.Tensor, ...]] = {}
        return super().train(mode)

    def load_state_dict(self, *args: object, **kwargs: object) -> object:
        """Load weights; drops the folded inference weights."""
        self._folded = {}
        return super().load_state_dict(*args, **kwargs)  # type: ignore[arg-type]

    def _fold(self, peg: int) -> tuple[torch.Tensor, ...]:
        """Inference weights for one peg: first layers merged, Platt scaling in the last."""
        folded = getattr(self, "_folded", {})
        if peg in folded and not self.training:
            return folded[peg]
        members, features, hidden = self.w_shared.shape
        with torch.no_grad():
            w_1 = (self.w_shared + self.w_peg[:, peg]).permute(1, 0, 2).reshape(features, -1)
            ple = self.knots.shape[0] * (self.knots.shape[1] - 1)
            a, b = self.platt[0], self.platt[1]
            weights = (
                w_1[:ple].contiguous(), w_1[ple:].contiguous(), self.b_peg[:, peg].reshape(-1),
                self.w_2.contiguous(), self.b_2.contiguous(),
                (a * self.w_out[:, :, :1] / members).contiguous(),
                a * self.b_out[:, 0, 0].mean() + b,
                self.knots[:, :-1].contiguous(),
                (1.0 / (self.knots[:, 1:] - self.knots[:, :-1])).contiguous())
        if not self.training:
            self._folded = {**folded, peg: weights}
        return weights

    def peg_logits(self, x: torch.Tensor, peg: int, chunk: int = INFERENCE_CHUNK) -> torch.Tensor:
        """Calibrated success logits for rows of one peg, shape (n,); the fast inference path.

        The peg's first layer is folded into the shared one with all members side by side (one
        matrix product), the second layer is a batched product per member, and the member mean
        and Platt scaling are folded into the output weights; the folded weights are cached.
        """
        w_ple, w_cat, b_1, w_2, b_2, w_3, b_3, low, inverse_width = self._fold(peg)
        members, hidden = w_2.shape[0], w_2.shape[2]
        out = torch.empty(x.shape[0], dtype=w_ple.dtype)
        steps = category_encoding(x, self.cuts, self.pairs) if self.categories else None
        offset = -low * inverse_width
        for start in range(0, x.shape[0], chunk):
            part = x[start:start + chunk]
            z = torch.addcmul(offset, part.unsqueeze(-1), inverse_width).clamp_(0.0, 1.0)
            h = torch.addmm(b_1, z.flatten(1), w_ple)
            if steps is not None:
                h.addmm_(steps[start:start + chunk], w_cat)
            h = h.relu_().view(-1, members, hidden).transpose(0, 1)
            h = torch.baddbmm(b_2, h, w_2).relu_()
            out[start:start + chunk] = torch.bmm(h, w_3).sum(0).squeeze(-1) + b_3
        return out

    def peg_index(self, peg: str) -> int:
        """Index of ``peg``.

        :raises ImpedanceError: for a peg this model was not trained on.
        """
        try:
            return self.pegs.index(peg)
        except ValueError as error:
            raise ImpedanceError(unknown_peg_message(peg, self.pegs)) from error

    def predict(self, peg: str, x: np.ndarray) -> np.ndarray:
        """Calibrated success probability for parameter rows (n, 8) of one peg."""
        index = self.peg_index(peg)
        with torch.no_grad():
            logits = self.peg_logits(torch.as_tensor(np.asarray(x), dtype=torch.float32), index)
            return torch.sigmoid(logits).numpy().astype(np.float64)


def _boosting_out_of_fold(x: np.ndarray, peg_index: np.ndarray, y: np.ndarray,
                          fold_of: np.ndarray, seed: int,
                          increasing: tuple[int, ...]) -> np.ndarray:
    """Out-of-fold gradient-boosting success probabilities (the distillation teacher).

    Row ``i`` is scored by a booster fitted on the rows of the other folds only; the boosters
    are non-decreasing in the parameters ``increasing`` (canonical indices).
    """
    from sklearn.ensemble import HistGradientBoostingClassifier

    features = np.column_stack([x, peg_index])
    monotonic = [1 if j in increasing else 0 for j in range(x.shape[1])] + [0]
    teacher = np.empty(len(x))
    for fold in np.unique(fold_of):
        rows = fold_of == fold
        booster = HistGradientBoostingClassifier(categorical_features=[8], random_state=seed,
                                                 monotonic_cst=monotonic)
        booster.fit(features[~rows], y[~rows])
        teacher[rows] = booster.predict_proba(features[rows])[:, 1]
    return teacher


def _fit_platt(logits: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Fit ``sigmoid(a*z + b)`` to labels by maximum likelihood (L-BFGS)."""
    z = torch.as_tensor(logits, dtype=torch.float64)
    t = torch.as_tensor(y, dtype=torch.float64)
    params = torch.tensor([1.0, 0.0], dtype=torch.float64, requires_grad=True)
    optimiser = torch.optim.LBFGS([params], max_iter=200, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        loss = nn.functional.binary_cross_entropy_with_logits(params[0] * z + params[1], t)
        loss.backward()
        return loss

    optimiser.step(closure)
    a, b = (float(v) for v in params.detach())
    if not (math.isfinite(a) and math.isfinite(b)) or a <= 0:
        return 1.0, 0.0
    return a, b


@dataclass(frozen=True)
class _TrainingSet:
    """The tensors of one training run (``n`` rows, ``M`` members)."""

    inputs: torch.Tensor  # (n, 8) raw parameters
    pegs: torch.Tensor  # (n,) peg indices
    targets: torch.Tensor  # (n, 2) success and partial-success labels
    head_weight: torch.Tensor  # (2,) loss weights of the two heads
    teacher: torch.Tensor | None  # (n,) distillation probabilities; None without distillation
    train_mask: torch.Tensor  # (M, n) rows each member trains on
    validation_mask: torch.Tensor  # (M, n) rows each member is validated on


class _BestMembers:
    """Each member's lowest validation loss so far, its epoch and its weights."""

    def __init__(self, network: PegNet) -> None:
        members = network.members
        self.loss = torch.full((members,), float("inf"))
        self.epoch = torch.zeros(members, dtype=torch.long)
        self.state = {k: v.detach().clone() for k, v in network.named_parameters()}

    def update(self, network: PegNet, epoch: int, validation: torch.Tensor) -> None:
        """Keep the weights of the members whose validation loss improved."""
        with torch.no_grad():
            improved = validation < self.loss
            self.loss = torch.where(improved, validation, self.loss)
            self.epoch = torch.where(improved, torch.tensor(epoch), self.epoch)
            for name, value in network.named_parameters():
                self.state[name][improved] = value.detach()[improved]

    def stalled(self, epoch: int, patience: int) -> bool:
        """True when no member improved within the last ``patience`` epochs."""
        return bool((epoch - self.epoch > patience).all())

    def restore(self, network: PegNet) -> None:
        """Load every member's best weights into ``network``."""
        with torch.no_grad():
            for name, value in network.named_parameters():
                value.copy_(self.state[name])


def _stratified_folds(x: np.ndarray, peg_index: np.ndarray, y: np.ndarray, members: int,
                      seed: int) -> tuple[np.ndarray, int]:
    """Fold of each row in a peg-and-label stratified k-fold split, and the number of folds.

    :raises ValueError: when a peg has fewer than two successes (or two failures).
    """
    from sklearn.model_selection import StratifiedKFold

    strata = peg_index * 2 + y
    counts = np.bincount(strata)
    folds = min(members, int(counts[counts > 0].min()))
    if folds < 2:
        raise ValueError("too few successes per peg to train: need at least two of each")
    splitter = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    fold_of = np.empty(len(x), dtype=np.int64)
    for fold, (_, validation) in enumerate(splitter.split(x, strata)):
        fold_of[validation] = fold
    return fold_of, folds


def _train_epoch(network: PegNet, optimiser: torch.optim.Optimizer, data: _TrainingSet,
                 order: torch.Tensor, config: PegNetConfig) -> None:
    """One pass over the rows in ``order``; each member learns from its training rows only."""
    network.train()
    for start in range(0, len(order), config.batch_size):
        batch = order[start:start + config.batch_size]
        logits = network.member_logits(data.inputs[batch], data.pegs[batch])
        losses = nn.functional.binary_cross_entropy_with_logits(
            logits, data.targets[batch].expand_as(logits), reduction="none")
        losses = losses * data.head_weight
        if data.teacher is not None:
            soft = nn.functional.binary_cross_entropy_with_logits(
                logits[:, :, 0], data.teacher[batch].expand_as(logits[:, :, 0]),
                reduction="none")
            losses = torch.cat([losses, config.distill_weight * soft.unsqueeze(-1)], -1)
        mask = data.train_mask[:, batch].unsqueeze(-1).float()
        loss = ((losses * mask).sum((1, 2))
                / mask.sum((1, 2)).clamp_min(1.0)).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()


def _validation_losses(network: PegNet, data: _TrainingSet) -> torch.Tensor:
    """Each member's success-head BCE on its validation rows, shape (members,)."""
    network.eval()
    with torch.no_grad():
        logits = network.member_logits(data.inputs, data.pegs)[:, :, 0]
        losses = nn.functional.binary_cross_entropy_with_logits(
            logits, data.targets[:, 0].expand_as(logits), reduction="none")
        return (losses * data.validation_mask).sum(1) / data.validation_mask.sum(1)


def _calibrate(network: PegNet, data: _TrainingSet, y: np.ndarray) -> tuple[float, float]:
    """Fit the Platt scaling on the out-of-fold ensemble logits and store it in ``network``."""
    with torch.no_grad():
        network.eval()
        raw = network.member_logits(data.inputs, data.pegs)[:, :, 0]
        mask = data.validation_mask
        out_of_fold = (raw * mask).sum(0) / mask.sum(0).clamp_min(1)
        a, b = _fit_platt(out_of_fold.numpy(), y)
        network.platt.copy_(torch.tensor([a, b]))
    return a, b


def train_pegnet(x: np.ndarray, peg: np.ndarray, success: np.ndarray, partial: np.ndarray, *,
                 seed: int = 0, config: PegNetConfig = PegNetConfig(),
                 max_epochs: int | None = None, progress: bool = True,
                 pegs: tuple[str, ...] = PEGS) -> tuple[PegNet, dict[str, object]]:
    """Train the ensemble; deterministic for ``seed`` (and a fixed number of torch threads).

    :returns: the network (in eval mode) and a training summary (epochs, validation losses).
    """
    from pegimp_ros.core.progress import progress_bar

    x = np.asarray(x, dtype=np.float64)
    peg_index = np.array([pegs.index(p) for p in peg])
    y = np.asarray(success, dtype=bool)
    members = config.members
    fold_of, folds = _stratified_folds(x, peg_index, y, members, seed)
    member_fold = np.arange(members) % folds
    validation_mask = torch.as_tensor(fold_of[None, :] == member_fold[:, None])  # (M, n)

    torch.manual_seed(seed)
    network = PegNet(pegs, members=members, hidden=config.hidden,
                     knots=default_knots(config.segments_per_bin),
                     categories=config.category_features, pairs=config.category_pairs)
    teacher = None
    if config.distill_weight > 0:
        teacher = torch.as_tensor(
            _boosting_out_of_fold(x, peg_index, y, fold_of, seed, config.teacher_increasing),
            dtype=torch.float32)
    data = _TrainingSet(
        inputs=torch.as_tensor(x, dtype=torch.float32), pegs=torch.as_tensor(peg_index),
        targets=torch.as_tensor(np.stack([y, np.asarray(partial, dtype=bool)], 1),
                                dtype=torch.float32),
        head_weight=torch.tensor([1.0, config.partial_weight]), teacher=teacher,
        train_mask=~validation_mask, validation_mask=validation_mask)
    optimiser = torch.optim.AdamW(network.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    generator = torch.Generator().manual_seed(seed)
    best = _BestMembers(network)
    epochs = config.max_epochs if max_epochs is None else max_epochs
    bar = progress_bar(range(epochs), desc="pegimp ensemble", unit="epoch", file=sys.stderr,
                       disable=not progress, leave=False)
    epoch = 0
    for epoch in bar:
        _train_epoch(network, optimiser, data, torch.randperm(len(x), generator=generator),
                     config)
        best.update(network, epoch, _validation_losses(network, data))
        bar.set_postfix(val=f"{float(best.loss.mean()):.4f}")
        if best.stalled(epoch, config.patience):
            break
    bar.close()
    best.restore(network)
    a, b = _calibrate(network, data, y)
    network.eval()
    summary = {"epochs_run": epoch + 1, "best_epochs": best.epoch.tolist(),
               "validation_bce": [round(float(v), 6) for v in best.loss],
               "platt": [a, b], "folds": folds}
    return network, summary
