"""The fake FRI controller's joints follow the bridge's simulated trial (ROS-free)."""

from __future__ import annotations

import time

import numpy as np

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.fri.fake_robot import Q0_RAD
from pegimp_ros.robot.fri.follow import SimTrialFollower
from pegimp_ros.robot.fri.wrench import flange_jacobian
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sim.trajectory import Z_START

PARAMETERS = ImpedanceParameters.from_sequence([350, 350, 500, 20, 35, 35, 0.7, 0.7])


def test_joints_and_force_follow_the_same_trial_the_sim_runs() -> None:
    follower = SimTrialFollower(seed=4, time_scale=1.0, wrench_rate_hz=50.0)
    trace = SimBackend(seed=4, wrench_rate_hz=50.0).simulate(TrialRequest(7, "square",
                                                                          PARAMETERS))
    # Before any trial: the start pose, no contact.
    idle = follower(0.0)
    assert np.allclose(idle.position, Q0_RAD) and not any(idle.external_force)
    started = time.monotonic()
    follower.on_command(7, "square", PARAMETERS, received_at=started)
    # Sample i of the trial is what the arm shows at its time after the command.
    for i in (10, trace.t_s.size // 2, trace.t_s.size - 5):
        follower._started = time.monotonic() - float(trace.t_s[i]) - 1e-4
        state = follower(0.0)
        assert np.allclose(state.external_force[:3], trace.force[i])
        dz = float(trace.tcp_z_m[i]) - Z_START
        # The joint offset moves the flange by dz along z only (first order).
        jacobian = flange_jacobian(Q0_RAD)
        moved = jacobian @ (np.asarray(state.position) - np.asarray(Q0_RAD))
        assert abs(moved[2] - dz) < 1e-9 and np.allclose(moved[[0, 1, 3, 4, 5]], 0, atol=1e-9)
        expected = flange_jacobian(state.position).T @ np.asarray(state.external_force)
        assert np.allclose(state.external_torque, expected)
    # After the trial: the pose it ended in (lifted out), no contact.
    follower._started = time.monotonic() - trace.duration_s - 1.0
    after = follower(0.0)
    assert not any(after.external_force) and not any(after.external_torque)
    moved = flange_jacobian(Q0_RAD) @ (np.asarray(after.position) - np.asarray(Q0_RAD))
    assert abs(moved[2] - (float(trace.tcp_z_m[-1]) - Z_START)) < 1e-9
    assert follower.trials == 1 and follower.last_trial_id == 7


def test_as_fast_as_possible_shows_the_trials_last_pose_at_once() -> None:
    follower = SimTrialFollower(seed=4, time_scale=0.0)
    follower.on_command(3, "hexagon", PARAMETERS)
    trace = SimBackend(seed=4).simulate(TrialRequest(3, "hexagon", PARAMETERS))
    state = follower(0.0)
    moved = flange_jacobian(Q0_RAD) @ (np.asarray(state.position) - np.asarray(Q0_RAD))
    assert abs(moved[2] - (float(trace.tcp_z_m[-1]) - Z_START)) < 1e-9
    assert not any(state.external_force)


def test_an_aborted_trial_stops_the_arm_where_it_was() -> None:
    follower = SimTrialFollower(seed=4, time_scale=1.0, wrench_rate_hz=50.0)
    trace = SimBackend(seed=4, wrench_rate_hz=50.0).simulate(TrialRequest(5, "square",
                                                                          PARAMETERS))
    middle = float(trace.t_s[trace.t_s.size // 2])
    follower.on_command(5, "square", PARAMETERS, received_at=time.monotonic() - middle)
    during = follower(0.0)
    follower.on_result(4)   # another trial's result changes nothing
    assert follower._series is not None
    follower.on_result(5)
    stopped = follower(0.0)
    assert not any(stopped.external_force)
    assert np.allclose(stopped.position, during.position, atol=1e-3)
    assert not np.allclose(stopped.position, Q0_RAD, atol=1e-3)
