"""``metadata.yaml`` (version 9) and the ``rosbag2`` MCAP metadata record."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

from pegimp_ros.bag.errors import BagError
from pegimp_ros.bag.qos import QosProfile
from pegimp_ros.core.files import write_atomically

METADATA_FILE: Final = "metadata.yaml"
METADATA_VERSION: Final = 9
#: The first metadata.yaml version with ``custom_data`` (rosbag2 reads it from 6 on).
CUSTOM_DATA_VERSION: Final = 6
ROS_DISTRO: Final = "jazzy"


@dataclass
class TopicInfo:
    """A topic of a bag: what rosbag2 calls ``topic_metadata`` plus its message count."""

    name: str
    type: str
    offered_qos_profiles: list[QosProfile]
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag with the time span and count of its messages."""

    path: str
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None

    def add(self, log_time_ns: int) -> None:
        """Account for one message written at ``log_time_ns``."""
        self.message_count += 1
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns


@dataclass
class BagInfo:
    """Everything metadata.yaml says about a bag."""

    topics: list[TopicInfo]
    files: list[FileInfo]
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] | None = None
    ros_distro: str = ROS_DISTRO
    storage_identifier: str = "mcap"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def start_ns(self) -> int:
        starts = [f.start_ns for f in self.files if f.start_ns is not None]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        ends = [f.end_ns for f in self.files if f.end_ns is not None]
        return max(ends) if ends else 0

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0


def _file_dict(info: FileInfo) -> dict[str, Any]:
    start = info.start_ns or 0
    duration = (info.end_ns - start) if info.end_ns is not None else 0
    return {"path": info.path,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": duration},
            "message_count": info.message_count}


def metadata_dict(info: BagInfo) -> dict[str, Any]:
    """Return the bag information map (the part under ``rosbag2_bagfile_information``)."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": info.storage_identifier,
        "duration": {"nanoseconds": info.duration_ns},
        "starting_time": {"nanoseconds_since_epoch": info.start_ns},
        "message_count": info.message_count,
        "topics_with_message_count": [
            {"topic_metadata": {
                "name": topic.name,
                "type": topic.type,
                "serialization_format": topic.serialization_format,
                "offered_qos_profiles": [q.to_dict() for q in topic.offered_qos_profiles],
                "type_description_hash": topic.type_description_hash},
             "message_count": topic.message_count}
            for topic in info.topics],
        "compression_format": info.compression_format,
        "compression_mode": info.compression_mode,
        "relative_file_paths": [f.path for f in info.files],
        "files": [_file_dict(f) for f in info.files],
        "custom_data": dict(info.custom_data) if info.custom_data else None,
        "ros_distro": info.ros_distro,
    }


class _Dumper(yaml.SafeDumper):
    """A safe dumper that never writes anchors/aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        # Indent sequences inside maps, as yaml-cpp (rosbag2) does.
        super().increase_indent(flow, False)


def dump_yaml(data: Mapping[str, Any]) -> str:
    """Dump YAML in block style without anchors or folded lines."""
    return yaml.dump(dict(data), Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     width=2**31 - 1, allow_unicode=True)


def serialized_metadata(info: BagInfo) -> str:
    """Return the value of the ``rosbag2`` record's ``serialized_metadata`` key."""
    return dump_yaml(metadata_dict(info))


def write_metadata_file(directory: Path, info: BagInfo) -> Path:
    """Write ``directory/metadata.yaml`` atomically and return its path."""
    path = directory / METADATA_FILE
    write_atomically(path, dump_yaml({"rosbag2_bagfile_information": metadata_dict(info)}))
    return path


def update_custom_data(directory: Path, custom_data: Mapping[str, str]) -> Path:
    """Set the entries of ``custom_data`` in a finished bag's metadata.yaml (others kept),
    atomically; the MCAP files are not changed. Returns its path.

    :raises BagError: no readable metadata.yaml, or one older than version 6 (no custom_data).
    :raises OSError: it cannot be written.
    """
    path = Path(directory) / METADATA_FILE
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
        information = document["rosbag2_bagfile_information"]
        version = int(information["version"])
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError,
            ValueError) as error:
        raise BagError(f"cannot read {path}: {error}") from error
    if version < CUSTOM_DATA_VERSION:
        raise BagError(f"{path} is version {version}; custom_data needs version "
                       f"{CUSTOM_DATA_VERSION} or later")
    entries = dict(information.get("custom_data") or {})
    entries.update({str(key): str(value) for key, value in custom_data.items()})
    information["custom_data"] = entries
    write_atomically(path, dump_yaml(document))
    return path
