"""``BagWriter``: a rosbag2-compatible MCAP bag directory written from CDR bytes."""

from __future__ import annotations

import contextlib
import threading
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final

from mcap.writer import CompressionType, IndexType, Writer

from pegimp_ros.bag.errors import BagError, BagExistsError
from pegimp_ros.bag.metadata import (
    ROS_DISTRO,
    BagInfo,
    FileInfo,
    TopicInfo,
    serialized_metadata,
    write_metadata_file,
)
from pegimp_ros.bag.msgdef import MessageDefinition, message_definition, type_hash
from pegimp_ros.bag.qos import QosProfile, serialize_qos_profiles

#: rosbag2_storage_mcap's default chunk size (uncompressed target), bytes.
DEFAULT_CHUNK_SIZE: Final = 786_432
COMPRESSIONS: Final = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
                       "lz4": CompressionType.LZ4}
LIBRARY: Final = "pegimp_ros BagWriter (python mcap)"
#: Bytes a message adds on disk besides its data: the record plus its index entry.
MESSAGE_OVERHEAD: Final = 47


@dataclass
class _Topic:
    info: TopicInfo
    definition: MessageDefinition
    qos_text: str
    channel_id: int | None = None


@dataclass
class _File:
    info: FileInfo
    stream: IO[bytes]
    writer: Writer
    bytes_estimate: int = 0
    channels: dict[str, int] = field(default_factory=dict)


class BagWriter:
    """Write a bag directory ``DIR`` with ``DIR/DIR_0.mcap`` (``_1``, ... on split).

    Messages are pre-serialized CDR (with the 4-byte encapsulation header, as
    ``rclpy.serialization.serialize_message`` returns). ``metadata.yaml`` (version 9) and the
    ``rosbag2`` metadata record are written at :meth:`close`. The layout, schemas, channel
    metadata and chunking match what rosbag2_storage_mcap (Jazzy) writes.

    :param directory: the bag directory to create; it must not exist.
    :param compression: MCAP chunk compression, ``zstd``, ``lz4`` or ``none``.
    :param chunk_size: uncompressed chunk size target in bytes.
    :param split_size_mb: start a new file once the current one reaches this size (0 = never).
    :param split_duration_s: start a new file once the current one spans this long (0 = never).
    :raises BagExistsError: ``directory`` exists.
    :raises ValueError: a bad argument.
    """

    _closed: bool = True  # half-built writers have nothing to close

    def __init__(self, directory: str | Path, compression: str = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE, split_size_mb: float = 0,
                 split_duration_s: float = 0, *, ros_distro: str = ROS_DISTRO,
                 custom_data: Mapping[str, str] | None = None) -> None:
        path = Path(directory)
        if compression not in COMPRESSIONS:
            raise ValueError(f"unknown compression {compression!r}; use one of "
                             f"{', '.join(COMPRESSIONS)}")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        if split_size_mb < 0 or split_duration_s < 0:
            raise ValueError("split_size_mb and split_duration_s must be >= 0")
        if path.name in ("", ".", ".."):
            raise ValueError(f"bag directory {str(directory)!r} has no usable name")
        if path.exists():
            raise BagExistsError(f"{path} exists already; bags are never overwritten: "
                                 "choose a new directory")
        try:
            path.mkdir(parents=True)
        except FileExistsError as error:
            raise BagExistsError(f"{path} exists already; bags are never overwritten") from error
        except OSError as error:
            raise BagError(f"cannot create bag directory {path}: {error.strerror}") from error
        self.directory = path
        self.compression = compression
        self._compression_type = COMPRESSIONS[compression]
        self._chunk_size = int(chunk_size)
        self._split_bytes = int(split_size_mb * 1024 * 1024)
        self._split_ns = int(split_duration_s * 1e9)
        self._ros_distro = ros_distro
        self._custom_data = dict(custom_data) if custom_data else None
        self._topics: dict[str, _Topic] = {}
        self._files: list[FileInfo] = []
        self._lock = threading.Lock()
        self._file: _File | None = None
        self._open_file()
        self._closed = False

    # -- files -------------------------------------------------------------------------------

    def _open_file(self) -> None:
        name = f"{self.directory.name}_{len(self._files)}.mcap"
        try:
            stream = open(self.directory / name, "xb")  # noqa: SIM115 - closed with its file
        except OSError as error:
            raise BagError(f"cannot create {self.directory / name}: {error.strerror}") from error
        writer = Writer(stream, chunk_size=self._chunk_size, compression=self._compression_type,
                        index_types=IndexType.ALL, use_chunking=True, use_statistics=True,
                        use_summary_offsets=True, enable_crcs=True)
        writer.start(profile="ros2", library=LIBRARY)
        info = FileInfo(name)
        self._files.append(info)
        self._file = _File(info, stream, writer)
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic: _Topic) -> None:
        assert self._file is not None
        writer = self._file.writer
        schema_id = writer.register_schema(topic.definition.type_name, topic.definition.encoding,
                                           topic.definition.text.encode("utf-8"))
        self._file.channels[topic.info.name] = writer.register_channel(
            topic.info.name, "cdr", schema_id,
            metadata={"offered_qos_profiles": topic.qos_text,
                      "topic_type_hash": topic.info.type_description_hash})

    def _bag_info(self) -> BagInfo:
        return BagInfo([t.info for t in self._topics.values()], list(self._files),
                       ros_distro=self._ros_distro, custom_data=self._custom_data)

    def _finish_file(self) -> None:
        current, self._file = self._file, None
        if current is None:
            return
        try:
            current.writer.add_metadata(
                "rosbag2", {"serialized_metadata": serialized_metadata(self._bag_info())})
            current.writer.finish()
        finally:
            current.stream.close()

    def _maybe_split(self, log_time_ns: int) -> None:
        assert self._file is not None
        info = self._file.info
        if info.message_count == 0:
            return
        if (self._split_bytes and self._file.bytes_estimate >= self._split_bytes) or (
                self._split_ns and info.start_ns is not None
                and log_time_ns - info.start_ns >= self._split_ns):
            self._finish_file()
            self._open_file()

    # -- public API --------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def files(self) -> list[Path]:
        """Paths of the storage files written so far."""
        return [self.directory / f.path for f in self._files]

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """The topics added so far, with their message counts."""
        return {name: topic.info for name, topic in self._topics.items()}

    def add_topic(self, name: str, type_name: str, qos_profiles: Iterable[QosProfile] = (), *,
                  definition: MessageDefinition | None = None,
                  type_description_hash: str | None = None) -> None:
        """Add a topic (once); the definition and hash come from the installed interfaces.

        :raises DefinitionNotFoundError: ``type_name`` is not installed and no definition given.
        :raises BagError: the topic exists with another type, or the writer is closed.
        """
        with self._lock:
            self._check_open()
            if name in self._topics:
                existing = self._topics[name].info
                if existing.type != type_name:
                    raise BagError(f"topic {name} is already recorded as {existing.type}, "
                                   f"not {type_name}")
                return
            if not name.startswith("/"):
                raise BagError(f"topic name {name!r} must be absolute (start with '/')")
            definition = definition or message_definition(type_name)
            if type_description_hash is None:
                type_description_hash = type_hash(type_name)
            profiles = list(qos_profiles)
            topic = _Topic(TopicInfo(name, type_name, profiles, type_description_hash),
                           definition, serialize_qos_profiles(profiles))
            self._topics[name] = topic
            self._register(topic)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR message on ``topic`` received at ``log_time_ns``.

        :raises BagError: unknown topic, or the writer is closed.
        """
        with self._lock:
            self._check_open()
            if topic not in self._topics:
                raise BagError(f"topic {topic} was not added to the bag")
            self._maybe_split(log_time_ns)
            current = self._file
            assert current is not None
            current.writer.add_message(
                current.channels[topic], log_time_ns, data,
                log_time_ns if publish_time_ns is None else publish_time_ns, 0)
            current.info.add(log_time_ns)
            current.bytes_estimate += len(data) + MESSAGE_OVERHEAD
            self._topics[topic].info.message_count += 1

    def flush(self) -> None:
        """Write the chunk in progress and the file buffers out (a kill keeps all so far)."""
        with self._lock:
            if self._closed or self._file is None:
                return
            self._file.writer.flush()

    def close(self) -> None:
        """Finish the MCAP file(s) and write metadata.yaml; later calls do nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._finish_file()
            finally:
                write_metadata_file(self.directory, self._bag_info())

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.directory} is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:
        if not self._closed:
            warnings.warn(f"BagWriter for {self.directory} was never closed", ResourceWarning,
                          stacklevel=1)
            with contextlib.suppress(Exception):  # a finaliser must not raise
                self.close()
