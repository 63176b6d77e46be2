"""Rebuild a bag from what can be read: a killed recording, or a file with damaged chunks.

A killed writer leaves an MCAP file without summary, footer and end magic (and no
metadata.yaml). Such a file is read linearly, record by record, up to its torn end. A finished
file whose chunks fail their check (:mod:`pegimp_ros.bag.check`: CRC, decompression, index) is
read chunk by chunk through its index, skipping the damaged ones; one whose summary is damaged
is read linearly. Either way every schema, channel, metadata record and message of every sound
chunk is copied into a new, indexed file of the same name (with chunk CRCs); the original is
kept beside it as ``<name>.mcap.orig`` and the chunks left out are reported. Then
metadata.yaml (version 9) is written from all files of the bag.
"""

from __future__ import annotations

import dataclasses
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from pegimp_ros.bag.check import (
    DECODE_ERRORS,
    ChunkDamage,
    DamagedChunk,
    FileCheck,
    check_file,
    check_records,
    damaged_chunk,
    decode_chunk,
    format_time,
    parse_chunk,
    parse_messages,
    read_record,
    read_summary,
    verify_chunk,
)
from pegimp_ros.bag.errors import BagError, NotABagError
from pegimp_ros.bag.metadata import (
    BagInfo,
    FileInfo,
    TopicInfo,
    serialized_metadata,
    write_metadata_file,
)
from pegimp_ros.bag.reader import MCAP_MAGIC, BagReader, is_complete, storage_files
from pegimp_ros.bag.writer import DEFAULT_CHUNK_SIZE, LIBRARY

BACKUP_SUFFIX: Final = ".orig"
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 0x06, 0x07, 0x0C, 0x0F


@dataclass
class FileRecovery:
    """What recovery did with one storage file."""

    path: Path
    messages: int
    was_complete: bool
    backup: Path | None = None
    stopped_by: str = ""
    #: chunks left out because they failed their check
    lost: list[DamagedChunk] = field(default_factory=list)

    @property
    def lost_messages(self) -> int | None:
        """Messages in the chunks left out; None when a chunk's count is unknown."""
        counts = [chunk.messages for chunk in self.lost]
        return None if None in counts else sum(c for c in counts if c is not None)

    def describe_loss(self) -> str:
        """How many messages of which time range were lost, or ""."""
        if not self.lost:
            return ""
        count = self.lost_messages
        messages = ("an unknown number of messages" if count is None
                    else f"{count} message{'' if count == 1 else 's'}")
        start = min(chunk.start_ns for chunk in self.lost)
        end = max(chunk.end_ns for chunk in self.lost)
        chunks = len(self.lost)
        return (f"{chunks} damaged chunk{'' if chunks == 1 else 's'} left out: {messages} "
                f"lost, logged {format_time(start)} to {format_time(end)}")


@dataclass
class RecoveryReport:
    """The outcome of :func:`recover_bag`."""

    directory: Path
    files: list[FileRecovery] = field(default_factory=list)

    @property
    def messages(self) -> int:
        return sum(f.messages for f in self.files)


def _new_writer(stream: IO[bytes]) -> Writer:
    writer = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD,
                    index_types=IndexType.ALL, enable_crcs=True)
    writer.start(profile="ros2", library=LIBRARY)
    return writer


class _Copier:
    """Schemas, channels and messages into a new file, with the source's ids mapped."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.messages = 0

    def add(self, record: object) -> None:
        if isinstance(record, Schema):
            if record.id not in self.schema_ids:
                self.schema_ids[record.id] = self.writer.register_schema(
                    record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            if record.id not in self.channel_ids and record.schema_id in self.schema_ids:
                self.channel_ids[record.id] = self.writer.register_channel(
                    record.topic, record.message_encoding, self.schema_ids[record.schema_id],
                    dict(record.metadata))
        elif isinstance(record, Message):
            channel = self.channel_ids.get(record.channel_id)
            if channel is not None:
                self.writer.add_message(channel, record.log_time, record.data,
                                        record.publish_time, record.sequence)
                self.messages += 1


def _salvage(source: Path, target: Path) -> tuple[int, list[DamagedChunk]]:
    """Copy the sound chunks of a finished ``source`` (read through its index) to ``target``."""
    lost: list[DamagedChunk] = []
    with open(source, "rb") as stream_in, open(target, "xb") as stream_out:
        summary = read_summary(stream_in)
        assert summary is not None, "a file without summary is rebuilt linearly"
        copier = _Copier(_new_writer(stream_out))
        for schema in summary.schemas.values():
            copier.add(schema)
        for channel in summary.channels.values():
            copier.add(channel)
        for position, index in enumerate(summary.chunk_indexes):
            try:
                records = parse_messages(verify_chunk(stream_in, index, summary.channels))
            except ChunkDamage as error:
                lost.append(damaged_chunk(source, stream_in, summary, position, str(error)))
                continue
            for record in records:
                copier.add(record)
        for metadata in summary.metadata_indexes:
            try:
                opcode, body = read_record(stream_in, metadata.offset)
                record = Metadata.read(ReadDataStream(io.BytesIO(body)))
            except ChunkDamage:
                continue
            except DECODE_ERRORS:
                continue
            if opcode == _OP_METADATA and record.name != "rosbag2":
                copier.writer.add_metadata(record.name, dict(record.metadata))
        copier.writer.finish()
    return copier.messages, lost


def _rebuild(source: Path, target: Path) -> tuple[int, str, list[DamagedChunk]]:
    """Copy the sound records of ``source``, read linearly up to its end, into ``target``."""
    stopped_by = ""
    lost: list[DamagedChunk] = []
    pending_metadata: list[Metadata] = []
    with open(source, "rb") as stream_in, open(target, "xb") as stream_out:
        copier = _Copier(_new_writer(stream_out))
        size = stream_in.seek(0, io.SEEK_END)
        offset, chunks, counting = len(MCAP_MAGIC), 0, False
        while offset < size:
            try:
                opcode, body = read_record(stream_in, offset)
            except ChunkDamage as error:
                stopped_by = f"at byte {offset}: {error}"
                break
            record_offset, offset = offset, offset + 9 + len(body)
            if opcode == _OP_MESSAGE_INDEX and counting:  # the lost chunk's message index
                lost[-1] = _count_index(lost[-1], body)
                continue
            counting = False
            if opcode == _OP_DATA_END:
                break
            if opcode == _OP_CHUNK:
                chunks += 1
                try:
                    _copy_chunk(copier, body)
                except ChunkDamage as error:
                    lost.append(_lost_chunk(source, chunks - 1, record_offset, body, str(error)))
                    counting = True
                continue
            try:
                record = _plain_record(opcode, body)
            except DECODE_ERRORS as error:
                stopped_by = f"at byte {record_offset}: {type(error).__name__} {error}".strip()
                break
            if isinstance(record, Metadata):
                if record.name != "rosbag2":
                    pending_metadata.append(record)
            elif record is not None:
                copier.add(record)
        for metadata in pending_metadata:
            copier.writer.add_metadata(metadata.name, dict(metadata.metadata))
        copier.writer.finish()
    return copier.messages, stopped_by, lost


def _copy_chunk(copier: _Copier, body: bytes) -> None:
    header = parse_chunk(body)
    data = decode_chunk(header)
    if not header.crc:
        check_records(data, header.start_ns, header.end_ns, set(copier.channel_ids))
    for record in parse_messages(data):
        copier.add(record)


def _lost_chunk(source: Path, position: int, offset: int, body: bytes,
                reason: str) -> DamagedChunk:
    """A damaged chunk met while reading linearly (its messages counted from the message index
    records that follow it)."""
    try:
        start, end = struct.unpack_from("<QQ", body)
    except struct.error:
        start = end = 0
    return DamagedChunk(source, position, None, offset, 9 + len(body), start, end, (),
                        0, reason)


def _count_index(chunk: DamagedChunk, body: bytes) -> DamagedChunk:
    try:
        _, length = struct.unpack_from("<HI", body)
    except struct.error:
        return dataclasses.replace(chunk, messages=None)
    count = None if chunk.messages is None else chunk.messages + length // 16
    return dataclasses.replace(chunk, messages=count)


def _plain_record(opcode: int, body: bytes) -> Schema | Channel | Message | Metadata | None:
    """A record outside chunks that recovery copies (others are rebuilt or not needed)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == 0x03:
        return Schema.read(stream)
    if opcode == 0x04:
        return Channel.read(stream)
    if opcode == 0x05:
        return Message.read(stream, len(body))
    if opcode == _OP_METADATA:
        return Metadata.read(stream)
    return None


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
        copier = _Copier(_new_writer(stream_out))
        for record in StreamReader(stream_in).records:
            if isinstance(record, Metadata):
                if record.name != "rosbag2":
                    copier.writer.add_metadata(record.name, dict(record.metadata))
            else:
                copier.add(record)
        copier.writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(info)})
        copier.writer.finish()
    temporary.replace(path)


def _needs_rebuild(path: Path) -> FileCheck | None:
    """None for a sound finished file; else what is wrong (no chunks named for a torn file)."""
    if not is_complete(path):
        return FileCheck(path, summary_damage="the file was never finished")
    check = check_file(path)
    return None if check.ok else check


def recover_bag(directory: str | Path) -> RecoveryReport:
    """Rebuild every unfinished or damaged MCAP file of ``directory``; write its metadata.yaml.

    A file that was never finished, or whose summary is damaged, is read linearly; a finished
    one with damaged chunks through its index. Damaged chunks are left out and reported.

    :raises NotABagError: not a bag directory.
    :raises BagError: a backup exists already or a file cannot be written.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise NotABagError(f"{directory} is not a bag directory")
    report = RecoveryReport(directory)
    rebuilt: list[Path] = []
    for path in storage_files(directory):
        problem = _needs_rebuild(path)
        if problem is None:
            report.files.append(FileRecovery(path, -1, True))
            continue
        backup = path.with_name(path.name + BACKUP_SUFFIX)
        if backup.exists():
            raise BagError(f"{backup} exists already; move it away before recovering again")
        path.rename(backup)
        try:
            if problem.summary_damage:
                count, stopped_by, lost = _rebuild(backup, path)
            else:
                (count, lost), stopped_by = _salvage(backup, path), ""
        except BaseException:
            path.unlink(missing_ok=True)
            backup.rename(path)
            raise
        lost = [dataclasses.replace(chunk, file=path) for chunk in lost]
        report.files.append(FileRecovery(path, count, False, backup, stopped_by, lost))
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
