"""The one table of trial records and the one rule that builds it from any source.

Every source (a campaign's ``results.csv``, a bag's ``TrialResult`` messages, the authors'
txt files) is read into :class:`TrialRecord` s in its own order (file order, bag time order);
:func:`tabulate` turns them into a :class:`TrialTable` by one rule:

* a trial that ran again (the same campaign and trial id) counts once, with its last final
  outcome (SUCCESS, PARTIAL or FAILURE), at the place of that last result;
* ABORTED and REJECTED results are counted per peg and kept out of every statistic;
* a trial whose wrench data is incomplete (samples lost on the way) is kept and counted;
  with ``exclude_incomplete`` it is left out and counted as ``incomplete``.

``success`` = SUCCESS; ``partial`` = PARTIAL (the partial-success depth reached, the success
depth not); ``success_or_partial`` is what the authors' ``partialSuccess`` column marks. The
authors' rows map as ``success`` -> SUCCESS, ``partialSuccess`` and not ``success`` -> PARTIAL,
else FAILURE. So the same trials read from txt files, a bag or a ``results.csv`` give
identical tables.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS, ImpedanceError, validate_peg
from pegimp_ros.core.outcome import FINAL_OUTCOMES, Outcome
from pegimp_ros.core.paper_data import PaperTrials
from pegimp_ros.records.errors import RecordsError

_KNOWN_CODES = frozenset(int(o) for o in Outcome)
_FINAL_CODES = frozenset(int(o) for o in FINAL_OUTCOMES)


def wrench_incomplete(received: int, expected: int) -> bool:
    """True when the robot side reported streaming samples that were not all received.

    ``expected`` < 0 means not known (older records): never incomplete.
    """
    return expected >= 0 and received != expected


class TrialRecord(NamedTuple):
    """One trial result as a source holds it (a results.csv row, a TrialResult message)."""

    campaign_id: str
    trial_id: int
    peg: str
    x: tuple[float, ...]
    outcome: int
    final_z_m: float = math.nan
    wrench_samples: int = -1
    wrench_samples_expected: int = -1
    #: Where the record is, for error messages (``path:line``, ``bag topic trial n``).
    where: str = ""


@dataclass(frozen=True)
class TrialTable:
    """Trials kept for the statistics, in source order, plus counts of the ones left out.

    ``x`` has shape (n, 8) in canonical order; ``outcome`` holds codes 1-3; ``final_z_m`` is
    NaN where the source has no depth; ``wrench_incomplete`` marks kept trials whose wrench
    data is incomplete. ``excluded`` maps a peg to its ``aborted``, ``rejected`` (and, when
    left out, ``incomplete``) counts.
    """

    peg: np.ndarray
    x: np.ndarray
    outcome: np.ndarray
    excluded: dict[str, dict[str, int]] = field(default_factory=dict)
    final_z_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wrench_incomplete: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __post_init__(self) -> None:
        n = self.x.shape[0]
        if self.x.ndim != 2 or self.x.shape[1] != len(PARAMETER_NAMES):
            raise RecordsError(f"expected (n, 8) parameters, got {self.x.shape}")
        if self.final_z_m.shape == (0,) and n:
            object.__setattr__(self, "final_z_m", np.full(n, math.nan))
        if self.wrench_incomplete.shape == (0,) and n:
            object.__setattr__(self, "wrench_incomplete", np.zeros(n, dtype=bool))
        if any(a.shape != (n,) for a in (self.peg, self.outcome, self.final_z_m,
                                         self.wrench_incomplete)):
            raise RecordsError("peg, x, outcome, final z and wrench flags differ in length")
        if not np.isfinite(self.x).all():
            raise RecordsError("non-finite parameter values in the trials")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def success(self) -> np.ndarray:
        return self.outcome == Outcome.SUCCESS

    @property
    def partial(self) -> np.ndarray:
        """Outcome PARTIAL: the partial-success depth reached, the success depth not."""
        return self.outcome == Outcome.PARTIAL

    @property
    def success_or_partial(self) -> np.ndarray:
        """SUCCESS or PARTIAL: what the authors' ``partialSuccess`` column marks."""
        return self.success | self.partial

    def pegs(self) -> list[str]:
        """Pegs present, in the canonical peg order."""
        present = set(self.peg.tolist())
        return [peg for peg in PEGS if peg in present]

    def select(self, mask: np.ndarray) -> TrialTable:
        """The rows of ``mask``; the counts of left-out trials stay as they are."""
        return TrialTable(self.peg[mask], self.x[mask], self.outcome[mask],
                          {p: dict(c) for p, c in self.excluded.items()},
                          self.final_z_m[mask], self.wrench_incomplete[mask])

    def select_peg(self, peg: str) -> TrialTable:
        """The trials of one peg (with that peg's counts), or all trials for ``"all"``."""
        if peg == "all":
            return self
        part = self.select(self.peg == peg)
        counts = {peg: dict(self.excluded[peg])} if peg in self.excluded else {}
        return TrialTable(part.peg, part.x, part.outcome, counts, part.final_z_m,
                          part.wrench_incomplete)

    def incomplete_kept(self) -> dict[str, int]:
        """Kept trials with incomplete wrench data per peg (pegs with none left out)."""
        return {peg: int(self.wrench_incomplete[self.peg == peg].sum()) for peg in self.pegs()
                if self.wrench_incomplete[self.peg == peg].any()}

    def to_paper_trials(self) -> PaperTrials:
        """The training view: ``success`` = SUCCESS, ``partial`` = SUCCESS or PARTIAL."""
        dropped = sum(c.get("incomplete", 0) for c in self.excluded.values())
        return PaperTrials(self.x, self.success, self.success_or_partial, self.peg,
                           excluded_incomplete=dropped)

    @staticmethod
    def from_rows(pegs: Iterable[str], x: Iterable[Iterable[float]],
                  outcomes: Iterable[int]) -> TrialTable:
        """Build from rows of distinct trials (outcome codes 1-5), by :func:`tabulate`."""
        peg_list = list(pegs)
        x_array = np.asarray(list(x), dtype=np.float64).reshape(-1, len(PARAMETER_NAMES))
        codes = [int(code) for code in outcomes]
        if len(peg_list) != len(codes) or x_array.shape[0] != len(codes):
            raise RecordsError("peg, parameter and outcome rows differ in length")
        return tabulate(TrialRecord("", index, peg, tuple(row), code, where=f"row {index}")
                        for index, (peg, row, code) in enumerate(zip(peg_list, x_array, codes)))

    @staticmethod
    def from_paper(trials: PaperTrials) -> TrialTable:
        """The authors' trials (``success`` / ``partialSuccess`` labels), by :func:`tabulate`."""
        return tabulate(paper_records(trials))


def paper_records(trials: PaperTrials, campaign_id: str = "") -> list[TrialRecord]:
    """One record per row of the authors' data (trial id = row number among its peg's rows)."""
    records = []
    counts: dict[str, int] = {}
    for row, peg, ok, reached in zip(np.asarray(trials.x, dtype=np.float64).tolist(),
                                     trials.peg.tolist(), trials.success.tolist(),
                                     trials.partial.tolist()):
        index = counts.get(peg, 0)
        counts[peg] = index + 1
        outcome = Outcome.SUCCESS if ok else Outcome.PARTIAL if reached else Outcome.FAILURE
        records.append(TrialRecord(campaign_id or f"paper-{peg}", index, peg, tuple(row),
                                   int(outcome), where=f"{peg} row {index + 1}"))
    return records


def _checked(record: TrialRecord) -> str:
    """The record's peg, checked with its outcome code; errors name where the record is."""
    if record.outcome not in _KNOWN_CODES:
        raise RecordsError(f"{record.where}: unknown outcome {record.outcome}; expected 1-5")
    try:
        return validate_peg(record.peg)
    except ImpedanceError as error:
        raise RecordsError(f"{record.where}: {error}") from error


def tabulate(records: Iterable[TrialRecord], exclude_incomplete: bool = False) -> TrialTable:
    """The one rule (see the module): records in source order -> the trial table."""
    records = list(records)
    pegs = [_checked(record) for record in records]
    last_final: dict[tuple[str, int], int] = {}
    excluded: dict[str, dict[str, int]] = {}
    for index, record in enumerate(records):
        if record.outcome in _FINAL_CODES:
            last_final[(record.campaign_id, record.trial_id)] = index
        else:
            counts = excluded.setdefault(pegs[index], {"aborted": 0, "rejected": 0})
            counts["aborted" if record.outcome == Outcome.ABORTED else "rejected"] += 1
    kept = sorted(last_final.values())
    lost = {i for i in kept if wrench_incomplete(records[i].wrench_samples,
                                                 records[i].wrench_samples_expected)}
    if exclude_incomplete:
        for index in sorted(lost):
            counts = excluded.setdefault(pegs[index], {"aborted": 0, "rejected": 0})
            counts["incomplete"] = counts.get("incomplete", 0) + 1
        kept = [i for i in kept if i not in lost]
    return TrialTable(
        np.asarray([pegs[i] for i in kept], dtype="<U8"),
        np.asarray([records[i].x for i in kept],
                   dtype=np.float64).reshape(-1, len(PARAMETER_NAMES)),
        np.asarray([records[i].outcome for i in kept], dtype=np.int64), excluded,
        np.asarray([records[i].final_z_m for i in kept], dtype=np.float64),
        np.asarray([i in lost for i in kept], dtype=bool))
