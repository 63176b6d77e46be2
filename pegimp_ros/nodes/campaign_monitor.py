"""The ``pegimp campaign`` command's own node: who listens, the campaign's progress and what the
recorder has on disk, for :mod:`pegimp_ros.campaign.run` (a
:class:`~pegimp_ros.campaign.run.CampaignMonitor`).

It runs in the command's process, in its own rclpy context without signal handlers (SIGINT and
SIGTERM belong to the command, which stops the nodes in order), and is spun by the run's loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Final

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import NodeNameNonExistentError
from rclpy.signals import SignalHandlerOptions

from pegimp_msgs.msg import CampaignStatus, RecorderStatus
from pegimp_ros.campaign.run import ProgressView
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    LATCHED_QOS,
    RECORDER_STATUS_TOPIC,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    listeners,
)

NODE_NAME: Final = "pegimp_campaign_monitor"


def cell_topic(cell: str, name: str) -> str:
    """The absolute name of topic ``name`` of cell namespace ``cell`` ('' = the root)."""
    return f"{cell}/{name}" if cell else f"/{name}"


class CampaignMonitorNode:
    """A node of the campaign command: readiness, progress and the recorder's counts."""

    def __init__(self, campaign_id: str) -> None:
        self.campaign_id = campaign_id
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(NODE_NAME, context=self._context)
        self.status: CampaignStatus | None = None
        #: TrialResults on disk per bag directory, from each recorder's last RecorderStatus.
        self.recorded: dict[str, int] = {}
        self.node.create_subscription(CampaignStatus, CAMPAIGN_STATUS_TOPIC, self._on_status,
                                      LATCHED_QOS)
        self.node.create_subscription(RecorderStatus, RECORDER_STATUS_TOPIC,
                                      self._on_recorder_status, LATCHED_QOS)
        self.executor = SingleThreadedExecutor(context=self._context)
        self.executor.add_node(self.node)
        self._closed = False

    def _on_status(self, msg: CampaignStatus) -> None:
        if msg.campaign_id == self.campaign_id:
            self.status = msg

    def _on_recorder_status(self, msg: RecorderStatus) -> None:
        self.recorded[msg.output_dir] = msg.trial_results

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
