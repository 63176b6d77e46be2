"""Damage inside finished MCAP files: every chunk checked against its index and its CRC.

A finished file whose bytes were overwritten (a disk or copy fault) still ends with the MCAP
magic and usually keeps its summary, so it looks complete. Each chunk is read at the offset its
index gives and checked: record framing, the index's times and sizes, decompression, the CRC of
the uncompressed data (when the writer stored one; ``BagWriter`` does) and, for chunks without
a CRC, the records inside (known channels, log times within the chunk's range, as many messages
as the message index lists). The summary is checked against the footer's CRC when it has one.
A damaged chunk is named by its position, byte offset, topics, time range and message count.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Final

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, ChunkIndex, Message, Schema
from mcap.summary import Summary

from pegimp_ros.bag.errors import NotABagError
from pegimp_ros.core.errors import PegimpError

_RECORD_HEAD: Final = struct.Struct("<BQ")
_CHUNK_HEAD: Final = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, name length
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
_FOOTER: Final = struct.Struct("<BQQQI")  # opcode, length, summary start, offsets start, CRC
_MAGIC_SIZE: Final = 8
#: Larger records are taken as damage (a chunk is about 1 MiB; 4 GiB is mcap's own limit).
_MAX_RECORD: Final = 4 * 2**30
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x03, 0x04, 0x05, 0x06, 0x07
try:
    import zstandard
    _ZSTD_ERRORS: tuple[type[BaseException], ...] = (zstandard.ZstdError,)
except ImportError:  # pragma: no cover - zstandard ships with mcap
    _ZSTD_ERRORS = ()
#: What a damaged chunk can raise while it is decompressed or parsed.
DECODE_ERRORS: Final[tuple[type[BaseException], ...]] = (
    McapError, EOFError, struct.error, ValueError, RuntimeError, *_ZSTD_ERRORS)


class ChunkDamage(PegimpError):
    """One chunk cannot be trusted; the message says why (not a decode error: the checks
    below tell the two apart)."""


def format_time(ns: int) -> str:
    """A log time (ns since the epoch) as ISO 8601 UTC with milliseconds."""
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class DamagedChunk:
    """A chunk of a finished MCAP file that failed its check."""

    file: Path
    index: int  #: position in the file's chunk index, from 0
    chunks: int | None  #: chunks in the file; None when unknown (a file without index)
    offset: int  #: byte offset of the chunk record
    length: int  #: bytes of the chunk record
    start_ns: int
    end_ns: int
    topics: tuple[str, ...]
    messages: int | None  #: messages in the chunk (from its message index), None if unknown
    reason: str

    def describe(self) -> str:
        """One line: which chunk, where, what it held and why it failed."""
        held = "an unknown number of messages" if self.messages is None else (
            f"{self.messages} message{'' if self.messages == 1 else 's'}")
        topics = ", ".join(self.topics) or "unknown topics"
        of = "" if self.chunks is None else f" of {self.chunks}"
        return (f"{self.file.name} chunk {self.index + 1}{of} at byte "
                f"{self.offset} ({self.length} B; {held} on {topics}, "
                f"{format_time(self.start_ns)} to {format_time(self.end_ns)}): {self.reason}")


@dataclass
class FileCheck:
    """The outcome of :func:`check_file`: damaged chunks, or a summary that cannot be trusted."""

    file: Path
    chunks: int = 0
    damaged: list[DamagedChunk] = field(default_factory=list)
    summary_damage: str = ""  #: why the summary (the file's index) is unusable; "" when fine

    @property
    def ok(self) -> bool:
        return not self.damaged and not self.summary_damage

    def describe(self) -> str:
        """One line naming the first problem (and how many more there are)."""
        if self.summary_damage:
            return f"{self.file.name}: the summary (index) is damaged: {self.summary_damage}"
        first = self.damaged[0].describe()
        more = len(self.damaged) - 1
        return first + (f"; {more} more damaged chunk{'' if more == 1 else 's'}" if more else "")


def read_summary(stream: IO[bytes]) -> Summary | None:
    """The summary of a finished MCAP file, checked against the footer's CRC when it has one.

    :raises ChunkDamage: the summary cannot be read or its CRC does not match.
    """
    try:
        stream.seek(-(_FOOTER.size + _MAGIC_SIZE), io.SEEK_END)
        footer_bytes = stream.read(_FOOTER.size)
        opcode, _, summary_start, _, crc = _FOOTER.unpack(footer_bytes)
    except (OSError, struct.error) as error:
        raise ChunkDamage(f"no footer ({error})") from error
    if opcode != 0x02:
        raise ChunkDamage("no footer record before the end magic")
    if crc and summary_start:
        end = stream.seek(0, io.SEEK_END) - _MAGIC_SIZE - _FOOTER.size
        if not 0 < summary_start <= end:
            raise ChunkDamage(f"the footer points at byte {summary_start}, outside the file")
        stream.seek(summary_start)
        data = stream.read(end - summary_start)
        actual = zlib.crc32(footer_bytes[:-4], zlib.crc32(data))
        if actual != crc:
            raise ChunkDamage(f"CRC mismatch (stored {crc:08x}, computed {actual:08x})")
    try:
        stream.seek(0)
        return make_reader(stream).get_summary()
    except DECODE_ERRORS as error:
        raise ChunkDamage(f"{type(error).__name__}: {error}") from error


def _read_exact(stream: IO[bytes], size: int) -> bytes:
    data = stream.read(size)
    if len(data) != size:
        raise ChunkDamage(f"the file ends {size - len(data)} bytes early")
    return data


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return zstandard.decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]
        return bytes(lz4.frame.decompress(data))
    raise ChunkDamage(f"unknown compression {compression!r}")


@dataclass(frozen=True)
class ChunkHeader:
    """The fields of a chunk record before its compressed data."""

    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    compressed: bytes = field(repr=False)


def parse_chunk(body: bytes) -> ChunkHeader:
    """The fields of a chunk record's body.

    :raises ChunkDamage: the body is too short for what its fields say.
    """
    if len(body) < _CHUNK_HEAD.size:
        raise ChunkDamage("the chunk record is too short")
    start, end, size, crc, name_length = _CHUNK_HEAD.unpack_from(body)
    position = _CHUNK_HEAD.size + name_length
    if position + 8 > len(body):
        raise ChunkDamage("the chunk's compression name runs past its record")
    compression = body[_CHUNK_HEAD.size:position].decode("utf-8", errors="replace")
    (compressed_size,) = struct.unpack_from("<Q", body, position)
    position += 8
    if position + compressed_size != len(body):
        raise ChunkDamage(f"compressed size {compressed_size} does not fit the chunk record")
    return ChunkHeader(start, end, size, crc, compression, body[position:])


def decode_chunk(header: ChunkHeader) -> bytes:
    """The uncompressed records of a chunk, checked against its size and CRC (if stored).

    :raises ChunkDamage: decompression fails, or the size or the CRC do not match.
    """
    try:
        data = _decompress(header.compression, header.compressed, header.uncompressed_size)
    except ChunkDamage:
        raise
    except DECODE_ERRORS as error:
        raise ChunkDamage(f"cannot be decompressed ({type(error).__name__}: {error})") from error
    if len(data) != header.uncompressed_size:
        raise ChunkDamage(f"decompresses to {len(data)} bytes, not {header.uncompressed_size}")
    if header.crc:
        actual = zlib.crc32(data)
        if actual != header.crc:
            raise ChunkDamage(f"CRC mismatch (stored {header.crc:08x}, computed {actual:08x})")
    return data


def read_record(stream: IO[bytes], offset: int) -> tuple[int, bytes]:
    """``(opcode, body)`` of the record at ``offset``.

    :raises ChunkDamage: the file ends inside it.
    """
    stream.seek(offset)
    opcode, length = _RECORD_HEAD.unpack(_read_exact(stream, _RECORD_HEAD.size))
    if length > _MAX_RECORD:
        raise ChunkDamage(f"a record at byte {offset} claims {length} bytes")
    return opcode, _read_exact(stream, length)


def chunk_data(stream: IO[bytes], index: ChunkIndex) -> tuple[bytes, bool]:
    """The uncompressed records of the chunk ``index`` points at, and whether a CRC vouched.

    :raises ChunkDamage: framing, sizes, times, decompression or CRC do not match the index.
    """
    offset = index.chunk_start_offset
    stream.seek(offset)
    opcode, length = _RECORD_HEAD.unpack(_read_exact(stream, _RECORD_HEAD.size))
    if opcode != _OP_CHUNK:
        raise ChunkDamage(f"no chunk record at its offset (opcode {opcode:#04x})")
    if _RECORD_HEAD.size + length != index.chunk_length:
        raise ChunkDamage(f"record length {length} does not match the index")
    header = parse_chunk(_read_exact(stream, length))
    if (header.start_ns, header.end_ns, header.uncompressed_size, header.compression,
            len(header.compressed)) != (
            index.message_start_time, index.message_end_time, index.uncompressed_size,
            index.compression, index.compressed_size):
        raise ChunkDamage("times, sizes or compression in the chunk differ from its index")
    return decode_chunk(header), bool(header.crc)


def chunk_records(data: bytes) -> Iterator[tuple[int, bytes]]:
    """``(opcode, body)`` of each record in uncompressed chunk data.

    :raises ChunkDamage: a record runs past the end of the chunk.
    """
    position = 0
    while position < len(data):
        if position + _RECORD_HEAD.size > len(data):
            raise ChunkDamage(f"a record header is cut at byte {position} of the chunk")
        opcode, length = _RECORD_HEAD.unpack_from(data, position)
        position += _RECORD_HEAD.size
        if position + length > len(data):
            raise ChunkDamage(f"a record at byte {position} runs past the end of the chunk")
        yield opcode, data[position:position + length]
        position += length


def check_records(data: bytes, start_ns: int, end_ns: int, channels: set[int],
                  expected: int | None = None) -> None:
    """Check a chunk without CRC record by record (what a CRC would have vouched for).

    ``channels`` are the channel ids known before the chunk; those it defines are added.

    :raises ChunkDamage: a record that a sound chunk cannot hold.
    """
    count = 0
    for opcode, body in chunk_records(data):
        if opcode == _OP_MESSAGE:
            if len(body) < _MESSAGE_HEAD.size:
                raise ChunkDamage("a message record is too short")
            channel, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body)
            if channel not in channels:
                raise ChunkDamage(f"a message names channel {channel}, which the file lacks")
            if not start_ns <= log_time <= end_ns:
                raise ChunkDamage("a message's log time lies outside the chunk's time range")
            count += 1
        elif opcode == _OP_CHANNEL and len(body) >= 2:
            channels.add(struct.unpack_from("<H", body)[0])
        elif opcode != _OP_SCHEMA:
            raise ChunkDamage(f"a record of unexpected opcode {opcode:#04x}")
    if expected is not None and count != expected:
        raise ChunkDamage(f"{count} messages where its message index lists {expected}")


def indexed_messages(stream: IO[bytes], index: ChunkIndex) -> int | None:
    """Messages of a chunk as its message index records list them; None when unreadable."""
    total = 0
    try:
        for offset in index.message_index_offsets.values():
            stream.seek(offset)
            opcode, _ = _RECORD_HEAD.unpack(_read_exact(stream, _RECORD_HEAD.size))
            _, entries_length = struct.unpack("<HI", _read_exact(stream, 6))
            if opcode != _OP_MESSAGE_INDEX or entries_length % 16:
                return None
            total += entries_length // 16
    except (ChunkDamage, OSError, struct.error):
        return None
    return total


def damaged_chunk(path: Path, stream: IO[bytes], summary: Summary, position: int,
                  reason: str) -> DamagedChunk:
    """Describe the chunk at ``position`` of the summary's chunk index."""
    index = summary.chunk_indexes[position]
    topics = tuple(sorted({summary.channels[c].topic for c in index.message_index_offsets
                           if c in summary.channels}))
    return DamagedChunk(path, position, len(summary.chunk_indexes), index.chunk_start_offset,
                        index.chunk_length, index.message_start_time, index.message_end_time,
                        topics, indexed_messages(stream, index), reason)


def verify_chunk(stream: IO[bytes], index: ChunkIndex, channels: dict[int, Channel]) -> bytes:
    """The chunk's uncompressed data once it passed every check.

    :raises ChunkDamage: it did not.
    """
    data, vouched = chunk_data(stream, index)
    if not vouched:
        check_records(data, index.message_start_time, index.message_end_time, set(channels),
                      indexed_messages(stream, index))
    return data


def check_file(path: Path) -> FileCheck:
    """Check every chunk of a finished MCAP file (see the module docstring).

    :raises NotABagError: the file cannot be opened.
    """
    result = FileCheck(path)
    try:
        with open(path, "rb") as stream:
            try:
                summary = read_summary(stream)
            except ChunkDamage as error:
                result.summary_damage = str(error)
                return result
            if summary is None:
                return result
            result.chunks = len(summary.chunk_indexes)
            for position, index in enumerate(summary.chunk_indexes):
                try:
                    verify_chunk(stream, index, summary.channels)
                except ChunkDamage as error:
                    result.damaged.append(damaged_chunk(path, stream, summary, position,
                                                        str(error)))
    except OSError as error:
        raise NotABagError(f"cannot read {path}: {error.strerror}") from error
    return result


def parse_messages(data: bytes) -> list[Message | Schema | Channel]:
    """Schemas, channels and messages of uncompressed chunk data, all or none.

    :raises ChunkDamage: a record cannot be decoded.
    """
    from mcap.data_stream import ReadDataStream

    records: list[Message | Schema | Channel] = []
    try:
        for opcode, body in chunk_records(data):
            stream = ReadDataStream(io.BytesIO(body))
            if opcode == _OP_MESSAGE:
                records.append(Message.read(stream, len(body)))
            elif opcode == _OP_SCHEMA:
                records.append(Schema.read(stream))
            elif opcode == _OP_CHANNEL:
                records.append(Channel.read(stream))
    except DECODE_ERRORS as error:
        raise ChunkDamage(f"a record cannot be decoded ({type(error).__name__}: {error})") \
            from error
    return records


def damage_hint(directory: Path) -> str:
    """What to run on a bag directory with damaged chunks."""
    return f"run `pegimp bag recover {directory}` to keep its readable chunks"
