"""The common trial table of every analysis and its three sources (txt, campaign CSV, bag).

Outcome mapping (the same for every source):

* ``success`` = outcome SUCCESS;
* ``partial`` = outcome PARTIAL (the partial-success depth reached, the success depth not), as
  in the campaign's counts; ``success_or_partial`` = SUCCESS or PARTIAL, which is what the
  authors' ``partialSuccess`` column marks (success is a subset of partial success);
* ABORTED and REJECTED trials are left out of every statistic and only counted.

The authors' rows map as: ``success`` -> SUCCESS, ``partialSuccess`` and not ``success`` ->
PARTIAL, otherwise FAILURE. Row order is kept as in the input, so the same trials read from
txt files, a bag or a ``results.csv`` give identical results.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, cast

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    PEG_FILE_STEMS,
    PEGS,
    ImpedanceError,
    validate_peg,
)
from pegimp_ros.core.paper_data import (
    PaperDataError,
    PaperTrials,
    peg_from_filename,
    read_paper_file,
)

#: Outcome codes of ``pegimp_msgs/msg/TrialResult``.
OUTCOME_CODES: Final[Mapping[str, int]] = {
    "SUCCESS": 1, "PARTIAL": 2, "FAILURE": 3, "ABORTED": 4, "REJECTED": 5,
}
OUTCOME_NAMES: Final[Mapping[int, str]] = {code: name for name, code in OUTCOME_CODES.items()}
#: Outcomes kept in the statistics; the others are only counted.
KEPT_OUTCOMES: Final = (1, 2, 3)
TRIAL_RESULT_TYPE: Final = "pegimp_msgs/msg/TrialResult"
CSV_REQUIRED: Final = ("peg", *PARAMETER_NAMES, "outcome")


class AnalysisInputError(PegimpError, ValueError):
    """An analysis input that cannot be read: wrong kind, missing columns, bad values."""


@dataclass(frozen=True)
class TrialTable:
    """Trials kept for the statistics, in input order, plus counts of the excluded ones.

    ``x`` has shape (n, 8) in canonical order; ``outcome`` holds codes 1-3.
    """

    peg: np.ndarray
    x: np.ndarray
    outcome: np.ndarray
    excluded: dict[str, dict[str, int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.x.shape[0]
        if self.x.ndim != 2 or self.x.shape[1] != len(PARAMETER_NAMES):
            raise AnalysisInputError(f"expected (n, 8) parameters, got {self.x.shape}")
        if self.peg.shape != (n,) or self.outcome.shape != (n,):
            raise AnalysisInputError("peg, x and outcome differ in length")
        if not np.isfinite(self.x).all():
            raise AnalysisInputError("non-finite parameter values in the trials")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def success(self) -> np.ndarray:
        return self.outcome == OUTCOME_CODES["SUCCESS"]

    @property
    def partial(self) -> np.ndarray:
        """Outcome PARTIAL: the partial-success depth reached, the success depth not."""
        return self.outcome == OUTCOME_CODES["PARTIAL"]

    @property
    def success_or_partial(self) -> np.ndarray:
        """SUCCESS or PARTIAL: what the authors' ``partialSuccess`` column marks."""
        return self.success | self.partial

    def pegs(self) -> list[str]:
        """Pegs present, in the canonical peg order."""
        present = set(self.peg.tolist())
        return [peg for peg in PEGS if peg in present]

    def select_peg(self, peg: str) -> TrialTable:
        """The trials of one peg, or all trials for ``"all"``."""
        if peg == "all":
            return self
        mask = self.peg == peg
        return TrialTable(self.peg[mask], self.x[mask], self.outcome[mask],
                          {peg: self.excluded.get(peg, {})})

    @staticmethod
    def from_rows(pegs: Iterable[str], x: Iterable[Iterable[float]],
                  outcomes: Iterable[int]) -> TrialTable:
        """Build from per-trial rows (outcome codes 1-5), counting ABORTED and REJECTED apart."""
        peg_list = list(pegs)
        x_array = np.asarray(list(x), dtype=np.float64).reshape(-1, len(PARAMETER_NAMES))
        codes = np.asarray(list(outcomes), dtype=np.int64)
        if len(peg_list) != len(codes) or x_array.shape[0] != len(codes):
            raise AnalysisInputError("peg, parameter and outcome rows differ in length")
        unknown = sorted(set(codes.tolist()) - set(OUTCOME_NAMES))
        if unknown:
            raise AnalysisInputError(f"unknown outcome codes {unknown}; expected 1-5")
        peg_array = np.asarray(peg_list, dtype="<U8")
        excluded: dict[str, dict[str, int]] = {}
        for code in (4, 5):
            for peg in peg_array[codes == code].tolist():
                counts = excluded.setdefault(peg, {"aborted": 0, "rejected": 0})
                counts["aborted" if code == 4 else "rejected"] += 1
        keep = np.isin(codes, KEPT_OUTCOMES)
        return TrialTable(peg_array[keep], x_array[keep], codes[keep], excluded)

    @staticmethod
    def from_paper(trials: PaperTrials) -> TrialTable:
        """Map the authors' success / partialSuccess labels to outcome codes."""
        outcome = np.where(trials.success, 1, np.where(trials.partial, 2, 3))
        return TrialTable(np.asarray(trials.peg, dtype="<U8"),
                          np.asarray(trials.x, dtype=np.float64), outcome.astype(np.int64), {})


def _checked_peg(name: str, where: str) -> str:
    try:
        return validate_peg(name)
    except ImpedanceError as error:
        raise AnalysisInputError(f"{where}: {error}") from None


def read_txt_input(path: str | os.PathLike[str]) -> TrialTable:
    """Read one authors' txt file or every ``parameters_<peg>.txt`` present in a folder.

    :raises AnalysisInputError: when no such file is there or one is malformed.
    """
    path = Path(path)
    try:
        if path.is_file():
            return TrialTable.from_paper(read_paper_file(path))
        parts = []
        for peg in PEGS:
            candidate = path / f"parameters_{PEG_FILE_STEMS[peg]}.txt"
            if candidate.is_file():
                parts.append(read_paper_file(candidate, peg))
    except PaperDataError as error:
        raise AnalysisInputError(str(error)) from None
    if not parts:
        raise AnalysisInputError(f"{path} holds no parameters_<peg>.txt file")
    return TrialTable.from_paper(PaperTrials.concatenate(parts))


def _outcome_code(text: str, where: str) -> int:
    value = text.strip()
    if value.upper() in OUTCOME_CODES:
        return OUTCOME_CODES[value.upper()]
    if value.isdigit() and int(value) in OUTCOME_NAMES:
        return int(value)
    raise AnalysisInputError(
        f"{where}: outcome {text!r} is not one of {', '.join(OUTCOME_CODES)}")


def read_campaign_csv(path: str | os.PathLike[str],
                      include_incomplete: bool = False) -> TrialTable:
    """Read a campaign's ``results.csv`` (a directory holding one, or the file itself).

    A last line without its newline (a row torn by a crash while being appended) is ignored.
    Trials whose wrench data is incomplete (``wrench_samples`` differs from
    ``wrench_samples_expected``) are left out and counted as ``incomplete`` in ``excluded``,
    unless ``include_incomplete``.

    :raises AnalysisInputError: for missing columns or unreadable values, naming the line.
    """
    path = Path(path)
    csv_path = path / "results.csv" if path.is_dir() else path
    try:
        text = csv_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise AnalysisInputError(f"cannot read {csv_path}: {error}") from None
    if text and not text.endswith("\n"):
        # A row cut short by a crash while it was appended: that trial never finished.
        text = text[:text.rfind("\n") + 1]
    pegs: list[str] = []
    rows: list[list[float]] = []
    codes: list[int] = []
    with io.StringIO(text, newline="") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in CSV_REQUIRED if c not in (reader.fieldnames or [])]
        if missing:
            raise AnalysisInputError(f"{csv_path}: missing columns {', '.join(missing)}")
        incomplete: dict[str, int] = {}
        for line, record in enumerate(reader, start=2):
            where = f"{csv_path}:{line}"
            if not include_incomplete and _incomplete(record):
                peg = record["peg"].strip()
                incomplete[peg] = incomplete.get(peg, 0) + 1
                continue
            pegs.append(_checked_peg(record["peg"].strip(), where))
            try:
                rows.append([float(record[name]) for name in PARAMETER_NAMES])
            except (TypeError, ValueError) as error:
                raise AnalysisInputError(f"{where}: {error}") from None
            codes.append(_outcome_code(record["outcome"], where))
    table = TrialTable.from_rows(pegs, rows, codes)
    for peg, count in incomplete.items():
        table.excluded.setdefault(peg, {"aborted": 0, "rejected": 0})["incomplete"] = count
    return table


def _incomplete(record: dict[str, str]) -> bool:
    """True when a results.csv row says wrench samples were lost (older files: never)."""
    received, expected = record.get("wrench_samples"), record.get("wrench_samples_expected")
    try:
        return int(expected) >= 0 and int(received) != int(expected)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def _bag_sources(path: Path) -> list[Path]:
    """What to open for a bag: the directory, or its MCAP files when metadata.yaml is missing.

    A recording that was killed leaves MCAP files without metadata.yaml (and the file being
    written without its end); finished files are read as they are.

    :raises AnalysisInputError: for an MCAP file that was never finished, naming the
        ``pegimp bag recover`` command that repairs its bag directory.
    """
    from pegimp_ros.bag.errors import NotABagError
    from pegimp_ros.bag.reader import is_complete, storage_files

    try:
        files = [f for f in storage_files(path) if f.suffix == ".mcap"]
    except NotABagError as error:
        if path.is_dir() and (path / "metadata.yaml").is_file():
            return [path]  # e.g. a .db3 bag: rosbags reads it, or says why not
        raise AnalysisInputError(str(error)) from None
    for file in files:
        try:
            complete = is_complete(file)
        except NotABagError as error:
            raise AnalysisInputError(str(error)) from None
        if not complete:
            directory = file.parent
            raise AnalysisInputError(
                f"{file} was not closed properly (recording killed?); repair it with "
                f"`pegimp bag recover {directory}`, then analyse {path} again")
    if path.is_file() or (path / "metadata.yaml").is_file():
        return [path]
    return files


def read_bag(path: str | os.PathLike[str]) -> TrialTable:
    """Read every ``pegimp_msgs/msg/TrialResult`` on any topic of a rosbag2 bag or .mcap file.

    Types come from the definitions embedded in the bag. Messages are taken in the bag's time
    order (ties keep the recorded order). A trial that ran again (same campaign and trial id)
    counts once, with its last outcome, as in the campaign's ``results.csv``; aborted and
    rejected attempts are all kept (they are counted apart). A bag directory without
    metadata.yaml (left by a killed recording) is read from its finished MCAP files.

    :raises AnalysisInputError: when the bag cannot be opened or holds no TrialResult.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    from pegimp_ros.learning.datasets import TrialResultFields

    path = Path(path)
    sources = _bag_sources(path)
    pegs: list[str] = []
    rows: list[list[float]] = []
    codes: list[int] = []
    last_final: dict[tuple[str, int], int] = {}
    try:
        with AnyReader(sources) as reader:
            connections = [c for c in reader.connections if c.msgtype == TRIAL_RESULT_TYPE]
            if not connections:
                types = sorted({c.msgtype for c in reader.connections})
                raise AnalysisInputError(
                    f"{path} has no {TRIAL_RESULT_TYPE} topic (types: {', '.join(types) or '-'})")
            for connection, _, raw in reader.messages(connections=connections):
                msg = cast(TrialResultFields, reader.deserialize(raw, connection.msgtype))
                where = f"{path} {connection.topic} trial {msg.trial_id}"
                pegs.append(_checked_peg(msg.peg, where))
                rows.append([float(getattr(msg.parameters, name)) for name in PARAMETER_NAMES])
                if int(msg.outcome) not in OUTCOME_NAMES:
                    raise AnalysisInputError(f"{where}: unknown outcome {msg.outcome}")
                codes.append(int(msg.outcome))
                if int(msg.outcome) in KEPT_OUTCOMES:
                    last_final[(str(msg.campaign_id), int(msg.trial_id))] = len(codes) - 1
    except AnyReaderError as error:
        raise AnalysisInputError(f"cannot read bag {path}: {error}") from None
    keep = set(last_final.values())
    kept = [i for i, code in enumerate(codes)
            if code not in KEPT_OUTCOMES or i in keep]
    return TrialTable.from_rows([pegs[i] for i in kept], [rows[i] for i in kept],
                                [codes[i] for i in kept])


def input_kind(path: str | os.PathLike[str]) -> str:
    """Tell ``txt``, ``campaign`` or ``bag`` from what ``path`` holds.

    :raises AnalysisInputError: when it is none of these.
    """
    path = Path(path)
    if not path.exists():
        raise AnalysisInputError(f"{path} does not exist")
    if path.is_file():
        if path.suffix == ".mcap" or path.suffix == ".db3":
            return "bag"
        if path.name == "results.csv" or path.suffix == ".csv":
            return "campaign"
        if path.suffix == ".txt":
            try:
                peg_from_filename(path)
            except PaperDataError as error:
                raise AnalysisInputError(str(error)) from None
            return "txt"
        raise AnalysisInputError(f"{path}: not a .txt, results.csv or .mcap file")
    if (path / "results.csv").is_file():
        return "campaign"
    if (path / "metadata.yaml").is_file() or any(path.glob("*.mcap")):
        return "bag"
    if any(path.glob("parameters_*.txt")):
        return "txt"
    raise AnalysisInputError(
        f"{path} holds neither parameters_<peg>.txt files, a results.csv nor a rosbag2 bag")


def load_input(path: str | os.PathLike[str]) -> tuple[str, TrialTable]:
    """Read any supported input; return its kind and the trial table."""
    kind = input_kind(path)
    if kind == "txt":
        table = read_txt_input(path)
    elif kind == "campaign":
        table = read_campaign_csv(path)
    else:
        table = read_bag(path)
    if len(table) == 0:
        raise AnalysisInputError(f"{path}: no SUCCESS, PARTIAL or FAILURE trial to analyse")
    return kind, table
