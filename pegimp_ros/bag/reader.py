"""Reading our (and rosbag2's) MCAP bags: topics, summary and messages in time order."""

from __future__ import annotations

import heapq
import re
from collections.abc import Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Schema

from pegimp_ros.bag.check import ChunkDamage, FileCheck, check_file, damage_hint, read_summary
from pegimp_ros.bag.errors import NotABagError
from pegimp_ros.bag.metadata import METADATA_FILE
from pegimp_ros.bag.msgdef import MessageDefinition
from pegimp_ros.bag.qos import QosError, QosProfile, parse_qos_profiles

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
_INDEX: Final = re.compile(r"_(\d+)\.mcap$")


@dataclass(frozen=True)
class BagTopic:
    """A recorded topic with everything needed to write or publish it again."""

    name: str
    type: str
    qos_profiles: tuple[QosProfile, ...]
    type_hash: str
    definition: MessageDefinition
    message_count: int


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: raw CDR bytes with both times in ns."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def storage_files(path: str | Path) -> list[Path]:
    """Return the MCAP files of a bag directory (by split index) or the single file given.

    :raises NotABagError: no such path, or no .mcap file in it.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise NotABagError(f"{path} does not exist")
    files = [p for p in path.glob("*.mcap") if p.is_file()]
    if not files:
        raise NotABagError(f"{path} is not a bag: no .mcap file in it")

    def key(p: Path) -> tuple[int, str]:
        match = _INDEX.search(p.name)
        return (int(match.group(1)) if match else -1, p.name)

    return sorted(files, key=key)


def is_complete(path: Path) -> bool:
    """Tell whether an MCAP file was finished (ends with the MCAP magic)."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise NotABagError(f"{path} is not an MCAP file")
            stream.seek(0, 2)
            if stream.tell() < 2 * len(MCAP_MAGIC):
                return False
            stream.seek(-len(MCAP_MAGIC), 2)
            tail = stream.read(len(MCAP_MAGIC))
    except OSError as error:
        raise NotABagError(f"cannot read {path}: {error.strerror}") from error
    return tail == MCAP_MAGIC


def _topic(schema: Schema | None, channel: Channel, count: int) -> BagTopic:
    if schema is None:
        raise NotABagError(f"channel {channel.topic} has no schema; it cannot be decoded")
    try:
        qos = tuple(parse_qos_profiles(channel.metadata.get("offered_qos_profiles", "")))
    except QosError as error:
        raise NotABagError(f"topic {channel.topic}: {error}") from error
    return BagTopic(channel.topic, schema.name, qos, channel.metadata.get("topic_type_hash", ""),
                    MessageDefinition(schema.name, schema.encoding, schema.data.decode("utf-8")),
                    count)


class BagReader:
    """Open every file of a bag; read topics and messages (merged in log-time order).

    :raises NotABagError: not a bag, or a file that was never finished (run recovery).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.files = storage_files(self.path)
        self._stack = ExitStack()
        self._readers: list[McapReader] = []
        try:
            for file in self.files:
                if not is_complete(file):
                    raise NotABagError(
                        f"{file} was not closed properly (recording killed?); run "
                        f"`pegimp bag recover {file.parent}` first")
                stream = self._stack.enter_context(open(file, "rb"))  # noqa: SIM115 - the stack closes it
                reader = make_reader(stream, validate_crcs=True)
                try:
                    header = reader.get_header()
                except (McapError, ValueError, EOFError) as error:
                    raise NotABagError(f"{file} is not a readable MCAP file: {error}") from error
                try:
                    summary = read_summary(stream)
                    reader.get_summary()
                except (ChunkDamage, McapError, ValueError, EOFError) as error:
                    raise NotABagError(
                        f"{file}: the summary (index) is damaged: {error}; "
                        f"{damage_hint(file.parent)}") from error
                if header.profile != "ros2":
                    raise NotABagError(f"{file} is MCAP with profile {header.profile!r}, not ros2")
                if summary is None:
                    raise NotABagError(f"{file} has no summary; run "
                                       f"`pegimp bag recover {file.parent}`")
                self._readers.append(reader)
        except BaseException:
            self._stack.close()
            raise
        self.topics = self._collect_topics()

    def _collect_topics(self) -> dict[str, BagTopic]:
        topics: dict[str, BagTopic] = {}
        counts: dict[str, int] = {}
        for reader in self._readers:
            summary = reader.get_summary()
            assert summary is not None
            statistics = summary.statistics
            for channel_id, channel in summary.channels.items():
                count = statistics.channel_message_counts.get(channel_id, 0) if statistics else 0
                counts[channel.topic] = counts.get(channel.topic, 0) + count
                if channel.topic in topics:
                    continue
                topics[channel.topic] = _topic(summary.schemas.get(channel.schema_id), channel, 0)
        return {name: BagTopic(t.name, t.type, t.qos_profiles, t.type_hash, t.definition,
                               counts[name]) for name, t in topics.items()}

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    def time_range(self) -> tuple[int, int]:
        """Return the first and last log time (ns); (0, 0) for an empty bag."""
        starts, ends = [], []
        for reader in self._readers:
            summary = reader.get_summary()
            if summary and summary.statistics and summary.statistics.message_count:
                starts.append(summary.statistics.message_start_time)
                ends.append(summary.statistics.message_end_time)
        return (min(starts), max(ends)) if starts else (0, 0)

    def check(self) -> list[FileCheck]:
        """Check every chunk of every file (:func:`pegimp_ros.bag.check.check_file`); the files
        with damage, with each damaged chunk named."""
        return [check for check in (check_file(f) for f in self.files) if not check.ok]

    def damage_error(self) -> NotABagError | None:
        """A one-line error naming the first damaged chunk, with what to run; None if sound."""
        damaged = self.check()
        if not damaged:
            return None
        directory = self.path if self.path.is_dir() else self.path.parent
        return NotABagError(f"{self.path} is damaged: {damaged[0].describe()}; "
                            f"{damage_hint(directory)}")

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Yield messages of ``topics`` (all by default) in log-time order across files.

        Chunk CRCs are checked as chunks are read; a damaged chunk raises a NotABagError
        naming it (chunks without a CRC are checked by :meth:`check` only).
        """
        wanted = list(topics) if topics is not None else None

        def one(reader: McapReader) -> Iterator[tuple[int, int, BagMessage]]:
            for index, (_, channel, message) in enumerate(
                    reader.iter_messages(topics=wanted, log_time_order=True)):
                yield (message.log_time, index, BagMessage(
                    channel.topic, message.log_time, message.publish_time, bytes(message.data)))

        try:
            for _, _, message in heapq.merge(*(one(r) for r in self._readers),
                                             key=lambda item: (item[0], item[1])):
                yield message
        except (McapError, ValueError, EOFError) as error:
            raise self.damage_error() or NotABagError(
                f"{self.path}: damaged data: {error}") from error

    def close(self) -> None:
        """Close the files; idempotent."""
        self._stack.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def has_metadata(directory: Path) -> bool:
    """Tell whether a bag directory has its metadata.yaml."""
    return (directory / METADATA_FILE).is_file()
