"""What recording needs besides the writer: topic patterns, QoS mapping, message classes.

Used by the ``recorder`` node and by ``pegimp bag play``. The QoS helpers convert between
rclpy profiles and the bag's :class:`~pegimp_ros.bag.qos.QosProfile` and choose a subscription
QoS that matches every publisher seen (adaptive, as rosbag2 does).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Sequence
from functools import cache
from typing import Any, Final

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from pegimp_ros.bag.errors import DefinitionNotFoundError
from pegimp_ros.bag.qos import QosProfile
from pegimp_ros.core.errors import PegimpError

#: Subscription queue depth of a best-effort topic: room for bursts while the callback writes.
#: A reliable topic is subscribed KEEP_ALL: a burst waits at its writer, none is dropped.
SUBSCRIPTION_DEPTH: Final = 1000


class RecorderError(PegimpError, ValueError):
    """A recorder configuration that cannot work (bad pattern, bad parameter)."""


# -- topic patterns ------------------------------------------------------------------------------

def compile_pattern(pattern: str) -> re.Pattern[str]:
    """Translate a topic pattern: ``**`` any characters, ``*`` one name segment, ``?`` a char.

    Patterns without a leading ``/`` or ``**`` are absolute (``pegimp/x`` is ``/pegimp/x``).

    :raises RecorderError: an empty pattern.
    """
    if not pattern.strip():
        raise RecorderError("empty topic pattern")
    pattern = pattern.strip()
    if not pattern.startswith(("/", "**")):
        pattern = "/" + pattern
    out = []
    index = 0
    while index < len(pattern):
        if pattern.startswith("**", index):
            out.append(".*")
            index += 2
        elif pattern[index] == "*":
            out.append("[^/]*")
            index += 1
        elif pattern[index] == "?":
            out.append("[^/]")
            index += 1
        else:
            out.append(re.escape(pattern[index]))
            index += 1
    return re.compile("^" + "".join(out) + "$")


class TopicFilter:
    """Tell whether a topic name matches any of the configured patterns."""

    def __init__(self, patterns: Sequence[str]) -> None:
        if not patterns:
            raise RecorderError("no topic patterns given")
        self.patterns = tuple(patterns)
        self._compiled = [compile_pattern(p) for p in patterns]

    def __call__(self, topic: str) -> bool:
        return any(p.match(topic) for p in self._compiled)


# -- QoS conversion ------------------------------------------------------------------------------

def _ns(duration: Any) -> int:
    return int(duration.nanoseconds)


def profile_from_qos(qos: QoSProfile) -> QosProfile:
    """Convert an rclpy QoS profile (e.g. a publisher's offered QoS) to the bag's form."""
    return QosProfile.from_policies(
        history=HistoryPolicy(qos.history).name, depth=qos.depth,
        reliability=ReliabilityPolicy(qos.reliability).name,
        durability=DurabilityPolicy(qos.durability).name,
        deadline_ns=_ns(qos.deadline), lifespan_ns=_ns(qos.lifespan),
        liveliness=LivelinessPolicy(qos.liveliness).name,
        liveliness_lease_duration_ns=_ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def subscription_qos(offered: Sequence[QoSProfile], depth: int = SUBSCRIPTION_DEPTH) -> QoSProfile:
    """Return a subscription QoS that matches every offered publisher QoS.

    Reliable only when all publishers are reliable (a reliable subscriber does not match a
    best-effort publisher), and then KEEP_ALL, so that no sample its writers sent is dropped
    while the recorder is busy (best effort: the last ``depth``); transient-local only when
    all are (to get latched samples).
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def play_qos(profiles: Sequence[QosProfile]) -> QoSProfile:
    """Return the publisher QoS for replaying a topic recorded with ``profiles``."""
    reliable = not profiles or all(p.reliability == "reliable" for p in profiles)
    latched = bool(profiles) and all(p.durability == "transient_local" for p in profiles)
    depth = max([10] + [p.depth for p in profiles if p.history == "keep_last"])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


@cache
def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``.

    :raises DefinitionNotFoundError: the package or type is not installed.
    """
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise DefinitionNotFoundError(f"message type {type_name!r} is not pkg/msg/Type")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as error:
        raise DefinitionNotFoundError(
            f"message type {type_name} is not installed (no Python module {parts[0]}.{parts[1]}"
            f".{parts[2]}); build and source its package") from error


def qos_compatible(subscription: QoSProfile, offered: QoSProfile) -> bool:
    """True when a publisher offering ``offered`` matches ``subscription`` (DDS request/offer).

    A reliable subscription does not match a best-effort publisher; a transient-local one does
    not match a volatile publisher.
    """
    if (subscription.reliability == ReliabilityPolicy.RELIABLE
            and offered.reliability != ReliabilityPolicy.RELIABLE):
        return False
    return not (subscription.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offered.durability != DurabilityPolicy.TRANSIENT_LOCAL)


def describe_qos(qos: QoSProfile) -> str:
    """``reliable/volatile`` style summary of an rclpy QoS profile."""
    return (f"{ReliabilityPolicy(qos.reliability).name.lower()}/"
            f"{DurabilityPolicy(qos.durability).name.lower()}")
