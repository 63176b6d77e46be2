"""Recorded trials to replay: the authors' txt files, one of our bags, or a campaign directory
(read by :mod:`pegimp_ros.records`, in the source's order).

Parameter sets are compared at the data's resolution: per parameter, the fewest decimals that
represent every recorded value exactly (the authors' files: integer stiffness, damping in 0.1
steps), so a request of ``k_x = 300.2`` matches a recorded ``300``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS, ImpedanceParameters, validate_peg
from pegimp_ros.core.outcome import Outcome

#: Most decimals a resolution is looked for with (finer data is compared at 1e-6).
MAX_DECIMALS: Final = 6


class ReplayDataError(PegimpError, ValueError):
    """A replay source that cannot be read or holds no trial with an outcome."""


@dataclass(frozen=True)
class RecordedTrial:
    """One recorded trial: outcome and, where the source has it, the final TCP z."""

    outcome: Outcome
    final_z_m: float = math.nan


def resolution_decimals(values: np.ndarray) -> int:
    """Fewest decimals (0..MAX_DECIMALS) that represent every value exactly."""
    values = np.asarray(values, dtype=np.float64)
    for decimals in range(MAX_DECIMALS + 1):
        if np.allclose(np.round(values, decimals), values, rtol=0.0, atol=1e-9):
            return decimals
    return MAX_DECIMALS


class ReplayData:
    """Recorded trials per peg, keyed by parameter set at the data's resolution."""

    def __init__(self, x: np.ndarray, pegs: np.ndarray, trials: list[RecordedTrial],
                 source: str = "") -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, len(PARAMETER_NAMES))
        if len(x) == 0:
            raise ReplayDataError(f"{source or 'replay data'}: no trial with an outcome")
        self.source = source
        self.decimals = tuple(resolution_decimals(x[:, j]) for j in range(x.shape[1]))
        self._x = x
        self._pegs = np.asarray(pegs).astype(str)
        self._trials: dict[tuple[str, tuple[int, ...]], list[RecordedTrial]] = {}
        for row, peg, trial in zip(x, self._pegs, trials):
            self._trials.setdefault((str(peg), self.key(row)), []).append(trial)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ReplayData:
        """Read a campaign directory (``results.csv``), a bag, or authors' files
        (:func:`pegimp_ros.records.read_table`); the final z where the source has it.

        :raises ReplayDataError: naming the path and what is wrong.
        """
        from pegimp_ros.records import RecordsError, read_table

        path = Path(path)
        if not path.exists():
            raise ReplayDataError(f"replay data {path} does not exist")
        try:
            table = read_table(path)
        except RecordsError as error:
            raise ReplayDataError(f"replay data {path}: {error}") from error
        trials = [RecordedTrial(Outcome(int(code)), float(z))
                  for code, z in zip(table.outcome, table.final_z_m)]
        return cls(table.x, table.peg, trials, str(path))

    def key(self, values: np.ndarray | tuple[float, ...]) -> tuple[int, ...]:
        """The set's key at the data's resolution."""
        return tuple(int(round(float(v) * 10 ** d)) for v, d in zip(values, self.decimals))

    def lookup(self, peg: str, parameters: ImpedanceParameters) -> list[RecordedTrial]:
        """The recorded trials of this set on ``peg``, in recorded order (empty if none)."""
        return self._trials.get((validate_peg(peg), self.key(parameters.as_tuple())), [])

    def sets(self, peg: str) -> np.ndarray:
        """Every recorded parameter set of ``peg`` (one row per recorded trial), data order."""
        return self._x[self._pegs == validate_peg(peg)].copy()

    @property
    def pegs(self) -> tuple[str, ...]:
        return tuple(p for p in PEGS if (self._pegs == p).any())

    def __len__(self) -> int:
        return len(self._x)
