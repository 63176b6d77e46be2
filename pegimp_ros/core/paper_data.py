"""Reading the authors' published data files (``parameters_<peg>.txt``).

Format: tab separated, CRLF, a header ``k_x k_y k_z k_A k_B k_C damp_t damp_r success
partialSuccess`` with a trailing tab, numbers as Java ``Double.toString``, labels
``true``/``false``.
The data are never part of this project: they are read from a directory given by the user,
the ``PEGIMP_DATA_DIR`` environment variable, or ``../shared/data/impedance_classification``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import AUTHORS_COLUMNS, PEG_FILE_STEMS, PEGS, validate_peg

DATA_DIR_ENV: Final = "PEGIMP_DATA_DIR"
_HEADER: Final = AUTHORS_COLUMNS + ("success", "partialSuccess")


class PaperDataError(PegimpError, ValueError):
    """A data file that is not in the authors' format, or a missing data directory."""


@dataclass(frozen=True)
class PaperTrials:
    """Trials of one or more pegs: ``x`` (n, 8) canonical order, labels and peg per row."""

    x: np.ndarray
    success: np.ndarray
    partial: np.ndarray
    peg: np.ndarray
    #: Trials of the source left out because their wrench data was incomplete.
    excluded_incomplete: int = 0

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def select(self, mask: np.ndarray) -> PaperTrials:
        return PaperTrials(self.x[mask], self.success[mask], self.partial[mask], self.peg[mask])

    @staticmethod
    def concatenate(parts: Iterable[PaperTrials]) -> PaperTrials:
        parts = list(parts)
        if not parts:
            return PaperTrials(np.zeros((0, 8)), np.zeros(0, bool), np.zeros(0, bool),
                               np.zeros(0, dtype="<U8"))
        return PaperTrials(
            np.concatenate([p.x for p in parts]),
            np.concatenate([p.success for p in parts]),
            np.concatenate([p.partial for p in parts]),
            np.concatenate([p.peg for p in parts]),
            sum(p.excluded_incomplete for p in parts),
        )


def default_data_dir() -> Path | None:
    """The data directory from ``PEGIMP_DATA_DIR``, else the shared default when it exists."""
    env = os.environ.get(DATA_DIR_ENV)
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent.parent / "shared" / "data" / "impedance_classification"
        if candidate.is_dir():
            return candidate
    candidate = Path.cwd().parent / "shared" / "data" / "impedance_classification"
    return candidate if candidate.is_dir() else None


def resolve_data_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """Return an existing data directory or raise a clear error saying how to provide one."""
    directory = Path(path) if path is not None else default_data_dir()
    if directory is None:
        raise PaperDataError(
            f"no data directory: pass one or set {DATA_DIR_ENV} to the folder holding "
            "parameters_<peg>.txt")
    if not directory.is_dir():
        raise PaperDataError(f"data directory {directory} does not exist")
    return directory


def peg_from_filename(path: str | os.PathLike[str]) -> str:
    """Map ``parameters_hex.txt`` to ``hexagon`` and so on."""
    stem = Path(path).stem
    name = stem.removeprefix("parameters_")
    for peg, file_stem in PEG_FILE_STEMS.items():
        if name in (peg, file_stem):
            return peg
    raise PaperDataError(
        f"cannot tell the peg from file name {Path(path).name!r}; expected parameters_<peg>.txt "
        f"with peg one of {', '.join(PEG_FILE_STEMS.values())} (or give the peg explicitly)")


def _parse_bool(text: str, path: Path, line_number: int) -> bool:
    if text == "true":
        return True
    if text == "false":
        return False
    raise PaperDataError(f"{path}:{line_number}: expected true/false, got {text!r}")


def read_paper_file(path: str | os.PathLike[str], peg: str | None = None) -> PaperTrials:
    """Read one authors' data file; the peg comes from the file name unless given."""
    path = Path(path)
    peg = validate_peg(peg) if peg is not None else peg_from_filename(path)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise PaperDataError(f"cannot read {path}: {error}") from error
    if not lines:
        raise PaperDataError(f"{path} is empty")
    header = tuple(field for field in lines[0].split("\t") if field != "")
    if header != _HEADER:
        raise PaperDataError(
            f"{path}: header {header} is not the authors' format {_HEADER}")
    x = np.empty((len(lines) - 1, 8))
    success = np.empty(len(lines) - 1, dtype=bool)
    partial = np.empty(len(lines) - 1, dtype=bool)
    count = 0
    for line_number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.rstrip("\t").split("\t")
        if len(fields) != 10:
            raise PaperDataError(f"{path}:{line_number}: expected 10 fields, got {len(fields)}")
        try:
            x[count] = [float(v) for v in fields[:8]]
        except ValueError as error:
            raise PaperDataError(f"{path}:{line_number}: {error}") from error
        success[count] = _parse_bool(fields[8], path, line_number)
        partial[count] = _parse_bool(fields[9], path, line_number)
        count += 1
    return PaperTrials(x[:count], success[:count], partial[:count],
                       np.full(count, peg, dtype="<U8"))


def paper_file(directory: str | os.PathLike[str], peg: str) -> Path:
    """Path of the authors' file for ``peg`` inside ``directory``."""
    return Path(directory) / f"parameters_{PEG_FILE_STEMS[validate_peg(peg)]}.txt"


def read_paper_directory(directory: str | os.PathLike[str] | None = None,
                         pegs: Iterable[str] = PEGS) -> PaperTrials:
    """Read the files of ``pegs`` (all four by default) from a data directory."""
    root = resolve_data_dir(directory)
    parts = []
    for peg in pegs:
        path = paper_file(root, peg)
        if not path.is_file():
            raise PaperDataError(f"{path} not found")
        parts.append(read_paper_file(path, peg))
    return PaperTrials.concatenate(parts)


def write_paper_file(path: str | os.PathLike[str], x: np.ndarray, success: np.ndarray,
                     partial: np.ndarray) -> None:
    """Write trials in the authors' format (header with trailing tab, CRLF, Java numbers)."""
    with open(path, "w", encoding="ascii", newline="") as handle:
        handle.write("\t".join(_HEADER) + "\t\r\n")
        for row, ok, part in zip(np.asarray(x), success, partial):
            numbers = "\t".join(repr(float(v)) for v in row)
            handle.write(f"{numbers}\t{str(bool(ok)).lower()}\t{str(bool(part)).lower()}\r\n")
