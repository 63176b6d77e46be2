"""Trial records from bags: every ``pegimp_msgs/msg/TrialResult`` on any topic, read with rosbags.

Types come from the definitions embedded in the bag (the installed ``pegimp_msgs`` for a bag
without them); messages are taken in the bag's time order (ties keep the recorded order). A
bag directory without metadata.yaml (left by a killed recording) is read from its finished
MCAP files; an MCAP file that was never finished, or one with a damaged chunk, is an error
naming the chunk and ``pegimp bag recover``.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final, Protocol, cast

from pegimp_ros.bag.check import check_file, damage_hint
from pegimp_ros.bag.errors import NotABagError
from pegimp_ros.bag.metadata import METADATA_FILE
from pegimp_ros.bag.reader import is_complete, storage_files
from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE
from pegimp_ros.records.errors import RecordsError
from pegimp_ros.records.table import TrialRecord, TrialTable, tabulate

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: Storage files of a rosbag2 bag.
BAG_SUFFIXES: Final = (".mcap", ".db3")


class TrialResultFields(Protocol):
    """The fields of a ``TrialResult`` read back from a bag (rosbags builds its class at run
    time from the definition in the bag; ``parameters`` has one float per parameter name)."""

    campaign_id: str
    trial_id: int
    peg: str
    outcome: int
    parameters: object
    final_z_m: float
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


def bag_sources(path: Path) -> list[Path]:
    """What to open for a bag: the directory, or its MCAP files when metadata.yaml is missing.

    :raises RecordsError: for an MCAP file that was never finished or has a damaged chunk
        (CRC, decompression, index: :mod:`pegimp_ros.bag.check`), naming the chunk and the
        ``pegimp bag recover`` command that repairs its bag directory.
    """
    try:
        files = [f for f in storage_files(path) if f.suffix == ".mcap"]
    except NotABagError as error:
        if path.is_dir() and ((path / METADATA_FILE).is_file() or any(path.glob("*.db3"))):
            return [path] if (path / METADATA_FILE).is_file() else sorted(path.glob("*.db3"))
        raise RecordsError(str(error)) from error
    for file in files:
        try:
            complete = is_complete(file)
        except NotABagError as error:
            raise RecordsError(str(error)) from error
        if not complete:
            raise RecordsError(
                f"{file} was not closed properly (recording killed?); repair it with "
                f"`pegimp bag recover {file.parent}`, then read {path} again")
        try:
            check = check_file(file)
        except NotABagError as error:
            raise RecordsError(str(error)) from error
        if not check.ok:
            raise RecordsError(f"{path} is damaged: {check.describe()}; "
                               f"{damage_hint(file.parent)}")
    if path.is_file() or (path / METADATA_FILE).is_file():
        return [path]
    return files


def _record(msg: TrialResultFields, topic: str) -> TrialRecord:
    return TrialRecord(
        str(msg.campaign_id), int(msg.trial_id), str(msg.peg),
        tuple(float(getattr(msg.parameters, name)) for name in PARAMETER_NAMES),
        int(msg.outcome), float(getattr(msg, "final_z_m", math.nan)),
        int(getattr(msg, "wrench_samples", -1)), int(getattr(msg, "wrench_samples_expected", -1)),
        f"{topic} trial {msg.trial_id}")


def read_bag_records(paths: Path | Sequence[Path]) -> list[TrialRecord]:
    """Every TrialResult of one or more bags (directories or .mcap files), in time order.

    :raises RecordsError: when a bag cannot be opened or holds no TrialResult topic.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    paths = [paths] if isinstance(paths, Path) else list(paths)
    sources = [source for path in paths for source in bag_sources(path)]
    names = ", ".join(map(str, paths))
    records = []
    try:
        with AnyReader(sources, default_typestore=pegimp_typestore()) as reader:
            connections = [c for c in reader.connections if c.msgtype == TRIAL_RESULT_TYPE]
            if not connections:
                types = sorted({c.msgtype for c in reader.connections})
                raise RecordsError(f"{names} has no {TRIAL_RESULT_TYPE} topic (types: "
                                   f"{', '.join(types) or '-'})")
            for connection, _, raw in reader.messages(connections=connections):
                msg = cast(TrialResultFields, reader.deserialize(raw, connection.msgtype))
                records.append(_record(msg, f"{names} {connection.topic}"))
    except (AnyReaderError, ReaderError, OSError) as error:
        raise RecordsError(f"cannot read bag {names}: {error}") from error
    return records


def read_bag(paths: Path | Iterable[Path], exclude_incomplete: bool = False) -> TrialTable:
    """The trial table of one or more bags (see :func:`read_bag_records` and the one rule)."""
    return tabulate(read_bag_records(paths if isinstance(paths, Path) else list(paths)),
                    exclude_incomplete)
