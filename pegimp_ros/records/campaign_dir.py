"""The campaign directory's file names, the ``results.csv`` schema and its one reader.

A campaign directory holds ``campaign.yaml``, ``trials.csv`` (the plan), ``results.csv`` (the
ledger: one row per trial with an outcome), ``attempts.csv`` and the bags ``bag/``, ``bag_1/``
... (one per run after ``--resume`` or a recorder restart). ``campaign.store`` writes it; this
module names its files and reads the ledger back. One torn-line rule for every csv file of
it: a last line without its newline (a row cut short by a crash while being appended) is no
row.
"""

from __future__ import annotations

import csv
import io
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceParameters
from pegimp_ros.core.outcome import FINAL_OUTCOMES, Outcome
from pegimp_ros.records.errors import RecordsError
from pegimp_ros.records.table import TrialRecord, TrialTable, tabulate

CAMPAIGN_FILE: Final = "campaign.yaml"
TRIALS_FILE: Final = "trials.csv"
RESULTS_FILE: Final = "results.csv"
ATTEMPTS_FILE: Final = "attempts.csv"
#: The first run's bag directory; later runs record into ``bag_1``, ``bag_2`` ...
BAG_DIR: Final = "bag"
RESULT_COLUMNS: Final = (
    "trial_id", "peg", *PARAMETER_NAMES, "outcome", "attempts", "duration_s",
    "insertion_depth_m", "final_z_m", "backend", "cell", "detail", "finished_at",
    "wrench_samples", "wrench_samples_expected",
)
#: Columns a results.csv needs to be analysed (one written by hand may have only these).
TABLE_COLUMNS: Final = ("peg", *PARAMETER_NAMES, "outcome")
#: Outcomes that belong in results.csv (REJECTED only when the command was invalid).
RECORDED_OUTCOMES: Final = frozenset(o.name for o in (*FINAL_OUTCOMES, Outcome.REJECTED))
_BAG_NAME: Final = re.compile(rf"{BAG_DIR}(?:_([0-9]+))?")
_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class ResultRow:
    """One finished trial as written to results.csv."""

    trial_id: int
    peg: str
    parameters: ImpedanceParameters
    outcome: str
    attempts: int
    duration_s: float
    insertion_depth_m: float
    final_z_m: float
    backend: str
    cell: str
    detail: str
    finished_at: float
    #: Wrench samples received, and how many the robot side reported (-1: not known).
    wrench_samples: int = -1
    wrench_samples_expected: int = -1

    @property
    def samples_complete(self) -> bool:
        """False when the robot streamed samples that were not received."""
        return self.wrench_samples == self.wrench_samples_expected

    def as_csv_row(self) -> list[str]:
        return [str(self.trial_id), self.peg, *(repr(v) for v in self.parameters.as_tuple()),
                self.outcome, str(self.attempts), repr(self.duration_s),
                repr(self.insertion_depth_m), repr(self.final_z_m), self.backend, self.cell,
                self.detail, f"{self.finished_at:.3f}", str(self.wrench_samples),
                str(self.wrench_samples_expected)]


def read_complete_lines(path: Path, repair: bool = False) -> str:
    """The text of a csv file of the campaign without a torn last line.

    With ``repair`` the torn line is also cut off the file (before appending to it again).
    """
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        if repair:
            with open(path, "r+b") as handle:
                handle.truncate(cut)
        data = data[:cut]
    return data.decode("utf-8-sig", errors="replace")  # a BOM (Excel) is no column name


def _ledger(path: Path, repair: bool = False) -> csv.DictReader:
    """A reader over the complete rows of ``path`` (see :func:`read_complete_lines`).

    :raises RecordsError: the file cannot be read.
    """
    try:
        text = read_complete_lines(path, repair)
    except OSError as error:
        raise RecordsError(f"cannot read {path}: {error.strerror or error}") from error
    return csv.DictReader(io.StringIO(text, newline=""))


def _int_or(line: dict[str, str], key: str, default: int) -> int:
    text = line.get(key)
    return default if text in (None, "") else int(text)


def read_results(path: Path, repair: bool = False) -> dict[int, ResultRow]:
    """Read the ledger ``results.csv`` into rows by trial id (empty when there is none).

    With ``repair`` a torn last line is cut off the file. A trial that appears twice counts
    once, with its last row (as a trial that ran again), with a warning.

    :raises RecordsError: for a row that is not in the schema, naming the line.
    """
    if not path.exists():
        return {}
    rows: dict[int, ResultRow] = {}
    reader = _ledger(path, repair)
    for line in reader:
        try:
            row = ResultRow(
                trial_id=int(line["trial_id"]), peg=line["peg"],
                parameters=ImpedanceParameters.from_mapping(line), outcome=line["outcome"],
                attempts=int(line["attempts"]), duration_s=float(line["duration_s"]),
                insertion_depth_m=float(line["insertion_depth_m"]),
                final_z_m=float(line["final_z_m"]), backend=line["backend"], cell=line["cell"],
                detail=line["detail"], finished_at=float(line["finished_at"]),
                wrench_samples=_int_or(line, "wrench_samples", -1),
                wrench_samples_expected=_int_or(line, "wrench_samples_expected", -1))
        except (KeyError, ValueError, TypeError) as error:
            raise RecordsError(f"{path}: unreadable row {reader.line_num}: {error}") from error
        if row.trial_id in rows:
            _LOG.warning("%s: trial %d appears again in row %d; its last row counts",
                         path, row.trial_id, reader.line_num)
            del rows[row.trial_id]
        rows[row.trial_id] = row
    return rows


def count_rows(path: Path) -> int:
    """Complete rows in a campaign csv file (a torn last line is none)."""
    return sum(1 for _ in _ledger(path))


def _number(line: dict[str, str], key: str, default: float) -> float:
    """An optional numeric column; missing or unreadable: ``default``."""
    try:
        return float(line.get(key) or default)
    except ValueError:
        return default


def _record(line: dict[str, str], index: int, where: str) -> TrialRecord:
    """One results.csv row as a trial record (only :data:`TABLE_COLUMNS` are required)."""
    try:
        x = tuple(float(line[name]) for name in PARAMETER_NAMES)
        outcome = int(Outcome.parse(line["outcome"] or ""))
    except (TypeError, ValueError) as error:
        raise RecordsError(f"{where}: {error}") from error
    return TrialRecord("", int(_number(line, "trial_id", index)), (line["peg"] or "").strip(),
                       x, outcome, _number(line, "final_z_m", float("nan")),
                       int(_number(line, "wrench_samples", -1)),
                       int(_number(line, "wrench_samples_expected", -1)), where)


def read_campaign(path: Path, exclude_incomplete: bool = False) -> TrialTable:
    """The trial table of a campaign's ``results.csv`` (a directory holding one, or the file).

    :raises RecordsError: for missing columns or unreadable values, naming the line.
    """
    csv_path = path / RESULTS_FILE if path.is_dir() else path
    reader = _ledger(csv_path)
    missing = [c for c in TABLE_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise RecordsError(f"{csv_path}: missing columns {', '.join(missing)}")
    records = [_record(line, index, f"{csv_path}:{index + 2}")
               for index, line in enumerate(reader)]
    return tabulate(records, exclude_incomplete)


def next_bag_dir(directory: Path) -> Path:
    """``bag`` for the first run, ``bag_1``, ``bag_2`` ... for resumed runs (never overwrite)."""
    candidate = directory / BAG_DIR
    index = 0
    while candidate.exists():
        index += 1
        candidate = directory / f"{BAG_DIR}_{index}"
    return candidate


def campaign_bags(directory: Path) -> list[Path]:
    """The bag directories of a campaign directory, in recording order (bag, bag_1, ...)."""
    found = []
    for entry in directory.iterdir() if directory.is_dir() else ():
        match = _BAG_NAME.fullmatch(entry.name)
        if match and entry.is_dir():
            found.append((int(match.group(1)) if match.group(1) else -1, entry))
    return [path for _, path in sorted(found)]


def has_data(bag_dir: Path) -> bool:
    """True when the bag directory holds a storage file with any bytes in it.

    A recorder killed before its first flush leaves an empty file: nothing to read or recover.
    """
    return any(f.stat().st_size > 0 for f in bag_dir.glob("*.mcap"))
