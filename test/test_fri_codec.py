"""FRI codec against datagrams encoded by KUKA's FRI SDK and lbr-stack's emulator (fixtures)."""

from __future__ import annotations

import json
import random
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

from pegimp_ros.robot.fri import fri_messages_pb2 as pb
from pegimp_ros.robot.fri.codec import (
    COMMAND_MESSAGE_ID,
    MONITORING_MESSAGE_ID,
    FriDecodeError,
    FriSample,
    FriVersion,
    Quality,
    SessionState,
    decode_command,
    decode_monitoring,
    encode_command,
    frame,
    unframe,
)

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "fri"
FRI_DIR = Path(__file__).resolve().parent.parent / "pegimp_ros" / "robot" / "fri"
SDK_VERSIONS = {"1.15": FriVersion.V1, "2.5": FriVersion.V2_5, "2.7": FriVersion.V2_7}


def _pairs(sdk: str) -> list[dict]:
    return json.loads((FIXTURES / f"sdk-{sdk}.json").read_text())


@pytest.mark.parametrize("sdk", sorted(SDK_VERSIONS))
def test_sdk_replies_decode_and_our_encoder_writes_the_same_bytes(sdk: str) -> None:
    version = SDK_VERSIONS[sdk]
    pairs = _pairs(sdk)
    assert len(pairs) == 3
    for pair in pairs:
        command_bytes = (FIXTURES / pair["command"]).read_bytes()
        monitoring, detected = decode_monitoring((FIXTURES / pair["monitoring"]).read_bytes())
        assert detected is version
        command, framed = decode_command(command_bytes)
        assert framed is version.framed
        assert command.header.messageIdentifier == COMMAND_MESSAGE_ID
        assert command.header.reflectedSequenceCounter == monitoring.header.sequenceCounter
        assert command.header.sequenceCounter == pair["command_counter"]
        echo = None
        if version is FriVersion.V1:
            # The 1.x SDK echoes the commanded position while monitoring; so do we.
            echo = tuple(monitoring.monitorData.commandedJointPosition.value)
            assert tuple(command.commandData.jointPosition.value) == echo
        else:
            assert not command.HasField("commandData")
        ours = encode_command(pair["command_counter"], pair["monitoring_counter"], version, echo)
        assert ours == command_bytes


def test_emulator_message_is_a_bare_monitoring_wait_without_joint_data() -> None:
    message, version = decode_monitoring((FIXTURES / "emulator-1.15-monitoring.bin").read_bytes())
    assert version is FriVersion.BARE and not version.framed
    sample = FriSample.from_message(message, version)
    assert sample.session_state is SessionState.MONITORING_WAIT
    assert sample.quality is Quality.POOR
    assert sample.measured_position == () and sample.external_force == ()


def test_sample_fields_of_each_layout() -> None:
    one, v1 = decode_monitoring((FIXTURES / "sdk-1.15-monitoring-1.bin").read_bytes())
    seven, v27 = decode_monitoring((FIXTURES / "sdk-2.7-monitoring-1.bin").read_bytes())
    a, b = FriSample.from_message(one, v1), FriSample.from_message(seven, v27)
    for sample in (a, b):
        assert len(sample.measured_position) == len(sample.measured_torque) == 7
        assert len(sample.external_torque) == 7
        assert sample.session_state is SessionState.MONITORING_READY
        assert sample.send_period_ms == 5 and sample.robot_time_s > 1.7e9
    assert len(a.commanded_position) == 7 and a.external_force == ()
    assert b.commanded_position == () and len(b.external_force) == 6


def test_framing_mismatch_and_corruption_are_decode_errors() -> None:
    bare = (FIXTURES / "sdk-2.5-monitoring-1.bin").read_bytes()
    framed = (FIXTURES / "sdk-2.7-monitoring-1.bin").read_bytes()
    payload, was_framed = unframe(framed)
    assert was_framed and frame(payload, FriVersion.V2_7) == framed
    assert unframe(bare) == (bare, False)
    broken_crc = framed[:-1] + bytes([framed[-1] ^ 0xFF])
    with pytest.raises(FriDecodeError):
        decode_monitoring(broken_crc)          # falls back to bare: not a protobuf message
    with pytest.raises(FriDecodeError, match="missing required"):
        decode_monitoring(b"")
    with pytest.raises(FriDecodeError, match="message id"):
        decode_monitoring((FIXTURES / "sdk-2.5-command-1.bin").read_bytes())
    with pytest.raises(FriDecodeError, match="message id"):
        decode_command(bare)


def test_random_garbage_never_passes_as_a_monitoring_message() -> None:
    rng = random.Random(7)
    rejected = 0
    for _ in range(2000):
        datagram = rng.randbytes(rng.randint(0, 400))
        with pytest.raises(FriDecodeError):
            decode_monitoring(datagram)
        rejected += 1
    # Garbage that happens to be framed correctly is still rejected by the protobuf check.
    junk = rng.randbytes(50)
    with pytest.raises(FriDecodeError):
        decode_monitoring(len(junk).to_bytes(4, "little") + junk
                          + zlib.crc32(junk).to_bytes(4, "little"))
    assert rejected == 2000


def test_monitoring_roundtrip_keeps_every_joint_value() -> None:
    message = pb.FRIMonitoringMessage()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = 2**32 - 1
    message.header.reflectedSequenceCounter = 0
    message.connectionInfo.sessionState = pb.MONITORING_READY
    message.connectionInfo.quality = pb.GOOD
    values = [0.1 * i - 0.3 for i in range(7)]
    message.monitorData.measuredJointPosition.value.extend(values)
    for version in (FriVersion.V1, FriVersion.V2_5, FriVersion.V2_7):
        from pegimp_ros.robot.fri.codec import encode_monitoring

        decoded, _ = decode_monitoring(encode_monitoring(message, version))
        assert list(decoded.monitorData.measuredJointPosition.value) == values
        assert decoded.header.sequenceCounter == 2**32 - 1


def test_committed_generated_module_matches_the_proto(tmp_path: Path) -> None:
    pytest.importorskip("grpc_tools", reason="grpcio-tools (requirements.txt) not installed")
    result = subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", f"-I{FRI_DIR}", f"--python_out={tmp_path}",
         f"--pyi_out={tmp_path}", str(FRI_DIR / "fri_messages.proto")],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    for name in ("fri_messages_pb2.py", "fri_messages_pb2.pyi"):
        assert (tmp_path / name).read_text() == (FRI_DIR / name).read_text(), \
            f"{name} is stale: regenerate it (command in fri_messages.proto)"
