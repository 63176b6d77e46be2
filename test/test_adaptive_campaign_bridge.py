"""robot_bridge counts only trials it ran: a set the replay data lacks is rejected, not run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rclpy.parameter import Parameter
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.nodes.common import RELIABLE_QOS
from pegimp_ros.nodes.robot_bridge import RobotBridge

RECORDED = np.array([[100, 120, 900, 6, 8, 150, 0.2, 0.8]], dtype=float)
UNRECORDED = np.array([500, 500, 500, 50, 50, 50, 0.5, 0.5])


def _command(trial_id: int, values: np.ndarray) -> TrialCommand:
    command = TrialCommand(campaign_id="count", trial_id=trial_id, attempt=1, peg="square",
                           timeout_s=30.0)
    command.parameters = ImpedanceParametersMsg(
        **ImpedanceParameters.from_sequence(values).as_dict())
    return command


def test_rejected_sets_are_not_counted_as_trials_run(ros_context, tmp_path: Path):
    import rclpy

    write_paper_file(tmp_path / "parameters_square.txt", RECORDED, np.array([True]),
                     np.array([True]))
    bridge = RobotBridge(context=ros_context, namespace="/count", parameter_overrides=[
        Parameter("backend", value="replay"), Parameter("replay_data", value=str(tmp_path)),
        Parameter("time_scale", value=0.0), Parameter("wrench_rate_hz", value=20.0)])
    tester = rclpy.create_node("count_tester", context=ros_context)
    results = Collector(tester, TrialResult, "/count/pegimp/trial_result", RELIABLE_QOS)
    publisher = tester.create_publisher(TrialCommand, "/count/pegimp/trial_command",
                                        RELIABLE_QOS)
    try:
        with Spinner(ros_context, bridge, tester):
            assert wait_until(lambda: publisher.get_subscription_count() > 0
                              and bridge.count_subscribers("/count/pegimp/trial_result") > 0)
            for index, values in enumerate([UNRECORDED, RECORDED[0], UNRECORDED]):
                publisher.publish(_command(index, values))
                assert results.wait_count(index + 1, 60.0)
            outcomes = [m.outcome for m in results.messages]
            assert outcomes == [TrialResult.REJECTED, TrialResult.SUCCESS, TrialResult.REJECTED]
            assert bridge.trials_run == 1
    finally:
        bridge.destroy_node()
        tester.destroy_node()
