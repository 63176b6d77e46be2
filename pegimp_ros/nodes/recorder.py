"""``recorder``: record pegimp topics into a rosbag2-compatible MCAP bag.

Serialized (raw) subscriptions: no message is deserialised. Topics matching the ``topics``
patterns are discovered by polling the graph, so topics that appear later are recorded too.
Each subscription's QoS is chosen to be compatible with every publisher seen (reliable only if
all offer reliable, transient-local only if all offer it), and the publishers' offered QoS is
stored in the bag. The bag is flushed every ``flush_period_s`` (a SIGKILL loses at most that
much); per-topic counts go to the log and to ``/diagnostics``.
"""

from __future__ import annotations

import importlib
import re
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Final, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.topic_endpoint_info import TopicEndpointInfo

from pegimp_ros.bag.errors import BagError, DefinitionNotFoundError
from pegimp_ros.bag.qos import QosProfile
from pegimp_ros.bag.writer import COMPRESSIONS, BagWriter
from pegimp_ros.nodes.common import run_node

NODE_NAME: Final = "recorder"
DEFAULT_TOPICS: Final = ("**/pegimp/**", "/diagnostics")
DIAGNOSTICS_TOPIC: Final = "/diagnostics"
#: Subscription queue depth: room for bursts while the callback writes.
SUBSCRIPTION_DEPTH: Final = 1000


class RecorderError(ValueError):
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
    best-effort publisher); transient-local only when all are (to get latched samples).
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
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


@lru_cache(maxsize=None)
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
    except (ImportError, AttributeError):
        raise DefinitionNotFoundError(
            f"message type {type_name} is not installed (no Python module {parts[0]}.{parts[1]}"
            f".{parts[2]}); build and source its package") from None


# -- settings ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecorderSettings:
    """Validated parameters of the recorder."""

    output_dir: Path
    topics: tuple[str, ...]
    compression: str
    split_size_mb: float
    split_duration_s: float
    flush_period_s: float
    discovery_period_s: float
    status_period_s: float


def _descriptor(description: str, low: float | None = None,
                high: float | None = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=True)
    if low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high,
                                                              step=0.0)]
    return descriptor


def _declare(node: Node) -> RecorderSettings:
    p = node.declare_parameter
    output_dir = p("output_dir", "", _descriptor(
        "bag directory to create (must not exist); empty: pegimp_<date>_<time> in the "
        "working directory")).value
    topics = p("topics", list(DEFAULT_TOPICS), _descriptor(
        "topic patterns: ** any characters, * one name segment; default: every topic with a "
        "pegimp segment in any namespace, and /diagnostics")).value
    compression = p("compression", "zstd", _descriptor(
        f"MCAP chunk compression: {' | '.join(COMPRESSIONS)}")).value
    split_size_mb = p("split_size_mb", 0.0, _descriptor(
        "start a new file at this size, MiB (0 = never)", 0.0, 1e6)).value
    split_duration_s = p("split_duration_s", 0.0, _descriptor(
        "start a new file after this long, s (0 = never)", 0.0, 1e7)).value
    flush_period_s = p("flush_period_s", 1.0, _descriptor(
        "write buffered messages to disk this often, s (a kill loses at most that)",
        0.01, 60.0)).value
    discovery_period_s = p("discovery_period_s", 0.5, _descriptor(
        "look for new matching topics this often, s", 0.05, 60.0)).value
    status_period_s = p("status_period_s", 10.0, _descriptor(
        "log per-topic counts this often, s", 0.1, 3600.0)).value
    if compression not in COMPRESSIONS:
        raise RecorderError(f"compression {compression!r} is not one of "
                            f"{', '.join(COMPRESSIONS)}")
    if not output_dir:
        output_dir = f"pegimp_{datetime.now():%Y_%m_%d-%H_%M_%S}"
    return RecorderSettings(Path(output_dir), tuple(topics), compression, float(split_size_mb),
                            float(split_duration_s), float(flush_period_s),
                            float(discovery_period_s), float(status_period_s))


# -- node ----------------------------------------------------------------------------------------

class RecorderNode(Node):
    """Record matching topics into a bag; usable in-process (``parameter_overrides``, ...).

    :raises BagExistsError: ``output_dir`` exists.
    :raises RecorderError: a bad parameter.
    """

    def __init__(self, node_name: str = NODE_NAME, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._writer: BagWriter | None = None
        self.settings = _declare(self)
        self._filter = TopicFilter(self.settings.topics)
        self._writer = BagWriter(self.settings.output_dir, compression=self.settings.compression,
                                 split_size_mb=self.settings.split_size_mb,
                                 split_duration_s=self.settings.split_duration_s)
        self._recording: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._counts: dict[str, int] = {}
        self._flushed: dict[str, int] = {}
        try:
            self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
            self._discovery_timer = self.create_timer(self.settings.discovery_period_s,
                                                      self.discover)
            self._flush_timer = self.create_timer(self.settings.flush_period_s, self.flush)
            self._status_timer = self.create_timer(self.settings.status_period_s,
                                                   self._log_counts)
            self.get_logger().info(
                f"recording {', '.join(self.settings.topics)} into {self.settings.output_dir}")
            self.discover()
        except BaseException:  # interrupted or failed half-way: still finish the bag
            self.close()
            raise

    @property
    def output_dir(self) -> Path:
        return self.settings.output_dir

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return dict(self._counts)

    @property
    def flushed_counts(self) -> dict[str, int]:
        """Messages per topic that were on disk at the last flush."""
        return dict(self._flushed)

    def drain_progress(self) -> int:
        """Messages recorded so far (lets a stopping node drain its queues until still)."""
        return sum(self._counts.values())

    @property
    def recorded_topics(self) -> list[str]:
        return sorted(self._recording)

    def discover(self) -> None:
        """Subscribe to matching topics that have publishers and are not recorded yet."""
        if self._writer is None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording or topic in self._skipped or not self._filter(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, types, publishers)

    def _subscribe(self, topic: str, types: Sequence[str],
                   publishers: Sequence[TopicEndpointInfo]) -> None:
        assert self._writer is not None
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(f"{topic} has several types {list(types)}; recording "
                                      f"{type_name}")
            publishers = [p for p in publishers if p.topic_type == type_name]
        offered = [p.qos_profile for p in publishers]
        try:
            msg_type = message_class(type_name)
            self._writer.add_topic(topic, type_name, [profile_from_qos(q) for q in offered])
        except (DefinitionNotFoundError, BagError) as error:
            self.get_logger().error(f"not recording {topic}: {error}")
            self._skipped.add(topic)
            return
        self._counts[topic] = 0
        self._flushed[topic] = 0
        self._recording[topic] = self.create_subscription(
            msg_type, topic, self._make_callback(topic), subscription_qos(offered), raw=True)
        self.get_logger().info(f"recording {topic} ({type_name})")

    def _make_callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        counts = self._counts

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            writer = self._writer
            if writer is None:  # closed: the executor may still deliver a few
                return
            received = info.get("received_timestamp") or time.time_ns()
            writer.write(topic, data, received, info.get("source_timestamp") or received)
            counts[topic] += 1

        return on_message

    def flush(self) -> None:
        """Write everything received so far to disk and publish the counts on /diagnostics."""
        if self._writer is None:
            return
        self._writer.flush()
        self._flushed = dict(self._counts)
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f"{self.get_fully_qualified_name()}: bag",
            message=f"recording {len(self._recording)} topics",
            hardware_id=str(self.settings.output_dir))
        status.values = [KeyValue(key="output_dir", value=str(self.settings.output_dir)),
                         KeyValue(key="flushed_messages", value=str(sum(self._flushed.values())))]
        status.values += [KeyValue(key=topic, value=str(count))
                          for topic, count in sorted(self._flushed.items())]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def _log_counts(self, final: bool = False) -> None:
        total = sum(self._counts.values())
        detail = ", ".join(f"{topic}: {count}" for topic, count in sorted(self._counts.items()))
        self.get_logger().info(f"{'recorded' if final else 'recording'} {total} messages"
                               + (f" ({detail})" if detail else ""))

    def close(self) -> None:
        """Stop recording and finish the bag (idempotent)."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        writer.close()
        self._log_counts(final=True)
        self.get_logger().info(f"bag written: {writer.directory}")

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM; the bag is finished either way."""
    return run_node(RecorderNode, args, fatal_errors=(BagError, RecorderError), drain_s=1.5)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
