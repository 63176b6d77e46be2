"""The bridge node runs the replay and physics stand-ins by registry name (real loopback DDS)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.campaign.store import RESULTS_FILE, read_results
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.nodes.common import RELIABLE_QOS, NodeParameterError
from pegimp_ros.nodes.robot_bridge import RobotBridge

RECORDED = np.array([
    [100, 120, 900, 6, 8, 150, 0.2, 0.8],   # success
    [1000, 50, 50, 200, 5, 10, 0.9, 0.1],   # failure
], dtype=float)


def _command(trial_id: int, values: np.ndarray) -> TrialCommand:
    command = TrialCommand()
    command.campaign_id = "stand_in"
    command.trial_id = trial_id
    command.attempt = 1
    command.peg = "square"
    command.parameters = ImpedanceParametersMsg(
        **ImpedanceParameters.from_sequence(values).as_dict())
    command.timeout_s = 30.0
    return command


def _run(ros_context, overrides: list[Parameter], commands: list[TrialCommand]):
    import rclpy

    bridge = RobotBridge(context=ros_context, namespace="/stand_in", parameter_overrides=[
        *overrides, Parameter("time_scale", value=0.0), Parameter("wrench_rate_hz", value=20.0)])
    tester = rclpy.create_node("stand_in_tester", context=ros_context)
    results = Collector(tester, TrialResult, "/stand_in/pegimp/trial_result", RELIABLE_QOS)
    publisher = tester.create_publisher(TrialCommand, "/stand_in/pegimp/trial_command",
                                        RELIABLE_QOS)
    try:
        with Spinner(ros_context, bridge, tester):
            assert wait_until(lambda: publisher.get_subscription_count() > 0
                              and bridge.count_subscribers("/stand_in/pegimp/trial_result") > 0)
            for index, command in enumerate(commands):
                publisher.publish(command)
                assert results.wait_count(index + 1, 60.0), f"no result for {command.trial_id}"
            return list(results.messages)
    finally:
        bridge.destroy_node()
        tester.destroy_node()


def test_replay_backend_answers_recorded_sets_and_rejects_others(ros_context, tmp_path: Path):
    write_paper_file(tmp_path / "parameters_square.txt", RECORDED,
                     np.array([True, False]), np.array([True, False]))
    unrecorded = np.array([500, 500, 500, 50, 50, 50, 0.5, 0.5])
    got = _run(ros_context, [Parameter("backend", value="replay"),
                             Parameter("replay_data", value=str(tmp_path))],
               [_command(1, RECORDED[0]), _command(2, RECORDED[1]), _command(3, unrecorded)])
    by_id = {r.trial_id: r for r in got}
    assert by_id[1].outcome == TrialResult.SUCCESS and by_id[1].wrench_samples > 0
    assert by_id[2].outcome == TrialResult.FAILURE
    assert by_id[3].outcome == TrialResult.REJECTED and "not in the replay data" in by_id[3].detail


def test_replay_backend_without_data_is_a_clear_parameter_error(ros_context):
    with pytest.raises(NodeParameterError, match="replay_data"):
        RobotBridge(context=ros_context, parameter_overrides=[Parameter("backend", value="replay")])


def test_physics_backend_runs_a_trial_through_the_bridge(ros_context):
    pytest.importorskip("mujoco", reason="the physics backend needs mujoco (requirements.txt)")
    (result,) = _run(ros_context, [Parameter("backend", value="physics"),
                                   Parameter("seed", value=1)], [_command(7, RECORDED[0])])
    assert result.outcome in (TrialResult.SUCCESS, TrialResult.PARTIAL, TrialResult.FAILURE)
    assert result.backend == "physics" and result.wrench_samples > 0


def _campaign(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", "campaign", *args],
                          capture_output=True, text=True, timeout=240.0,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


@pytest.mark.slow
def test_campaign_on_the_replay_backend_gets_the_recorded_outcomes(tmp_path: Path):
    data = tmp_path / "data"
    data.mkdir()
    write_paper_file(data / "parameters_square.txt", RECORDED,
                     np.array([True, False]), np.array([True, False]))
    design = tmp_path / "design.csv"
    names = ",".join(ImpedanceParameters.from_sequence(RECORDED[0]).as_dict())
    rows = [*RECORDED, [500, 500, 500, 50, 50, 50, 0.5, 0.5]]  # the last one is not recorded
    design.write_text(names + "\n" + "".join(",".join(f"{v:g}" for v in row) + "\n"
                                             for row in rows))
    out = tmp_path / "campaign"
    done = _campaign("--peg", "square", "--design", "file",
                     "--design-file", str(design), "--backend", "replay",
                     "--replay-data", str(data), "--no-predictor", "--no-progress",
                     "--out", str(out))
    assert done.returncode == 0, done.stderr
    outcomes = {row.trial_id: row for row in read_results(out / RESULTS_FILE).values()}
    assert [outcomes[i].outcome for i in sorted(outcomes)] == ["SUCCESS", "FAILURE", "REJECTED"]
    assert "not in the replay data" in outcomes[max(outcomes)].detail


def test_campaign_replay_options_are_checked_before_anything_exists(tmp_path: Path):
    out = tmp_path / "campaign"
    missing = _campaign("--peg", "square", "--backend", "replay", "--out", str(out))
    assert missing.returncode == 2 and "--replay-data" in missing.stderr
    nowhere = _campaign("--peg", "square", "--backend", "replay", "--replay-data",
                        str(tmp_path / "nowhere"), "--out", str(out))
    assert nowhere.returncode == 2 and "no such file" in nowhere.stderr
    assert not out.exists()
