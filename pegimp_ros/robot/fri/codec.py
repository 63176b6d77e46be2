"""FRI datagram codec: FRIMonitoringMessage / FRICommandMessage for FRI 1.x, 2.5 and 2.7.

Framing differs by version: 1.x and 2.5 send the bare protobuf; 2.7 sends
``uint32 LE length | protobuf | uint32 LE CRC-32 (zlib) of the protobuf`` in both directions.
:func:`decode_monitoring` detects the framing from the datagram itself (length field plus a
matching CRC) and tells 1.x from 2.5 by the fields only one of them sends.
"""

from __future__ import annotations

import enum
import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from google.protobuf.message import DecodeError, EncodeError

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.robot.fri import fri_messages_pb2 as pb

#: ``header.messageIdentifier`` of the controller's monitoring messages.
MONITORING_MESSAGE_ID: Final = 0x245142
#: ``header.messageIdentifier`` of the client's command messages.
COMMAND_MESSAGE_ID: Final = 0x34001
#: Largest datagram the FRI SDK buffers.
MAX_DATAGRAM_BYTES: Final = 1500
NUM_JOINTS: Final = 7
_U32: Final = struct.Struct("<I")


class FriVersion(enum.StrEnum):
    """The FRI message layout a datagram uses."""

    V1 = "1.x"        #: bare protobuf; sends commandedJointPosition
    V2_5 = "2.5"      #: bare protobuf; no commandedJointPosition (2.x layout)
    V2_7 = "2.7"      #: length + protobuf + CRC-32 framing
    #: bare protobuf without the fields that tell 1.x from 2.5 (e.g. no joint data yet);
    #: the reply is the same for both.
    BARE = "1.x/2.5"

    @property
    def framed(self) -> bool:
        return self is FriVersion.V2_7


class SessionState(enum.IntEnum):
    IDLE = 0
    MONITORING_WAIT = 1
    MONITORING_READY = 2
    COMMANDING_WAIT = 3
    COMMANDING_ACTIVE = 4

    @property
    def commanding(self) -> bool:
        return self >= SessionState.COMMANDING_WAIT


class Quality(enum.IntEnum):
    POOR = 0
    FAIR = 1
    GOOD = 2
    EXCELLENT = 3


class FriDecodeError(PegimpError, ValueError):
    """A datagram that is not a valid FRI message of the expected kind."""


def frame(payload: bytes, version: FriVersion) -> bytes:
    """The datagram carrying ``payload`` in ``version``'s framing."""
    if not version.framed:
        return payload
    return _U32.pack(len(payload)) + payload + _U32.pack(zlib.crc32(payload))


def unframe(datagram: bytes) -> tuple[bytes, bool]:
    """``(protobuf, framed)``: strips 2.7 framing when length and CRC-32 both match."""
    size = len(datagram)
    if size >= 8:
        (length,) = _U32.unpack_from(datagram, 0)
        if length + 8 == size:
            payload = datagram[4:4 + length]
            (crc,) = _U32.unpack_from(datagram, 4 + length)
            if zlib.crc32(payload) == crc:
                return payload, True
    return datagram, False


def _parse(message: pb.FRIMonitoringMessage | pb.FRICommandMessage, payload: bytes,
           what: str, expected_id: int) -> None:
    """Fill ``message`` from ``payload``; it must be complete and carry ``expected_id``."""
    try:
        message.ParseFromString(payload)
    except (DecodeError, EncodeError, RuntimeWarning) as error:
        raise FriDecodeError(f"not an FRI {what}: {error}") from error
    if not message.IsInitialized():
        # A real Message method that the protobuf type stubs leave out.
        missing = ", ".join(message.FindInitializationErrors())  # type: ignore[union-attr]
        raise FriDecodeError(f"not an FRI {what}: missing required field(s) {missing}")
    if message.header.messageIdentifier != expected_id:
        raise FriDecodeError(
            f"not an FRI {what}: message id 0x{message.header.messageIdentifier:x}"
            f" (expected 0x{expected_id:x})")


def detect_version(message: pb.FRIMonitoringMessage, framed: bool) -> FriVersion:
    """The layout of a decoded monitoring message (2.7 only when framed)."""
    if framed:
        return FriVersion.V2_7
    data = message.monitorData
    if data.HasField("commandedJointPosition"):
        return FriVersion.V1
    if (data.HasField("measuredCartesianPose") or message.ipoData.HasField("cartesianPose")
            or (data.HasField("measuredJointPosition") and message.HasField("ipoData"))):
        return FriVersion.V2_5
    return FriVersion.BARE


def decode_monitoring(datagram: bytes) -> tuple[pb.FRIMonitoringMessage, FriVersion]:
    """Decode one controller datagram; raises :class:`FriDecodeError` when it is not one."""
    payload, framed = unframe(datagram)
    message = pb.FRIMonitoringMessage()
    _parse(message, payload, "monitoring message", MONITORING_MESSAGE_ID)
    return message, detect_version(message, framed)


def decode_command(datagram: bytes) -> tuple[pb.FRICommandMessage, bool]:
    """Decode one client datagram: ``(message, framed)``."""
    payload, framed = unframe(datagram)
    message = pb.FRICommandMessage()
    _parse(message, payload, "command message", COMMAND_MESSAGE_ID)
    return message, framed


def encode_monitoring(message: pb.FRIMonitoringMessage, version: FriVersion) -> bytes:
    return frame(message.SerializeToString(), version)


def encode_command(sequence_counter: int, reflected_counter: int, version: FriVersion,
                   joint_position: Sequence[float] | None = None) -> bytes:
    """A command message: header, and ``joint_position`` when given (the 1.x echo)."""
    message = pb.FRICommandMessage()
    header = message.header
    header.messageIdentifier = COMMAND_MESSAGE_ID
    header.sequenceCounter = sequence_counter & 0xFFFFFFFF
    header.reflectedSequenceCounter = reflected_counter & 0xFFFFFFFF
    if joint_position is not None:
        message.commandData.jointPosition.value.extend(joint_position)
    return frame(message.SerializeToString(), version)


def _values(joints: pb.JointValues) -> tuple[float, ...]:
    return tuple(joints.value)


@dataclass(frozen=True)
class FriSample:
    """What one monitoring message says, in plain Python types (SI units, rad, Nm, N)."""

    version: FriVersion
    sequence_counter: int
    session_state: SessionState
    quality: Quality
    send_period_ms: int
    receive_multiplier: int
    measured_position: tuple[float, ...]
    measured_torque: tuple[float, ...]
    external_torque: tuple[float, ...]
    commanded_position: tuple[float, ...]
    ipo_position: tuple[float, ...]
    #: 2.7 ``externalForce`` (Fx, Fy, Fz N, Tx, Ty, Tz Nm) or ``()`` when absent.
    external_force: tuple[float, ...]
    #: Controller time stamp in seconds since the Unix epoch, or NaN when absent.
    robot_time_s: float

    @classmethod
    def from_message(cls, message: pb.FRIMonitoringMessage, version: FriVersion) -> FriSample:
        data = message.monitorData
        info = message.connectionInfo
        stamp = data.timestamp
        return cls(
            version=version,
            sequence_counter=message.header.sequenceCounter,
            session_state=SessionState(info.sessionState),
            quality=Quality(info.quality),
            send_period_ms=info.sendPeriod,
            receive_multiplier=info.receiveMultiplier or 1,
            measured_position=_values(data.measuredJointPosition),
            measured_torque=_values(data.measuredTorque),
            external_torque=_values(data.externalTorque),
            commanded_position=_values(data.commandedJointPosition),
            ipo_position=_values(message.ipoData.jointPosition),
            external_force=tuple(data.externalForce.element),
            robot_time_s=(stamp.sec + stamp.nanosec * 1e-9) if data.HasField("timestamp")
            else math.nan)
