"""``live_view``: serve a running campaign to Foxglove over its WebSocket protocol (read-only).

Subscribes to every pegimp topic raw (the recorder's patterns: ``**/pegimp/**`` and
``/diagnostics``; each cell's known topics at once, others as they appear) and forwards the
serialized CDR bytes, with the schema text the bag stores, as foxglove_bridge does; publishes
the campaign summary as JSON on ``/pegimp_live/summary`` once a second. The server, its bounded
queue and the summary are :mod:`pegimp_ros.campaign.live`.

The node never slows the campaign: its readers keep the last messages only (a KEEP_ALL writer
never waits for them), best effort for streams; a viewer that cannot keep up loses its oldest
messages, counted and logged (docs/live.md).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from pegimp_ros.bag.errors import DefinitionNotFoundError
from pegimp_ros.campaign.live import (
    DEFAULT_BACKLOG,
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_QUEUE,
    LiveServer,
    LiveServerSettings,
    LiveSummary,
    LiveViewError,
    adaptive_proposals,
)
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    DIAGNOSTICS_TOPIC,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    WRENCH_TOPIC,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    run_node,
)
from pegimp_ros.nodes.topics import TopicFilter, message_class

NODE_NAME: Final = "live_view"
DEFAULT_TOPICS: Final = ("**/pegimp/**", "/diagnostics")
_COMMAND_TYPE: Final = "pegimp_msgs/msg/TrialCommand"
_STATUS_TYPE: Final = "pegimp_msgs/msg/CampaignStatus"
#: How many messages each reader keeps (KEEP_LAST: its writer never waits for it).
READER_DEPTH: Final = 1000
_RELIABLE: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                              reliability=ReliabilityPolicy.RELIABLE)
_STREAM: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                            reliability=ReliabilityPolicy.BEST_EFFORT)
_LATCHED: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Each cell's topics, subscribed at start (relative to the cell's namespace), with their QoS.
CELL_TOPICS: Final = (
    (TRIAL_COMMAND_TOPIC, _COMMAND_TYPE, _RELIABLE),
    (TRIAL_RESULT_TOPIC, TRIAL_RESULT_TYPE, _RELIABLE),
    (WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", _STREAM),
    ("pegimp/joint_states", "sensor_msgs/msg/JointState", _STREAM),
    ("pegimp/fri/external_torque", "sensor_msgs/msg/JointState", _STREAM),
    ("pegimp/fri/wrench", "geometry_msgs/msg/WrenchStamped", _STREAM),
    ("pegimp/fri/state", "pegimp_msgs/msg/FriState", _STREAM),
)
#: The campaign's own topics (the scheduler's namespace is the root).
GLOBAL_TOPICS: Final = (
    ("/" + CAMPAIGN_STATUS_TOPIC, _STATUS_TYPE, _LATCHED),
    (DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", _RELIABLE),
)
#: How often the summary reads an adaptive campaign's proposals from its directory, s.
_PROPOSALS_PERIOD_S: Final = 5.0
#: Dropped messages are logged at most this often, s.
_DROP_LOG_PERIOD_S: Final = 10.0

LIVE_VIEW_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("host", DEFAULT_HOST,
                  "address to serve on (127.0.0.1: this PC only; 0.0.0.0: anyone who reaches "
                  "the port can watch)"),
    ParameterSpec("port", DEFAULT_PORT, "WebSocket port (0 = any free one, logged)", 0, 65535),
    ParameterSpec("backlog", DEFAULT_BACKLOG,
                  "messages buffered per viewer; a slower viewer loses its oldest", 16, 1000000),
    ParameterSpec("queue_size", DEFAULT_QUEUE,
                  "messages waiting for the server thread; when full the oldest are dropped "
                  "and counted", 16, 1000000),
    ParameterSpec("cells", [""],
                  "cell namespaces whose topics are subscribed at start (e.g. ['/cell1', "
                  "'/cell2']; [''] the root); other pegimp topics are found as they appear"),
    ParameterSpec("topics", list(DEFAULT_TOPICS),
                  "topic patterns served (** any characters, * one name segment)"),
    ParameterSpec("campaign_dir", "",
                  "campaign directory: an adaptive campaign's proposals come from its "
                  "trials.csv (empty: none)"),
    ParameterSpec("summary_period_s", 1.0, "publish the summary this often, s", 0.05, 60.0),
    ParameterSpec("discovery_period_s", 0.5, "look for new pegimp topics this often, s",
                  0.05, 60.0),
)


def cell_of(topic: str) -> str:
    """The cell namespace of a pegimp topic (``/cell1/pegimp/x`` -> ``/cell1``; root '')."""
    head, found, _ = topic.rpartition("/pegimp/")
    return head if found else ""


def _absolute(cell: str, name: str) -> str:
    return f"{cell.rstrip('/')}/{name}" if cell.strip("/") else f"/{name}"


def viewer_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """A reader QoS for a discovered topic that matches every offered one: reliable and
    transient-local only when all offer it; always KEEP_LAST, so that no writer waits for it."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class LiveViewNode(Node):
    """Serve the campaign's topics and summary to Foxglove.

    :raises NodeParameterError: a bad parameter.
    :raises LiveViewError: the port cannot be served.
    """

    def __init__(self, node_name: str = NODE_NAME, **node_kwargs: Any) -> None:
        # No parameter services: six services fewer in every wait of the executor (its
        # parameters are read-only anyway).
        node_kwargs.setdefault("start_parameter_services", False)
        super().__init__(node_name, **node_kwargs)
        values = declare_parameters(self, LIVE_VIEW_PARAMETERS)
        try:
            self._filter = TopicFilter(tuple(values["topics"]))
        except ValueError as error:
            raise NodeParameterError(f"parameter topics: {error}") from error
        self._cells = [str(c) for c in values["cells"]] or [""]
        self._campaign_dir = Path(values["campaign_dir"]) if values["campaign_dir"] else None
        self.summary = LiveSummary(self._cells)
        self._served: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._dropped_logged = 0
        self._drop_logged_at = 0.0
        self._proposals_at = 0.0
        initial = [(_absolute(cell, name), type_name, qos) for cell in self._cells
                   for name, type_name, qos in CELL_TOPICS] + list(GLOBAL_TOPICS)
        initial = [entry for entry in initial if self._servable(entry[0], entry[1])]
        self.server = LiveServer(LiveServerSettings(
            host=str(values["host"]), port=int(values["port"]), backlog=int(values["backlog"]),
            queue_size=int(values["queue_size"])), [(t, n) for t, n, _ in initial], say=self._say)
        #: The streams' QoS: they are subscribed once a publisher appears (discover()), so
        #: that an idle one costs the executor nothing.
        self._streams = {topic: qos for topic, _, qos in initial if qos is _STREAM}
        try:
            for topic, type_name, qos in initial:
                if topic not in self._streams:
                    self._subscribe(topic, type_name, qos)
            self.create_timer(float(values["discovery_period_s"]), self.discover)
            self.create_timer(float(values["summary_period_s"]), self.publish_summary)
            self.get_logger().info(
                f"live view on {self.server.url} (read-only) for "
                f"{', '.join(c or '/' for c in self._cells)}; open it in Foxglove with the "
                "layout config/foxglove/pegimp_live.json")
        except BaseException:
            self.server.close()
            raise

    def _say(self, level: int, text: str) -> None:
        logger = self.get_logger()
        if level >= logging.WARNING:
            logger.warning(text)
        else:
            logger.info(text)

    def _servable(self, topic: str, type_name: str) -> bool:
        """Whether ``topic`` matches the patterns and its type is installed (else skipped)."""
        if not self._filter(topic):
            return False
        try:
            message_class(type_name)
        except DefinitionNotFoundError as error:
            self.get_logger().error(f"not serving {topic}: {error}")
            self._skipped.add(topic)
            return False
        return True

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        if topic in self._served or topic in self._skipped or not self._filter(topic):
            return
        try:
            msg_type = message_class(type_name)
            self.server.add_ros_topic(topic, type_name)
        except DefinitionNotFoundError as error:
            self.get_logger().error(f"not serving {topic}: {error}")
            self._skipped.add(topic)
            return
        # No QoS event handlers: each would be one more entity in every wait of the executor.
        self._served[topic] = self.create_subscription(
            msg_type, topic, self._callback(topic, type_name, msg_type),  # type: ignore[arg-type]
            qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def _callback(self, topic: str, type_name: str,
                  msg_type: Any) -> Callable[[bytes, dict[str, Any]], None]:
        offer = self.server.offer
        watch = self._watcher(topic, type_name, msg_type)

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            offer(topic, data, info.get("received_timestamp") or time.time_ns())
            if watch is not None:
                watch(data)

        return on_message

    def _watcher(self, topic: str, type_name: str,
                 msg_type: Any) -> Callable[[bytes], None] | None:
        """What the summary takes from a message of ``topic`` (None: nothing)."""
        cell = cell_of(topic)
        summary = self.summary
        if type_name == _STATUS_TYPE:
            def on_status(data: bytes) -> None:  # and the summary at once: it changed
                msg = deserialize_message(data, msg_type)
                summary.on_status({name: getattr(msg, name)
                                   for name in msg.get_fields_and_field_types()})
                self.server.publish_summary(summary.snapshot(self.server.counts()))
            return on_status
        if type_name == _COMMAND_TYPE and topic.endswith("/" + TRIAL_COMMAND_TOPIC):
            def on_command(data: bytes) -> None:
                msg = deserialize_message(data, msg_type)
                p = msg.parameters
                summary.on_command(cell, msg.trial_id, msg.attempt, msg.peg, {
                    name: getattr(p, name) for name in p.get_fields_and_field_types()})
            return on_command
        if type_name == TRIAL_RESULT_TYPE and topic.endswith("/" + TRIAL_RESULT_TOPIC):
            def on_result(data: bytes) -> None:
                msg = deserialize_message(data, msg_type)
                summary.on_result(cell, msg.trial_id, msg.outcome)
            return on_result
        return None

    def discover(self) -> None:
        """Serve matching topics that have publishers and are not served yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._served or topic in self._skipped or not self._filter(topic):
                continue
            publishers = [p for p in self.get_publishers_info_by_topic(topic)
                          if p.topic_type == types[0]]
            if publishers:
                if topic.endswith("/" + TRIAL_COMMAND_TOPIC):
                    self.summary.cell(cell_of(topic))
                qos = self._streams.get(topic) or viewer_qos([p.qos_profile for p in publishers])
                self._subscribe(topic, types[0], qos)

    def publish_summary(self) -> None:
        """Publish the summary; log the dropped messages (at most every 10 s)."""
        now = time.monotonic()
        if self._campaign_dir is not None and now - self._proposals_at >= _PROPOSALS_PERIOD_S:
            self._proposals_at = now
            if self.summary.snapshot().get("design") == "adaptive":
                self.summary.proposals = adaptive_proposals(self._campaign_dir)
        counts = self.server.counts()
        self.server.publish_summary(self.summary.snapshot(counts))
        if counts["dropped"] > self._dropped_logged and \
                now - self._drop_logged_at >= _DROP_LOG_PERIOD_S:
            self._log_drops(counts["dropped"])
            self._drop_logged_at = now

    def _log_drops(self, dropped: int) -> None:
        detail = ", ".join(f"{topic}: {count}" for topic, count
                           in sorted(self.server.queue.dropped.items()))
        self.get_logger().warning(f"dropped {dropped} messages for the viewers so far ({detail}): "
                                  "the live view's queue was full")
        self._dropped_logged = dropped

    def final_counts(self) -> str:
        """One line: messages forwarded and dropped, viewers that fell behind."""
        counts = self.server.counts()
        behind = self.server.viewers_behind
        served = ", ".join(f"{t}: {n}" for t, n in sorted(self.server.forwarded.items()))
        dropped = ", ".join(f"{t}: {n}" for t, n in sorted(self.server.queue.dropped.items()))
        return (f"live view served {counts['forwarded']} messages ({served}), dropped "
                f"{counts['dropped']}" + (f" ({dropped})" if dropped else "")
                + f"; viewers that fell behind: {len(behind)}"
                + (f" ({', '.join(sorted(behind))})" if behind else ""))

    def destroy_node(self) -> None:
        self.get_logger().info(self.final_counts())
        self.server.close()
        super().destroy_node()


#: The view's scheduling priority (added niceness): on a busy PC the campaign's nodes go first;
#: what the view cannot take in then is lost to the viewers, never slows a trial.
NICENESS: Final = 10


def main(args: Sequence[str] | None = None) -> int:
    """Serve the live view until SIGINT or SIGTERM, at a lower priority than the campaign."""
    with contextlib.suppress(OSError):
        os.nice(NICENESS)  # before any thread starts: DDS's and the server's inherit it
    return run_node(LiveViewNode, args, fatal_errors=(LiveViewError,),
                    parameters=LIVE_VIEW_PARAMETERS,
                    summary="Serves the pegimp topics and a campaign summary to Foxglove over its "
                            "WebSocket protocol (read-only) until SIGINT or SIGTERM.")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
