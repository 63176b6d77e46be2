"""The trial_scheduler node: its settings, its notices in the log, the suggested design's start.

Real rclpy nodes (scheduler, robot bridge, predictor) in one process on loopback DDS.
"""

from __future__ import annotations

import math
import os
import re
import socket
import time
from dataclasses import fields
from pathlib import Path

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from pegimp_ros.campaign.config import CampaignConfig
from pegimp_ros.campaign.designs import DESIGNS
from pegimp_ros.campaign.store import CAMPAIGN_FILE, RESULTS_FILE, TRIALS_FILE, read_plan
from pegimp_ros.nodes.common import NodeParameterError
from pegimp_ros.nodes.trial_scheduler import (
    SCHEDULER_PARAMETERS,
    SchedulerSettings,
    TrialScheduler,
)


def campaign(tmp_path: Path, **changes) -> CampaignConfig:
    values = dict(campaign_id="t", pegs=("square",), design="uniform", count=3,
                  output_dir=str(tmp_path / "campaign"))
    values.update(changes)
    return CampaignConfig(**values)


def defaults(tmp_path: Path, **changes) -> dict:
    """The declared parameters' defaults, as the node reads them, with ``changes``."""
    values = {spec.name: spec.default for spec in SCHEDULER_PARAMETERS}
    values.update(output_dir=str(tmp_path / "campaign"), **changes)
    return values


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def spin_until(executor: SingleThreadedExecutor, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


# --- settings -----------------------------------------------------------------------------------
def test_settings_are_the_declared_parameters_each_once(tmp_path):
    settings = SchedulerSettings.from_parameters(defaults(tmp_path, cells=["/a", "/b"],
                                                          cell_addresses=["robot-a:30001"]))
    assert settings.campaign.cells == ("/a", "/b") and settings.campaign.design == "paper"
    assert settings.cell_address("/a") == "robot-a:30001" and settings.cell_address("/b") == ""
    assert settings.status_period_s == 1.0 and settings.confirm_recording is False
    campaign_names = {f.name for f in fields(CampaignConfig)}
    own_names = {f.name for f in fields(SchedulerSettings)} - {"campaign"}
    assert not campaign_names & own_names
    assert campaign_names | own_names == {spec.name for spec in SCHEDULER_PARAMETERS}
    (design,) = [spec for spec in SCHEDULER_PARAMETERS if spec.name == "design"]
    assert design.choices == DESIGNS


@pytest.mark.parametrize("changes, message", [
    (dict(status_period_s=0.0), "parameter status_period_s = 0.0 is outside 0.05 .. 60"),
    (dict(max_outage_s=math.nan), "parameter max_outage_s = nan is not a finite float"),
    (dict(command_subscribers=1.5), "parameter command_subscribers = 1.5 is not a int"),
    (dict(confirm_recording="yes"), "parameter confirm_recording = 'yes' is not a bool"),
    (dict(cell_addresses=("a:1", "b:2")),
     "parameter cell_addresses names 2 addresses for 1 cell(s)"),
])
def test_settings_refuse_bad_values_with_one_line(tmp_path, changes, message):
    with pytest.raises(NodeParameterError) as error:
        SchedulerSettings(campaign=campaign(tmp_path), **changes)
    assert str(error.value) == message


@pytest.mark.parametrize("changes, message", [
    (dict(design="sideways"), "unknown design 'sideways'"),
    (dict(design="uniform", count=0), "the uniform design needs count > 0"),
    (dict(pegs=["octagon"]), "unknown peg 'octagon'"),
    (dict(colour="red"), "unknown scheduler parameters: colour"),
    (dict(discovery_timeout_s=-1.0), "parameter discovery_timeout_s = -1.0 is outside 0 .. 600"),
])
def test_settings_from_bad_parameters_name_the_problem_in_one_line(tmp_path, changes, message):
    with pytest.raises(NodeParameterError, match=re.escape(message)) as error:
        SchedulerSettings.from_parameters(defaults(tmp_path, **changes))
    assert "\n" not in str(error.value)


# --- notices in the log -------------------------------------------------------------------------
def test_notices_reach_the_log_as_lines_naming_the_cell_and_its_robot(tmp_path, ros_context):
    """An unreachable robot: the back-off and the outage stop are logged as warnings, the
    cell named with its robot's address."""
    import rclpy
    from rcl_interfaces.msg import Log
    from rosutil import Collector

    from pegimp_ros.nodes.robot_bridge import RobotBridge

    port = free_port()  # nothing listens there
    bridge = RobotBridge(context=ros_context, parameter_overrides=[
        Parameter("backend", value="sunrise"), Parameter("port", value=port),
        Parameter("connect_timeout_s", value=0.5)])
    watcher = rclpy.create_node("log_watcher", context=ros_context)
    logs = Collector(watcher, Log, "/rosout", 100)
    scheduler = TrialScheduler(context=ros_context, parameter_overrides=[
        Parameter("design", value="uniform"), Parameter("count", value=2),
        Parameter("output_dir", value=str(tmp_path / "outage")),
        Parameter("max_outage_s", value=2.5),
        Parameter("cell_addresses", value=[f"127.0.0.1:{port}"])])
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (bridge, watcher, scheduler):
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: scheduler.done, 60.0)
        spin_until(executor, lambda: False, 0.3)  # the last log messages arrive
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in (scheduler, watcher, bridge):
            node.destroy_node()
    assert scheduler.exit_code == 3
    warnings = [m.msg for m in logs.messages if m.name == "trial_scheduler" and m.level == 30]
    failing = re.compile(rf"cell / \(127\.0\.0\.1:{port}\): 2 failed attempts in a row "
                         r"\(last: aborted: .+\); next try at \d\d:\d\d:\d\d \(in 2 s\)")
    assert any(failing.fullmatch(line) for line in warnings), warnings
    assert "every cell has failed for more than 2.5 s (--max-outage); stopping" in warnings


# --- the suggested design -----------------------------------------------------------------------
def test_suggested_design_gets_its_plan_from_the_predictor_before_dispatching(
        tmp_path, ros_context):
    """Constructing the scheduler returns without a predictor; it dispatches nothing until the
    predictor (started later) has suggested the sets, then runs exactly those."""
    pytest.importorskip("torch")
    import rclpy
    from rosutil import Collector

    from pegimp_msgs.msg import TrialCommand
    from pegimp_msgs.srv import SuggestImpedance
    from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS
    from pegimp_ros.nodes.common import RELIABLE_QOS
    from pegimp_ros.nodes.predictor import Predictor
    from pegimp_ros.nodes.robot_bridge import RobotBridge

    out = tmp_path / "suggested"
    scheduler = TrialScheduler(context=ros_context, parameter_overrides=[
        Parameter("design", value="suggested"), Parameter("count", value=4),
        Parameter("pegs", value=["hexagon"]), Parameter("seed", value=3),
        Parameter("min_probability", value=0.5), Parameter("service_timeout_s", value=60.0),
        Parameter("output_dir", value=str(out))])
    assert not scheduler.started
    assert not (out / CAMPAIGN_FILE).exists() and not (out / TRIALS_FILE).exists()
    bridge = RobotBridge(context=ros_context, parameter_overrides=[
        Parameter("time_scale", value=0.0), Parameter("wrench_rate_hz", value=0.0)])
    watcher = rclpy.create_node("command_watcher", context=ros_context)
    commands = Collector(watcher, TrialCommand, "/pegimp/trial_command", RELIABLE_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (scheduler, bridge, watcher):
        executor.add_node(node)
    predictor = None
    try:
        # Without the predictor the scheduler spins and waits: no plan, no command.
        for _ in range(20):
            executor.spin_once(timeout_sec=0.02)
        assert not scheduler.started and commands.messages == []
        predictor = Predictor(context=ros_context, parameter_overrides=[
            Parameter("model_path", value=os.environ.get("PEGIMP_TEST_MODEL", ""))])
        executor.add_node(predictor)
        assert spin_until(executor, lambda: scheduler.started, 120.0)
        assert commands.messages == []  # the plan came first
        assert spin_until(executor, lambda: scheduler.done, 120.0)
        client = watcher.create_client(SuggestImpedance, "/pegimp/suggest_impedance")
        future = client.call_async(SuggestImpedance.Request(
            peg="hexagon", count=4, min_probability=0.5, seed=3 + PEGS.index("hexagon")))
        assert spin_until(executor, future.done, 60.0)
        expected = [tuple(getattr(p, n) for n in PARAMETER_NAMES)
                    for p in future.result().parameters]
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in (scheduler, bridge, watcher, predictor):
            if node is not None:
                node.destroy_node()
    assert scheduler.exit_code == 0
    plan = read_plan(out / TRIALS_FILE)
    assert [t.parameters.as_tuple() for t in plan] == expected
    assert [c.trial_id for c in commands.messages] == [0, 1, 2, 3]
    assert len((out / RESULTS_FILE).read_text().splitlines()) == 5


def test_suggested_design_without_predictor_fails_while_spinning_and_frees_the_directory(
        tmp_path, ros_context):
    out = tmp_path / "nopredictor"
    overrides = [Parameter("design", value="suggested"), Parameter("count", value=2),
                 Parameter("service_timeout_s", value=0.1), Parameter("output_dir", value=str(out))]
    scheduler = TrialScheduler(context=ros_context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(scheduler)
    try:
        with pytest.raises(NodeParameterError, match="the suggested design needs the predictor: "
                                                     "service /pegimp/suggest_impedance is not "
                                                     "available after 0.1 s"):
            spin_until(executor, lambda: False, 30.0)
    finally:
        executor.shutdown(timeout_sec=1.0)
        scheduler.destroy_node()
    assert not (out / RESULTS_FILE).exists() and not (out / CAMPAIGN_FILE).exists()
    # The lock is free again: another scheduler may take the directory.
    TrialScheduler(context=ros_context, parameter_overrides=overrides).destroy_node()
