"""The trial scheduler's side of cells on other PCs (``pegimp campaign --remote-cells``).

Logs when a cell's bridge appears or goes and lists absent cells in ``campaign_status``; takes
results that a bridge kept across a network cut (transient-local, see
:func:`pegimp_ros.nodes.common.result_qos`) but drops those already counted and those that do
not match the plan; warns when a cell's clock is off (``/diagnostics`` stamps vs receive time).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from typing import Final

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from pegimp_msgs.msg import CampaignStatus, TrialResult
from pegimp_ros.campaign.notices import Notice
from pegimp_ros.campaign.remote import CellPresence, ClockSkew
from pegimp_ros.campaign.scheduler import CampaignRun
from pegimp_ros.nodes.common import DIAGNOSTICS_TOPIC, RELIABLE_QOS, TRIAL_COMMAND_TOPIC
from pegimp_ros.nodes.convert import parameters_to_msg

#: How often the scheduler looks for a replaced bridge (the graph query costs a little).
_REPLACED_CHECK_S: Final = 0.5

#: Results from remote bridges: reliable, and the ones a bridge kept for late subscribers.
REMOTE_RESULT_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RemoteCells:
    """Presence, late results and clock checks of the remote cells of one scheduler node."""

    def __init__(self, node: Node, cells: tuple[str, ...], skew_warn_s: float,
                 on_result: Callable[[str, TrialResult], None]) -> None:
        self._node = node
        self._on_result = on_result
        #: Each cell's result subscription and whether it is transient-local.
        self._results: dict[str, tuple[Subscription, bool]] = {}
        self._results_checked: dict[str, float] = {}
        self.presence = CellPresence(cells)
        self.skew = ClockSkew(skew_warn_s)
        self._cells = cells
        #: Bridges (command subscriber ids) of each cell when its last command was sent.
        self._bridges_at_dispatch: dict[str, frozenset[bytes]] = {}
        self._replaced_checked = 0.0
        self._diagnostics = node.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, 50) \
            if skew_warn_s > 0 else None

    def subscribe_results(self, cell: str, topic: str) -> None:
        """Subscribe to ``cell``'s results as its bridges offer them: transient-local when all
        keep results (``pegimp cell``), volatile (with a warning) when one does not."""
        now = time.monotonic()
        if now - self._results_checked.get(cell, -math.inf) < _REPLACED_CHECK_S:
            return
        self._results_checked[cell] = now
        offered = [info.qos_profile for info in self._node.get_publishers_info_by_topic(topic)]
        if not offered:
            return
        durable = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        current = self._results.get(cell)
        if current is not None and current[1] == durable:
            return
        if not durable:
            self._node.get_logger().warning(
                f"cell {cell}: its bridge keeps no results (result_history 0): a result "
                "finished while the network is cut is lost and its trial runs again; start "
                "the cell with `pegimp cell`")
        qos = REMOTE_RESULT_QOS if durable else RELIABLE_QOS
        subscription = self._node.create_subscription(
            TrialResult, topic, functools.partial(self._on_result, cell), qos)
        self._results[cell] = (subscription, durable)
        if current is not None:  # the new one first: nothing is missed in between
            self._node.destroy_subscription(current[0])

    def update(self, ready: tuple[str, ...]) -> list[Notice]:
        """The cells ready now; returns a notice for every cell that came or went."""
        return self.presence.update(frozenset(ready), time.monotonic())

    def take(self, run: CampaignRun, cell: str, msg: TrialResult) -> bool:
        """Whether the scheduler should handle this result."""
        if run.is_late_duplicate(cell, msg.trial_id, msg.attempt):
            return False
        trial = run.planned(msg.trial_id)
        if trial is not None and msg.parameters != parameters_to_msg(trial.parameters):
            self._node.get_logger().warning(
                f"cell {cell}: ignored a result for trial {msg.trial_id} with other parameters "
                "than planned (kept by its bridge from another campaign of the same name?)")
            return False
        return True

    def _bridges(self, cell: str) -> frozenset[bytes]:
        topic = self._node.resolve_topic_name(f"{cell}/{TRIAL_COMMAND_TOPIC}" if cell
                                              else TRIAL_COMMAND_TOPIC)
        return frozenset(bytes(info.endpoint_gid)
                         for info in self._node.get_subscriptions_info_by_topic(topic)
                         if info.node_name == "robot_bridge")

    def dispatched(self, cell: str) -> None:
        """A command went to ``cell``: remember which bridges could receive it."""
        self._bridges_at_dispatch[cell] = self._bridges(cell)

    def check_replaced(self, run: CampaignRun) -> None:
        """Abort an attempt sent before its cell's bridge was replaced by a new one (the cell
        PC restarted): the old bridge died with it, the new one never got the command."""
        now = time.monotonic()
        if now - self._replaced_checked < _REPLACED_CHECK_S:
            return
        self._replaced_checked = now
        for cell, before in list(self._bridges_at_dispatch.items()):
            if self._bridges(cell) - before:
                del self._bridges_at_dispatch[cell]
                detail = (f"cell {cell}: a new robot bridge appeared after the command was "
                          "sent (the cell restarted); the command is lost")
                if run.in_flight(cell):
                    self._node.get_logger().warning(detail + "; its trial runs again")
                run.abandon(cell, detail)

    def add_waiting(self, status: CampaignStatus, name: Callable[[str], str]) -> None:
        """List the cells without a reachable bridge in ``status``."""
        for cell in self.presence.absent():
            if (cell or "/") in status.waiting_cells:
                continue
            status.waiting_cells.append(cell or "/")
            status.waiting_reasons.append(f"{name(cell)}: {self.presence.reason(cell)}")
            status.waiting_retry_in_s.append(0.0)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        received = self._node.get_clock().now().nanoseconds * 1e-9
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        for status in msg.status:
            cell = next((c for c in self._cells if c and status.name.startswith(c + "/")), None)
            if cell is None:
                continue
            line = self.skew.add(cell, stamp, received)
            if line:
                self._node.get_logger().warning(line)
            break
