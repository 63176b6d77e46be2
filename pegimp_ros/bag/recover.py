"""Rebuild a bag whose recording was killed: every complete message, indexed, with metadata.

A killed writer leaves an MCAP file without summary, footer and end magic (and no
metadata.yaml). Each such file is read linearly with ``mcap.stream_reader.StreamReader`` up to
its torn end; every complete schema, channel, metadata record and message is copied into a new,
indexed file of the same name; the original is kept beside it as ``<name>.mcap.orig``. Then
metadata.yaml (version 9) is written from all files of the bag.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from pegimp_ros.bag.errors import BagError, NotABagError
from pegimp_ros.bag.metadata import (
    BagInfo,
    FileInfo,
    TopicInfo,
    serialized_metadata,
    write_metadata_file,
)
from pegimp_ros.bag.reader import BagReader, is_complete, storage_files
from pegimp_ros.bag.writer import DEFAULT_CHUNK_SIZE, LIBRARY

BACKUP_SUFFIX: Final = ".orig"
try:  # the errors a torn chunk can raise while it is decompressed
    import zstandard
    _DECOMPRESS_ERRORS: tuple[type[BaseException], ...] = (zstandard.ZstdError,)
except ImportError:  # pragma: no cover - zstandard ships with mcap
    _DECOMPRESS_ERRORS = ()
_TORN: Final[tuple[type[BaseException], ...]] = (
    McapError, EOFError, struct.error, ValueError, UnicodeDecodeError, *_DECOMPRESS_ERRORS)


@dataclass
class FileRecovery:
    """What recovery did with one storage file."""

    path: Path
    messages: int
    was_complete: bool
    backup: Path | None = None
    stopped_by: str = ""


@dataclass
class RecoveryReport:
    """The outcome of :func:`recover_bag`."""

    directory: Path
    files: list[FileRecovery] = field(default_factory=list)

    @property
    def messages(self) -> int:
        return sum(f.messages for f in self.files)


def _rebuild(source: Path, target: Path) -> tuple[int, str]:
    """Copy complete records of a torn MCAP ``source`` into a finished ``target``."""
    count = 0
    stopped_by = ""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    pending_metadata: list[Metadata] = []
    with open(source, "rb") as stream_in, open(target, "xb") as stream_out:
        writer = Writer(stream_out, chunk_size=DEFAULT_CHUNK_SIZE,
                        compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                        enable_crcs=False)
        writer.start(profile="ros2", library=LIBRARY)
        try:
            for record in StreamReader(stream_in, skip_magic=False).records:
                if isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(
                            record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    if record.id not in channel_ids and record.schema_id in schema_ids:
                        channel_ids[record.id] = writer.register_channel(
                            record.topic, record.message_encoding,
                            schema_ids[record.schema_id], dict(record.metadata))
                elif isinstance(record, Message):
                    channel = channel_ids.get(record.channel_id)
                    if channel is not None:
                        writer.add_message(channel, record.log_time, record.data,
                                           record.publish_time, record.sequence)
                        count += 1
                elif isinstance(record, Metadata) and record.name != "rosbag2":
                    pending_metadata.append(record)
        except _TORN as error:
            stopped_by = f"{type(error).__name__} {error}".strip()
        for metadata in pending_metadata:
            writer.add_metadata(metadata.name, dict(metadata.metadata))
        writer.finish()
    return count, stopped_by


def _bag_info(directory: Path) -> BagInfo:
    topics: dict[str, TopicInfo] = {}
    files: list[FileInfo] = []
    with BagReader(directory) as reader:
        for path, mcap in zip(reader.files, reader._readers):
            summary = mcap.get_summary()
            assert summary is not None
            stats = summary.statistics
            info = FileInfo(path.name)
            if stats and stats.message_count:
                info.message_count = stats.message_count
                info.start_ns, info.end_ns = stats.message_start_time, stats.message_end_time
            files.append(info)
        for name, topic in reader.topics.items():
            topics[name] = TopicInfo(name, topic.type, list(topic.qos_profiles), topic.type_hash,
                                     message_count=topic.message_count)
    return BagInfo(list(topics.values()), files)


def _add_rosbag2_record(path: Path, info: BagInfo) -> None:
    """Rewrite a just-rebuilt file so that it carries the final ``rosbag2`` record."""
    temporary = path.with_suffix(".mcap.tmp")
    with open(path, "rb") as stream_in, open(temporary, "wb") as stream_out:
        writer = Writer(stream_out, chunk_size=DEFAULT_CHUNK_SIZE,
                        compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                        enable_crcs=False)
        writer.start(profile="ros2", library=LIBRARY)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for record in StreamReader(stream_in).records:
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                               record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids[record.schema_id],
                    dict(record.metadata))
            elif isinstance(record, Message):
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
            elif isinstance(record, Metadata) and record.name != "rosbag2":
                writer.add_metadata(record.name, dict(record.metadata))
        writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(info)})
        writer.finish()
    temporary.replace(path)


def recover_bag(directory: str | Path) -> RecoveryReport:
    """Rebuild every unfinished MCAP file of ``directory`` and write its metadata.yaml.

    :raises NotABagError: not a bag directory.
    :raises BagError: a backup exists already or a file cannot be written.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise NotABagError(f"{directory} is not a bag directory")
    report = RecoveryReport(directory)
    rebuilt: list[Path] = []
    for path in storage_files(directory):
        if is_complete(path):
            report.files.append(FileRecovery(path, -1, True))
            continue
        backup = path.with_name(path.name + BACKUP_SUFFIX)
        if backup.exists():
            raise BagError(f"{backup} exists already; move it away before recovering again")
        path.rename(backup)
        try:
            count, stopped_by = _rebuild(backup, path)
        except BaseException:
            path.unlink(missing_ok=True)
            backup.rename(path)
            raise
        report.files.append(FileRecovery(path, count, False, backup, stopped_by))
        rebuilt.append(path)
    try:
        info = _bag_info(directory)
    except NotABagError as error:
        raise BagError(f"recovered files are not readable: {error}") from error
    for path in rebuilt:
        _add_rosbag2_record(path, info)
    counts = {f.path: f.message_count for f in info.files}
    for item in report.files:
        item.messages = counts.get(item.path.name, item.messages)
    write_metadata_file(directory, info)
    return report
