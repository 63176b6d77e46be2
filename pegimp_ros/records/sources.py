"""What kind of path holds trial records, and reading any of them into the one table."""

from __future__ import annotations

import enum
import os
from pathlib import Path

from pegimp_ros.bag.metadata import METADATA_FILE
from pegimp_ros.core.impedance import PEGS
from pegimp_ros.core.paper_data import (
    PaperDataError,
    PaperTrials,
    paper_file,
    read_paper_file,
    resolve_data_dir,
)
from pegimp_ros.records.bags import BAG_SUFFIXES, read_bag
from pegimp_ros.records.campaign_dir import RESULTS_FILE, read_campaign
from pegimp_ros.records.errors import RecordsError
from pegimp_ros.records.table import TrialTable, paper_records, tabulate


class SourceKind(enum.StrEnum):
    """The three kinds of trial records."""

    TXT = "txt"
    CAMPAIGN = "campaign"
    BAG = "bag"


def source_kind(path: str | os.PathLike[str]) -> SourceKind:
    """Tell the authors' txt files, a campaign directory (or results.csv) or a bag apart.

    A directory is a campaign when it holds results.csv, a bag when it holds metadata.yaml or
    bag files, txt when it holds ``parameters_<peg>.txt`` files (in that order).

    :raises RecordsError: when it is none of these, saying what was expected.
    """
    path = Path(path)
    if not path.exists():
        raise RecordsError(f"{path} does not exist")
    if path.is_file():
        if path.suffix in BAG_SUFFIXES:
            return SourceKind.BAG
        if path.suffix == ".csv":
            return SourceKind.CAMPAIGN
        if path.suffix == ".txt":
            return SourceKind.TXT
        raise RecordsError(f"{path}: not a .txt, {RESULTS_FILE} or .mcap file")
    if (path / RESULTS_FILE).is_file():
        return SourceKind.CAMPAIGN
    if (path / METADATA_FILE).is_file() or any(
            child.suffix in BAG_SUFFIXES for child in path.iterdir()):
        return SourceKind.BAG
    if any(path.glob("parameters_*.txt")):
        return SourceKind.TXT
    raise RecordsError(f"{path} holds neither parameters_<peg>.txt files, a {RESULTS_FILE} "
                       "nor a rosbag2 bag")


def read_paper(path: Path, peg: str | None = None) -> TrialTable:
    """One authors' file (the peg from its name unless given) or every
    ``parameters_<peg>.txt`` present in a directory, in the order of the pegs.

    :raises RecordsError: when no such file is there or one is malformed.
    """
    try:
        if path.is_file():
            return tabulate(paper_records(read_paper_file(path, peg)))
        present = [(p, paper_file(path, p)) for p in PEGS if paper_file(path, p).is_file()]
        if not present:
            raise RecordsError(f"{path} holds no parameters_<peg>.txt file")
        trials = PaperTrials.concatenate(read_paper_file(f, p) for p, f in present)
    except PaperDataError as error:
        raise RecordsError(str(error)) from error
    return tabulate(paper_records(trials))


def _default_data_dir() -> Path:
    try:
        return resolve_data_dir(None)
    except PaperDataError as error:
        raise RecordsError(str(error)) from error


def read_table(path: str | os.PathLike[str] | None = None, *, peg: str | None = None,
               exclude_incomplete: bool = False) -> TrialTable:
    """Read trial records of any kind (:func:`source_kind`) into the one table.

    ``None`` is the authors' data directory (``PEGIMP_DATA_DIR`` or the shared folder);
    ``peg`` names the peg of a single authors' file whose name does not tell it;
    ``exclude_incomplete`` leaves out trials with incomplete wrench data (counted).

    :raises RecordsError: the path is none of the kinds, cannot be read, or holds no trial
        with an outcome.
    """
    source = _default_data_dir() if path is None else Path(path)
    kind = source_kind(source)
    if kind is SourceKind.TXT:
        table = read_paper(source, peg)
    elif kind is SourceKind.CAMPAIGN:
        table = read_campaign(source, exclude_incomplete)
    else:
        table = read_bag(source, exclude_incomplete)
    if len(table) == 0:
        raise RecordsError(f"{source}: no SUCCESS, PARTIAL or FAILURE trial")
    return table


def data_files(path: str | os.PathLike[str] | None = None) -> list[Path]:
    """The files a source consists of (for provenance hashes).

    :raises RecordsError: as :func:`source_kind`.
    """
    source = _default_data_dir() if path is None else Path(path)
    kind = source_kind(source)
    if source.is_file():
        return [source]
    if kind is SourceKind.CAMPAIGN:
        return [source / RESULTS_FILE]
    if kind is SourceKind.BAG:
        return sorted(p for p in source.iterdir()
                      if p.suffix in BAG_SUFFIXES or p.name == METADATA_FILE)
    return [paper_file(source, p) for p in PEGS if paper_file(source, p).is_file()]
