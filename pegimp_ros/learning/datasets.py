"""Training data: the authors' text files and our own bags of ``pegimp_msgs/msg/TrialResult``.

Both sources give a :class:`~pegimp_ros.core.paper_data.PaperTrials`: parameters ``x`` (n, 8)
in canonical order, a peg name, a ``success`` flag and a ``partial`` flag (success or partial
success) per row. In bags, ABORTED and REJECTED trials carry no outcome and are dropped.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Final, Protocol, cast

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEG_FILE_STEMS, PEGS, validate_peg
from pegimp_ros.core.paper_data import (
    PaperDataError,
    PaperTrials,
    paper_file,
    read_paper_file,
    resolve_data_dir,
)

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

TRIAL_RESULT_TYPE: Final = "pegimp_msgs/msg/TrialResult"
#: Outcome constants of ``pegimp_msgs/msg/TrialResult``.
SUCCESS: Final = 1
PARTIAL: Final = 2
FAILURE: Final = 3
ABORTED: Final = 4
REJECTED: Final = 5
_BAG_SUFFIXES: Final = (".mcap", ".db3")


class DatasetError(PegimpError, ValueError):
    """Training data that cannot be read or holds no usable trials."""


class TrialResultFields(Protocol):
    """The fields of a ``TrialResult`` read back from a bag (rosbags builds its class at run
    time from the definition in the bag; ``parameters`` has one float per parameter name)."""

    campaign_id: str
    trial_id: int
    peg: str
    outcome: int
    parameters: object
    wrench_samples: int
    wrench_samples_expected: int


def _msg_directory() -> Path | None:
    """Where the ``pegimp_msgs`` message definitions are, installed or in the source tree."""
    candidates = []
    prefix = os.environ.get("AMENT_PREFIX_PATH", "")
    candidates += [Path(p) / "share" / "pegimp_msgs" / "msg" for p in prefix.split(os.pathsep) if p]
    candidates.append(Path(sys.prefix) / "share" / "pegimp_msgs" / "msg")
    candidates.append(Path(__file__).resolve().parents[2] / "pegimp_msgs" / "msg")
    for candidate in candidates:
        if (candidate / "TrialResult.msg").is_file():
            return candidate
    return None


def pegimp_typestore() -> Typestore:
    """A Jazzy typestore with the ``pegimp_msgs`` messages registered (for bags without them)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    directory = _msg_directory()
    if directory is not None:
        types: dict = {}
        for path in sorted(directory.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"),
                                            f"pegimp_msgs/msg/{path.stem}"))
        typestore.register(types)
    return typestore


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` looks like a rosbag2 bag (directory with metadata.yaml or bag files)."""
    path = Path(path)
    if path.is_file():
        return path.suffix in _BAG_SUFFIXES
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return True
        # A directory of bag files (no metadata.yaml) and no authors' files.
        return (any(child.suffix in _BAG_SUFFIXES for child in path.iterdir())
                and not any(path.glob("parameters_*.txt")))
    return False


def _expand(path: Path) -> list[Path]:
    """A bag directory without metadata.yaml stands for its bag files."""
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        return sorted(child for child in path.iterdir() if child.suffix in _BAG_SUFFIXES)
    return [path]


def read_bag(paths: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
             exclude_incomplete: bool = False) -> PaperTrials:
    """Read every ``TrialResult`` message, on any topic, from one or more bags.

    A trial that ran again (its first result was not confirmed in time) counts once, with its
    last final outcome, as in the campaign's ``results.csv``. With ``exclude_incomplete``, trials
    whose wrench data is incomplete (samples lost on the way) are left out; their number is in
    the returned trials' ``excluded_incomplete``.

    :raises DatasetError: if a bag cannot be opened or holds no ``TrialResult`` topic.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    bag_paths = [bag for p in paths for bag in _expand(Path(p))]
    latest: dict[tuple[str, int], TrialResultFields] = {}
    try:
        with AnyReader(bag_paths, default_typestore=pegimp_typestore()) as reader:
            connections = [c for c in reader.connections if c.msgtype == TRIAL_RESULT_TYPE]
            if not connections:
                raise DatasetError(
                    f"{', '.join(map(str, bag_paths))}: no topic of type {TRIAL_RESULT_TYPE}")
            for connection, _, raw in reader.messages(connections=connections):
                msg = cast(TrialResultFields, reader.deserialize(raw, connection.msgtype))
                if int(msg.outcome) in (SUCCESS, PARTIAL, FAILURE):
                    latest[(str(msg.campaign_id), int(msg.trial_id))] = msg
    except (AnyReaderError, ReaderError, OSError) as error:
        raise DatasetError(f"cannot read bag {', '.join(map(str, bag_paths))}: {error}") from error
    kept = [msg for msg in latest.values()
            if not (exclude_incomplete and msg.wrench_samples != msg.wrench_samples_expected)]
    return PaperTrials(
        np.asarray([[float(getattr(m.parameters, n)) for n in PARAMETER_NAMES] for m in kept],
                   dtype=np.float64).reshape(-1, 8),
        np.asarray([int(m.outcome) == SUCCESS for m in kept], dtype=bool),
        np.asarray([int(m.outcome) in (SUCCESS, PARTIAL) for m in kept], dtype=bool),
        np.asarray([validate_peg(str(m.peg)) for m in kept], dtype="<U8"),
        excluded_incomplete=len(latest) - len(kept))


def data_files(path: str | os.PathLike[str] | None = None) -> list[Path]:
    """The files a data source consists of (for provenance hashes)."""
    if path is not None and is_bag(path):
        path = Path(path)
        return [path] if path.is_file() else sorted(
            p for p in path.iterdir() if p.suffix in _BAG_SUFFIXES or p.name == "metadata.yaml")
    if path is not None and Path(path).is_file():
        return [Path(path)]
    root = resolve_data_dir(path)
    return [paper_file(root, peg) for peg in PEGS if paper_file(root, peg).is_file()]


def load_trials(path: str | os.PathLike[str] | None = None, peg: str | None = None,
                exclude_incomplete: bool = False) -> PaperTrials:
    """Load training data from a bag, an authors' file or a directory of authors' files.

    ``None`` means the default data directory (``PEGIMP_DATA_DIR`` or the shared folder).
    ``peg`` names the peg of a single authors' file whose name does not tell it.
    ``exclude_incomplete`` leaves out a bag's trials with incomplete wrench data (see
    :func:`read_bag`; the authors' files have no wrench data to lose).

    :raises DatasetError: if nothing usable is found.
    """
    try:
        if path is not None and is_bag(path):
            trials = read_bag(path, exclude_incomplete)
        elif path is not None and Path(path).is_file():
            trials = read_paper_file(path, peg)
        else:
            root = resolve_data_dir(path)
            files = [(p, paper_file(root, p)) for p in PEGS]
            present = [(p, f) for p, f in files if f.is_file()]
            if not present:
                raise DatasetError(
                    f"{root}: no parameters_<peg>.txt files (peg one of "
                    f"{', '.join(PEG_FILE_STEMS.values())}) and no bag")
            trials = PaperTrials.concatenate(read_paper_file(f, p) for p, f in present)
    except PaperDataError as error:
        raise DatasetError(str(error)) from error
    if len(trials) == 0:
        raise DatasetError(f"{path}: no trials with an outcome")
    return trials


def sha256_of(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
