"""The ``pegimp campaign`` command's own node: who listens, the campaign's progress and what the
recorder has on disk, for :mod:`pegimp_ros.campaign.run` (a
:class:`~pegimp_ros.campaign.run.CampaignMonitor`); and, for the record of what ran, what each
cell's bridge and FRI monitor say on ``/diagnostics`` (host, robot application and protocol
version, FRI version and send period).

It runs in the command's process, in its own rclpy context without signal handlers (SIGINT and
SIGTERM belong to the command, which stops the nodes in order), and is spun by the run's loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Final

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import NodeNameNonExistentError
from rclpy.signals import SignalHandlerOptions

from pegimp_msgs.msg import CampaignStatus, RecorderStatus
from pegimp_ros.campaign.run import ProgressView
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    DIAGNOSTICS_TOPIC,
    LATCHED_QOS,
    RECORDER_STATUS_TOPIC,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    listeners,
)

NODE_NAME: Final = "pegimp_campaign_monitor"
#: How a bridge's and an FRI monitor's diagnostics are named (after the bridge's namespace).
_BRIDGE_STATUS: Final = "/robot_bridge: robot connection"
_FRI_STATUS: Final = "fri_monitor: FRI session"
_FRI_NODE: Final = "/fri_monitor"
#: What is taken from their values: the diagnostics key and the name it is recorded under.
_BRIDGE_KEYS: Final = {"host": "host", "robot_application": "robot_application",
                       "robot_protocol_version": "robot_protocol_version"}
_FRI_KEYS: Final = {"version": "fri_version", "send_period_ms": "fri_send_period_ms"}
#: Called with a cell (its namespace, ``/`` for none) and what was learned about it.
CellObserver = Callable[[str, dict[str, str]], None]


def cell_topic(cell: str, name: str) -> str:
    """The absolute name of topic ``name`` of cell namespace ``cell`` ('' = the root)."""
    return f"{cell}/{name}" if cell else f"/{name}"


class CampaignMonitorNode:
    """A node of the campaign command: readiness, progress and the recorder's counts."""

    def __init__(self, campaign_id: str, cells: Sequence[str] = ("",),
                 on_cell: CellObserver | None = None,
                 on_status: Callable[[], None] | None = None) -> None:
        self.campaign_id = campaign_id
        self._cells = {cell or "/" for cell in cells}
        self._on_cell = on_cell
        self._on_status_seen = on_status
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(NODE_NAME, context=self._context)
        self.status: CampaignStatus | None = None
        #: TrialResults on disk per bag directory, from each recorder's last RecorderStatus.
        self.recorded: dict[str, int] = {}
        #: Per bag directory: statuses received, and TrialResults on disk per cell namespace.
        self.statuses: dict[str, tuple[int, dict[str, int]]] = {}
        self.node.create_subscription(CampaignStatus, CAMPAIGN_STATUS_TOPIC, self._on_status,
                                      LATCHED_QOS)
        self.node.create_subscription(RecorderStatus, RECORDER_STATUS_TOPIC,
                                      self._on_recorder_status, LATCHED_QOS)
        if on_cell is not None:
            self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                          self._on_diagnostics, 50)
        self.executor = SingleThreadedExecutor(context=self._context)
        self.executor.add_node(self.node)
        self._closed = False

    def _on_status(self, msg: CampaignStatus) -> None:
        if msg.campaign_id == self.campaign_id:
            self.status = msg
            if self._on_status_seen is not None:
                self._on_status_seen()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            found = _cell_report(status)
            if found is not None and found[0] in self._cells and found[1] \
                    and self._on_cell is not None:
                self._on_cell(*found)

    def _on_recorder_status(self, msg: RecorderStatus) -> None:
        self.recorded[msg.output_dir] = msg.trial_results
        suffix = "/" + TRIAL_RESULT_TOPIC
        per_cell = {topic[:-len(suffix)]: int(count)
                    for topic, count in zip(msg.topics, msg.topic_counts, strict=False)
                    if topic.endswith(suffix)}
        seen, _ = self.statuses.get(msg.output_dir, (0, {}))
        self.statuses[msg.output_dir] = (seen + 1, per_cell)

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def progress(self) -> ProgressView | None:
        status = self.status
        if status is None:
            return None
        return ProgressView(status.trials_total, status.trials_done, status.success_rate,
                            tuple(status.waiting_reasons) if status.waiting_cells else ())

    def listening(self, cells: Sequence[str], results_too: bool) -> bool:
        """Each cell's bridge listens for commands; with ``results_too`` something (the
        recorder, before the scheduler starts) listens for each cell's results."""
        def count(topic: str) -> int:
            return listeners(self.node, topic)

        if not all(count(cell_topic(c, TRIAL_COMMAND_TOPIC)) > 0 for c in cells):
            return False
        return not results_too or all(count(cell_topic(c, TRIAL_RESULT_TOPIC)) > 0
                                      for c in cells)

    def recorded_results(self, bag_dir: Path) -> int:
        return self.recorded.get(str(bag_dir), 0)

    def recorder_statuses(self, bag_dir: Path) -> tuple[int, dict[str, int]]:
        return self.statuses.get(str(bag_dir), (0, {}))

    def subscribes(self, node_name: str, topic: str) -> bool:
        try:
            topics = self.node.get_subscriber_names_and_types_by_node(node_name, "/")
        except NodeNameNonExistentError:
            return False
        return any(name == topic for name, _ in topics)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self._context.try_shutdown()


def _cell_report(status: DiagnosticStatus) -> tuple[str, dict[str, str]] | None:
    """The cell and the values worth recording of a bridge's or FRI monitor's status."""
    values = {item.key: item.value for item in status.values}
    if status.name.endswith(_BRIDGE_STATUS):
        cell, keys = status.name[:-len(_BRIDGE_STATUS)], _BRIDGE_KEYS
    elif status.name == _FRI_STATUS and values.get("node", "").endswith(_FRI_NODE):
        cell, keys = values["node"][:-len(_FRI_NODE)], _FRI_KEYS
    else:
        return None
    return cell or "/", {name: values[key] for key, name in keys.items() if values.get(key)}
