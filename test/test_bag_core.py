"""ROS-free tests of the bag core: definitions, hashes, QoS text, writer, metadata."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from pegimp_ros.bag import (
    BagError,
    BagExistsError,
    BagWriter,
    DefinitionNotFoundError,
    QosProfile,
    message_definition,
    parse_qos_profiles,
    serialize_qos_profiles,
    type_hash,
)
from pegimp_ros.bag.msgdef import package_share_directory

WRENCH = "geometry_msgs/msg/WrenchStamped"
RESULT = "pegimp_msgs/msg/TrialResult"
WRENCH_HASH = "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77"
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string"}
STORE = get_typestore(Stores.ROS2_JAZZY)


def _msg_file(name: str) -> str:
    package, _, type_name = name.replace("/msg/", "/").partition("/")
    return (package_share_directory(package) / "msg" / f"{type_name}.msg").read_text()


def _expected_text(root: str) -> str:
    """Build rosbag2's layout from the .msg files, line by line (independent of the module)."""
    seen: set[str] = set()

    def deps(name: str) -> list[str]:
        package = name.split("/")[0]
        found = set()
        for line in _msg_file(name).splitlines():
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            field_type = re.sub(r"\[.*\]$", "", line.split()[0])
            if field_type in PRIMITIVES or "<=" in field_type:
                continue
            found.add(field_type if "/" in field_type else f"{package}/{field_type}")
        return sorted(found)

    def expand(name: str) -> str:
        text = _msg_file(name)
        for dep in deps(name):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + "=" * 80 + "\nMSG: " + dep + "\n" + expand(dep)
        return text

    return expand(root)


def _wrench_cdr(fx: float, sec: int = 1) -> bytes:
    msg = STORE.types[WRENCH](
        header=STORE.types["std_msgs/msg/Header"](
            stamp=STORE.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=5), frame_id="tool"),
        wrench=STORE.types["geometry_msgs/msg/Wrench"](
            force=STORE.types["geometry_msgs/msg/Vector3"](x=fx, y=2.0, z=3.0),
            torque=STORE.types["geometry_msgs/msg/Vector3"](x=0.1, y=0.2, z=0.3)))
    return bytes(STORE.serialize_cdr(msg, WRENCH))


@pytest.mark.parametrize("type_name", [WRENCH, RESULT])
def test_definition_text_matches_rosbag2_layout(type_name: str) -> None:
    definition = message_definition(type_name)
    assert definition.encoding == "ros2msg"
    assert definition.text == _expected_text(type_name)


def test_wrench_stamped_dependency_order() -> None:
    text = message_definition(WRENCH).text
    assert text.startswith(_msg_file(WRENCH))
    names = re.findall(r"^MSG: (.*)$", text, flags=re.MULTILINE)
    assert names == ["geometry_msgs/Wrench", "geometry_msgs/Vector3", "std_msgs/Header",
                     "builtin_interfaces/Time"]
    # A blank line (end of the previous file) precedes every separator of exactly 80 '='.
    assert text.count("\n\n" + "=" * 80 + "\nMSG: ") == 4


def test_type_hashes() -> None:
    assert type_hash(WRENCH) == WRENCH_HASH
    from rosbags.typesys import get_types_from_msg
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(RESULT).text, RESULT))
    assert type_hash(RESULT) == store.hash_rihs01(RESULT)


def test_unknown_type_is_a_clear_error() -> None:
    with pytest.raises(DefinitionNotFoundError, match="no_such_msgs"):
        message_definition("no_such_msgs/msg/Thing")
    with pytest.raises(DefinitionNotFoundError, match="not of the form"):
        message_definition("Thing")


def test_qos_text_is_rosbag2_block_yaml() -> None:
    text = serialize_qos_profiles([QosProfile()])
    assert text == (
        "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false")
    offered = QosProfile.from_policies(
        history="UNKNOWN", depth=0, reliability="BEST_EFFORT", durability="TRANSIENT_LOCAL",
        deadline_ns=2**63 - 1, lifespan_ns=2**63 - 1, liveliness="AUTOMATIC",
        liveliness_lease_duration_ns=2**63 - 1)
    two = serialize_qos_profiles([QosProfile(), offered])
    assert "&" not in two and "*" not in two and not two.endswith("\n")
    assert "    sec: 9223372036\n    nsec: 854775807" in two
    assert parse_qos_profiles(two) == [QosProfile(), offered]
    assert parse_qos_profiles(yaml.safe_load(two)) == [QosProfile(), offered]


def _write_bag(path: Path, count: int = 50, **kwargs: object) -> list[bytes]:
    payloads = [_wrench_cdr(float(i), sec=i) for i in range(count)]
    qos = [QosProfile(reliability="best_effort", depth=5)]
    with BagWriter(path, **kwargs) as bag:  # type: ignore[arg-type]
        bag.add_topic("/pegimp/wrench", WRENCH, qos)
        bag.add_topic("/pegimp/unused", RESULT, qos)
        for i, data in enumerate(payloads):
            bag.write("/pegimp/wrench", data, 1_000_000_000 + i * 1_000_000,
                      999_000_000 + i * 1_000_000)
    return payloads


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_writer_round_trip_through_rosbags(tmp_path: Path, compression: str) -> None:
    bag = tmp_path / "trial_0001"
    payloads = _write_bag(bag, compression=compression)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "trial_0001_0.mcap"]
    with Reader(bag) as reader:  # metadata.yaml accepted by rosbags' directory reader
        assert reader.message_count == len(payloads)
        connection = next(c for c in reader.connections if c.topic == "/pegimp/wrench")
        assert connection.digest == WRENCH_HASH
        got = [(t, bytes(raw)) for _, t, raw in reader.messages(connections=[connection])]
    assert got == [(1_000_000_000 + i * 1_000_000, p) for i, p in enumerate(payloads)]

    with open(bag / "trial_0001_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None and header.profile == "ros2"
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        messages = list(reader.iter_messages(topics=["/pegimp/wrench"]))
    assert messages[0][2].publish_time == 999_000_000
    schema = next(s for s in summary.schemas.values() if s.name == WRENCH)
    assert schema.encoding == "ros2msg" and schema.data.decode() == message_definition(WRENCH).text
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == len(payloads)
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        entry = next(t for t in info["topics_with_message_count"]
                     if t["topic_metadata"]["name"] == channel.topic)
        # Channel QoS and metadata.yaml QoS are the same profiles (rosbags drops messages if not).
        assert (parse_qos_profiles(channel.metadata["offered_qos_profiles"])
                == parse_qos_profiles(entry["topic_metadata"]["offered_qos_profiles"]))
        assert isinstance(entry["topic_metadata"]["offered_qos_profiles"], list)
        assert channel.metadata["topic_type_hash"] == entry["topic_metadata"][
            "type_description_hash"]
    record = yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])
    assert record["version"] == 9 and record["message_count"] == len(payloads)
    assert record["ros_distro"] == "jazzy"
    text = (bag / "metadata.yaml").read_text()
    assert "&id" not in text and "*id" not in text


def test_split_by_size_and_duration(tmp_path: Path) -> None:
    payloads = _write_bag(tmp_path / "by_size", count=3000, split_size_mb=0.1)
    files = sorted((tmp_path / "by_size").glob("*.mcap"))
    assert len(files) >= 3 and files[0].name == "by_size_0.mcap"
    with Reader(tmp_path / "by_size") as reader:
        assert [bytes(r) for _, _, r in reader.messages()] == payloads
    _write_bag(tmp_path / "by_time", count=50, split_duration_s=0.01)
    info = yaml.safe_load((tmp_path / "by_time" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]
    assert [f["message_count"] for f in info["files"]] == [10, 10, 10, 10, 10]
    assert info["relative_file_paths"] == [f"by_time_{i}.mcap" for i in range(5)]


def test_writer_refuses_existing_directory_and_bad_use(tmp_path: Path) -> None:
    (tmp_path / "old").mkdir()
    with pytest.raises(BagExistsError, match="never overwritten"):
        BagWriter(tmp_path / "old")
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "new", compression="brotli")
    writer = BagWriter(tmp_path / "new")
    with pytest.raises(BagError, match="not added"):
        writer.write("/pegimp/x", b"\0\1\0\0", 1)
    writer.add_topic("/pegimp/x", WRENCH)
    with pytest.raises(BagError, match="already recorded"):
        writer.add_topic("/pegimp/x", RESULT)
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(BagError, match="closed"):
        writer.write("/pegimp/x", b"\0\1\0\0", 1)
