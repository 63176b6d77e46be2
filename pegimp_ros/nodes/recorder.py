"""``recorder``: record pegimp topics into a rosbag2-compatible MCAP bag.

Serialized (raw) subscriptions: no message is deserialised. Topics matching the ``topics``
patterns are discovered by polling the graph, so topics that appear later are recorded too.
Each subscription's QoS is chosen to be compatible with every publisher seen (reliable only if
all offer reliable, transient-local only if all offer it); a publisher that appears later with
an incompatible QoS (best-effort, volatile) makes the recorder subscribe again with a QoS that
matches it too, with a warning in the log and on ``/diagnostics`` (adaptive QoS, as rosbag2).
The publishers' offered QoS is stored in the bag. The bag is flushed every ``flush_period_s``
(a SIGKILL loses at most that much); what is on disk goes to ``recorder/status`` (a latched
``RecorderStatus``, after every flush and when the bag opens or closes), the per-topic counts
also to the log and to ``/diagnostics`` (for people).
``custom_data`` goes into the bag's metadata (rosbag2 ``custom_data``).
The library parts live in :mod:`pegimp_ros.nodes.topics`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Final

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo

from pegimp_ros.bag.errors import BagError, DefinitionNotFoundError
from pegimp_ros.bag.writer import COMPRESSIONS, BagWriter
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE
from pegimp_ros.nodes.common import (
    CONFIRMATION_QOS,
    LATCHED_QOS,
    RECORDED_RESULTS_TOPIC,
    RECORDER_STATUS_TOPIC,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    interrupts_deferred,
    run_node,
)
from pegimp_ros.nodes.topics import (  # noqa: F401 - re-exported for existing users
    SUBSCRIPTION_DEPTH,
    RecorderError,
    TopicFilter,
    compile_pattern,
    describe_qos,
    message_class,
    play_qos,
    profile_from_qos,
    qos_compatible,
    subscription_qos,
)

NODE_NAME: Final = "recorder"
_RESULT_TYPE: Final = TRIAL_RESULT_TYPE
DEFAULT_TOPICS: Final = ("**/pegimp/**", "/diagnostics")
DIAGNOSTICS_TOPIC: Final = "/diagnostics"

RECORDER_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("output_dir", "",
                  "bag directory to create (must not exist); empty: pegimp_<date>_<time> in the "
                  "working directory"),
    ParameterSpec("topics", list(DEFAULT_TOPICS),
                  "topic patterns: ** any characters, * one name segment; default: every topic "
                  "with a pegimp segment in any namespace, and /diagnostics"),
    ParameterSpec("compression", "zstd", "MCAP chunk compression", choices=tuple(COMPRESSIONS)),
    ParameterSpec("split_size_mb", 0.0, "start a new file at this size, MiB (0 = never)",
                  0.0, 1e6),
    ParameterSpec("split_duration_s", 0.0, "start a new file after this long, s (0 = never)",
                  0.0, 1e7),
    ParameterSpec("flush_period_s", 1.0,
                  "write buffered messages to disk this often, s (a kill loses at most that)",
                  0.01, 60.0),
    ParameterSpec("discovery_period_s", 0.5, "look for new matching topics this often, s",
                  0.05, 60.0),
    ParameterSpec("status_period_s", 10.0, "log per-topic counts this often, s", 0.1, 3600.0),
    ParameterSpec("custom_data", "",
                  "a JSON object of strings for metadata.yaml's custom_data (what ran; "
                  "`pegimp campaign` sets it); empty: none"),
)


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
    custom_data: dict[str, str]


def _custom_data(text: str) -> dict[str, str]:
    """The ``custom_data`` parameter: a JSON object of strings ('' = none)."""
    if not text:
        return {}
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise RecorderError(f"custom_data is not JSON: {error}") from error
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                             for k, v in data.items()):
        raise RecorderError("custom_data must be a JSON object of strings")
    return data


def _declare(node: Node) -> RecorderSettings:
    try:
        values = declare_parameters(node, RECORDER_PARAMETERS)
    except NodeParameterError as error:
        raise RecorderError(str(error)) from error
    output_dir = values["output_dir"] or f"pegimp_{datetime.now():%Y_%m_%d-%H_%M_%S}"
    return RecorderSettings(Path(output_dir), tuple(values["topics"]), values["compression"],
                            float(values["split_size_mb"]), float(values["split_duration_s"]),
                            float(values["flush_period_s"]), float(values["discovery_period_s"]),
                            float(values["status_period_s"]),
                            _custom_data(values["custom_data"]))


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
                                 split_duration_s=self.settings.split_duration_s,
                                 custom_data=self.settings.custom_data)
        self._recording: dict[str, Any] = {}
        self._subscription_qos: dict[str, Any] = {}
        self._types: dict[str, Any] = {}
        #: Topics whose subscription was changed for a late publisher with another QoS.
        self.qos_adapted: dict[str, str] = {}
        self._skipped: set[str] = set()
        #: TrialResults written since the last flush: (topic, raw message).
        self._unconfirmed: list[tuple[str, bytes]] = []
        self._counts: dict[str, int] = {}
        self._flushed: dict[str, int] = {}
        self._status_pub: Publisher | None = None
        try:
            from pegimp_msgs.msg import RecorderStatus, TrialResult

            self._result_class = TrialResult
            self._recorded_pub = self.create_publisher(TrialResult, RECORDED_RESULTS_TOPIC,
                                                       CONFIRMATION_QOS)
            self._status_pub = self.create_publisher(RecorderStatus, RECORDER_STATUS_TOPIC,
                                                     LATCHED_QOS)
            self._publish_status(closed=False)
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
            if topic in self._skipped or not self._filter(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            if topic in self._recording:
                self._adapt(topic, publishers)
            else:
                self._subscribe(topic, types, publishers)

    def _adapt(self, topic: str, publishers: Sequence[TopicEndpointInfo]) -> None:
        """Subscribe again when a publisher appeared that the subscription would not match."""
        current = self._subscription_qos[topic]
        mismatched = [p for p in publishers if p.topic_type == self._types[topic][0]
                      and not qos_compatible(current, p.qos_profile)]
        if not mismatched:
            return
        offered = [p.qos_profile for p in publishers if p.topic_type == self._types[topic][0]]
        qos = subscription_qos(offered)
        names = ", ".join(sorted({f"{p.node_namespace.rstrip('/')}/{p.node_name}"
                                  for p in mismatched}))
        reason = (f"publisher {names} offers {describe_qos(mismatched[0].qos_profile)}; "
                  f"subscribed again as {describe_qos(qos)} to record it too")
        self.get_logger().warning(f"{topic}: {reason}")
        self.qos_adapted[topic] = reason
        # The new subscription first, then the old one goes: nothing is missed in between.
        old = self._recording[topic]
        self._recording[topic] = self._raw_subscription(self._types[topic][1], topic, qos)
        self._subscription_qos[topic] = qos
        self.destroy_subscription(old)
        self._publish_diagnostics()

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
        qos = subscription_qos(offered)
        self._types[topic] = (type_name, msg_type)
        self._subscription_qos[topic] = qos
        self._recording[topic] = self._raw_subscription(msg_type, topic, qos)
        self.get_logger().info(f"recording {topic} ({type_name})")

    def _raw_subscription(self, msg_type: Any, topic: str, qos: QoSProfile) -> Subscription:
        """Subscribe to serialized messages of ``topic``; the callback gets the message info."""
        return self.create_subscription(
            msg_type, topic,
            self._make_callback(topic),  # type: ignore[arg-type]  # rclpy also takes (msg, info)
            qos, raw=True)

    def _make_callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        counts = self._counts
        unconfirmed = self._unconfirmed if self._types[topic][0] == _RESULT_TYPE else None

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            writer = self._writer
            if writer is None:  # closed: the executor may still deliver a few
                return
            received = info.get("received_timestamp") or time.time_ns()
            with interrupts_deferred():  # a record cut short corrupts the rest of its chunk
                writer.write(topic, data, received, info.get("source_timestamp") or received)
                counts[topic] += 1
                if unconfirmed is not None:
                    unconfirmed.append((topic, bytes(data)))

        return on_message

    def flush(self) -> None:
        """Write everything received so far to disk, confirm results, publish the counts."""
        if self._writer is None:
            return
        with interrupts_deferred():
            self._writer.flush()
            self._flushed = dict(self._counts)
            self._confirm_results()
            self._publish_status(closed=False)
        self._publish_diagnostics()

    def _publish_status(self, closed: bool) -> None:
        """Publish what the bag has on disk (the counts at the last flush) as RecorderStatus."""
        from pegimp_msgs.msg import RecorderStatus

        if self._status_pub is None:  # closed while the node was being set up
            return
        flushed = sorted(self._flushed.items())
        status = RecorderStatus(
            output_dir=str(self.settings.output_dir),
            flushed_messages=sum(count for _, count in flushed),
            trial_results=sum(count for topic, count in flushed
                              if self._types[topic][0] == _RESULT_TYPE),
            topics=[topic for topic, _ in flushed],
            topic_counts=[count for _, count in flushed], closed=closed)
        status.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(status)

    def _confirm_results(self) -> None:
        """Echo the ids of every TrialResult that is on disk now."""
        from rclpy.serialization import deserialize_message

        pending, self._unconfirmed[:] = list(self._unconfirmed), []
        for topic, data in pending:
            try:
                result = deserialize_message(data, self._result_class)
            except Exception:  # noqa: BLE001 - a foreign layout: recorded, not confirmed
                continue
            echo = self._result_class(campaign_id=result.campaign_id, trial_id=result.trial_id,
                                      attempt=result.attempt, outcome=result.outcome)
            echo.header.frame_id = topic
            echo.header.stamp = self.get_clock().now().to_msg()
            self._recorded_pub.publish(echo)

    def _publish_diagnostics(self) -> None:
        adapted = dict(self.qos_adapted)
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if adapted else DiagnosticStatus.OK,
            name=f"{self.get_fully_qualified_name()}: bag",
            message=f"recording {len(self._recording)} topics"
                    + (f"; QoS adapted for {', '.join(sorted(adapted))}" if adapted else ""),
            hardware_id=str(self.settings.output_dir))
        status.values = [KeyValue(key="output_dir", value=str(self.settings.output_dir)),
                         KeyValue(key="flushed_messages", value=str(sum(self._flushed.values())))]
        status.values += [KeyValue(key=topic, value=str(count))
                          for topic, count in sorted(self._flushed.items())]
        status.values += [KeyValue(key=f"qos_adapted {topic}", value=reason)
                          for topic, reason in sorted(adapted.items())]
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
        started = time.monotonic()
        writer.close()
        finished = time.monotonic()
        self._flushed = dict(self._counts)  # closing wrote every message received
        try:
            self._confirm_results()
            self._publish_status(closed=True)
        except Exception as error:  # noqa: BLE001 - the context may be shut down already
            self.get_logger().warning(f"could not confirm the last results: {error}")
        self._log_counts(final=True)
        self.get_logger().info(f"bag written: {writer.directory} (finished in "
                               f"{finished - started:.3f} s, results confirmed in "
                               f"{time.monotonic() - finished:.3f} s)")

    def destroy_node(self) -> None:
        self.close()
        started = time.monotonic()
        super().destroy_node()
        self.get_logger().info(f"recorder node destroyed in {time.monotonic() - started:.3f} s")


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM; the bag is finished either way."""
    return run_node(RecorderNode, args, fatal_errors=(BagError, RecorderError), drain_s=1.5,
                    parameters=RECORDER_PARAMETERS,
                    summary="Records the pegimp topics into an MCAP bag directory until SIGINT or "
                            "SIGTERM.")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
