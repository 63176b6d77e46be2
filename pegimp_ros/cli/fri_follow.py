"""The ROS side of ``pegimp fake-fri --follow-namespace``: TrialCommands of one cell feed a
:class:`SimTrialFollower` from a small node spun in its own thread."""

from __future__ import annotations

import os
import threading
from typing import Any

from pegimp_ros.robot.fri.follow import SimTrialFollower


class TrialListener:
    """Hands the cell's TrialCommands and TrialResults (``<namespace>/pegimp/...``) to the
    follower."""

    def __init__(self, follower: SimTrialFollower, namespace: str) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from pegimp_msgs.msg import TrialCommand, TrialResult
        from pegimp_ros.nodes.common import RELIABLE_QOS, TRIAL_COMMAND_TOPIC, TRIAL_RESULT_TOPIC

        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self._follower = follower
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
        self._node = rclpy.create_node("fake_fri_follower", namespace=ns, context=self._context)
        self._node.create_subscription(TrialCommand, TRIAL_COMMAND_TOPIC, self._on_command,
                                       RELIABLE_QOS)
        self._node.create_subscription(TrialResult, TRIAL_RESULT_TOPIC, self._on_result,
                                       RELIABLE_QOS)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="fake-fri-follow", daemon=True)
        self._closed = False
        self.errors = 0

    def start(self) -> TrialListener:
        self._thread.start()
        return self

    def _spin(self) -> None:
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=0.1)

    def _on_command(self, command: Any) -> None:
        from pegimp_ros.core.impedance import ImpedanceError, ImpedanceParameters

        try:
            parameters = ImpedanceParameters.from_message(command.parameters)
            self._follower.on_command(int(command.trial_id), str(command.peg), parameters)
        except (ImpedanceError, ValueError):
            self.errors += 1   # the bridge rejects it too: no trial to follow

    def _on_result(self, result: Any) -> None:
        self._follower.on_result(int(result.trial_id))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        self._context.try_shutdown()
