"""A backend describes itself: its registry entry alone makes it a bridge backend and a CLI choice.

The ``echo`` backend below is registered the way a new backend is (an entry in ``BACKENDS``),
then found in the bridge's parameters, its ``--help``, the ``--backend`` choices and help of
``pegimp campaign`` and ``pegimp cell``, and run by a real bridge node on loopback DDS.
"""

from __future__ import annotations

import math
import threading

import pytest
from rclpy.parameter import Parameter
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.cli.main import build_parser
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.nodes import robot_bridge
from pegimp_ros.nodes.common import RELIABLE_QOS
from pegimp_ros.nodes.convert import NotRun, trial_result
from pegimp_ros.robot.base import (
    BackendOption,
    ReportsFriStatus,
    RobotBackend,
    RobotSideResult,
    TrialRequest,
    WrenchCallback,
)
from pegimp_ros.robot.errors import BackendOptionError
from pegimp_ros.robot.registry import BACKENDS, all_backend_options, backend_help
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sunrise.backend import SunriseBackend

#: k_x of a set the echo backend refuses as invalid (a detail without the usual wording).
REFUSED_K_X = 999.0
#: k_x of a set the echo backend refuses as busy-like, with a detail that reads like an
#: invalid command: ``command_invalid`` must still be False.
LOOKALIKE_K_X = 888.0


class EchoBackend(RobotBackend):
    """A stand-in that ends every trial as SUCCESS, reporting its one option in the detail."""

    name = "echo"
    summary = "answers every trial with its echo level"
    options = (BackendOption("echo_level", 3, "how loud the echo is", 0, 10),)

    def __init__(self, echo_level: int = 3) -> None:
        self.echo_level = echo_level
        super().__init__()

    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        k_x = request.parameters.k_x
        if k_x == REFUSED_K_X:
            return RobotSideResult(Outcome.REJECTED, "the echo refuses this set", 0.0, math.nan,
                                   math.nan, expected_samples=0, started=False, invalid=True)
        if k_x == LOOKALIKE_K_X:
            return RobotSideResult(Outcome.REJECTED, "invalid trial command (but only today)",
                                   0.0, math.nan, math.nan, expected_samples=0, started=False)
        return RobotSideResult(Outcome.SUCCESS, f"success; echo {self.echo_level}", 1.0, 0.05,
                               -0.204)


class ClashingEchoBackend(EchoBackend):
    """Declares ``echo_level`` with another default than ``echo`` does."""

    name = "clash"
    options = (BackendOption("echo_level", 5, "how loud the echo is", 0, 10),)


@pytest.fixture
def echo_registered(monkeypatch: pytest.MonkeyPatch) -> None:
    """``echo`` in the registry, as a new backend's entry would put it there."""
    monkeypatch.setitem(BACKENDS, "echo", (__name__, "EchoBackend"))


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_a_registered_backend_is_a_bridge_parameter_and_in_the_bridge_help(
        echo_registered: None, capsys: pytest.CaptureFixture[str]) -> None:
    specs = {spec.name: spec for spec in robot_bridge.bridge_parameters()}
    assert "echo" in specs["backend"].choices
    echo_level = specs["echo_level"]
    assert (echo_level.default, echo_level.min_value, echo_level.max_value) == (3, 0, 10)
    assert echo_level.description == "how loud the echo is (echo)"
    # Options several backends share are declared once, naming every backend taking them.
    assert specs["seed"].description.endswith("(sim, replay, physics)")
    assert robot_bridge.main(["robot_bridge", "--help"]) == 0
    out = capsys.readouterr().out
    assert "echo_level  (int; default 3; range 0 .. 10)" in out
    assert "echo: answers every trial with its echo level" in out


@pytest.mark.parametrize("command, default", [("campaign", "sim"), ("cell", "sunrise")])
def test_a_registered_backend_is_a_backend_choice_with_its_summary(
        echo_registered: None, capsys: pytest.CaptureFixture[str], command: str,
        default: str) -> None:
    assert "echo: answers every trial with its echo level" in backend_help()
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    out = _flat(capsys.readouterr().out)
    assert "--backend {sim,sunrise,replay,physics,echo}" in out
    for name in BACKENDS:
        assert f"{name}: " in out
    assert f"echo: answers every trial with its echo level (default {default})" in out


def test_a_backend_option_is_a_command_line_flag_that_reaches_the_bridge(
        echo_registered: None, capsys: pytest.CaptureFixture[str]) -> None:
    from pegimp_ros.cli import cell

    with pytest.raises(SystemExit):
        build_parser().parse_args(["campaign", "--help"])
    assert "--echo-level ECHO_LEVEL how loud the echo is (echo; default 3)" in _flat(
        capsys.readouterr().out)
    args = build_parser().parse_args(["cell", "--namespace", "/c1", "--backend", "echo",
                                      "--echo-level", "7"])
    parameters = cell._bridge_parameters(args)
    assert parameters["backend"] == "echo" and parameters["echo_level"] == 7
    # Only the chosen backend's options go to its bridge.
    assert "host" not in parameters and "time_scale" not in parameters
    with pytest.raises(SystemExit):
        build_parser().parse_args(["cell", "--namespace", "/c1", "--echo-level", "11"])
    assert "--echo-level: must be within [0, 10], got 11" in capsys.readouterr().err


def test_two_backends_declaring_one_option_differently_is_an_error(
        echo_registered: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(BACKENDS, "clash", (__name__, "ClashingEchoBackend"))
    with pytest.raises(BackendOptionError, match="echo_level"):
        all_backend_options()


def _command(trial_id: int, k_x: float = 500.0) -> TrialCommand:
    command = TrialCommand()
    command.campaign_id = "echo"
    command.trial_id = trial_id
    command.attempt = 1
    command.peg = "square"
    command.parameters = ImpedanceParametersMsg(**ImpedanceParameters(
        k_x, 500.0, 500.0, 50.0, 50.0, 50.0, 0.5, 0.5).as_dict())
    command.timeout_s = 0.0
    return command


def test_the_bridge_runs_a_registered_backend_with_its_option_and_the_invalid_flag(
        echo_registered: None, ros_context) -> None:
    """The option reaches the backend's constructor; ``command_invalid`` is the backend's
    explicit flag, whatever the detail says."""
    import rclpy

    bridge = robot_bridge.RobotBridge(context=ros_context, namespace="/echo", parameter_overrides=[
        Parameter("backend", value="echo"), Parameter("echo_level", value=7)])
    tester = rclpy.create_node("echo_tester", context=ros_context)
    results = Collector(tester, TrialResult, "/echo/pegimp/trial_result", RELIABLE_QOS)
    publisher = tester.create_publisher(TrialCommand, "/echo/pegimp/trial_command", RELIABLE_QOS)
    try:
        assert bridge.get_parameter("echo_level").value == 7
        assert isinstance(bridge.backend, EchoBackend) and bridge.backend.echo_level == 7
        with Spinner(ros_context, bridge, tester):
            assert wait_until(lambda: publisher.get_subscription_count() > 0
                              and bridge.count_subscribers("/echo/pegimp/trial_result") > 0)
            commands = [_command(1), _command(2, REFUSED_K_X), _command(3, LOOKALIKE_K_X)]
            for count, command in enumerate(commands, start=1):
                publisher.publish(command)
                assert results.wait_count(count, 20.0), f"no result for {command.trial_id}"
    finally:
        bridge.destroy_node()
        tester.destroy_node()
    ran, refused, lookalike = sorted(results.messages, key=lambda r: r.trial_id)
    assert ran.outcome == TrialResult.SUCCESS and ran.detail == "success; echo 7"
    assert ran.backend == "echo" and ran.trial_started and not ran.command_invalid
    assert refused.outcome == TrialResult.REJECTED and refused.command_invalid
    assert not refused.trial_started
    assert lookalike.outcome == TrialResult.REJECTED and not lookalike.command_invalid


def test_one_function_fills_every_field_of_a_result_not_run() -> None:
    command = _command(4)
    command.header.frame_id = "cell_frame"
    stamp = command.header.stamp
    stamp.sec = 12
    result = trial_result(command, NotRun(Outcome.REJECTED, "invalid trial command: x",
                                          invalid=True), "sim", stamp)
    expected = {
        "campaign_id": "echo", "trial_id": 4, "attempt": 1, "peg": "square",
        "parameters": command.parameters, "outcome": TrialResult.REJECTED,
        "detail": "invalid trial command: x", "duration_s": 0.0, "backend": "sim",
        "wrench_samples": 0, "trial_started": False, "command_invalid": True,
        "wrench_samples_expected": 0,
    }
    fields = set(TrialResult.get_fields_and_field_types())
    assert fields == set(expected) | {"header", "insertion_depth_m", "peak_wrench", "final_z_m"}
    for name, value in expected.items():
        assert getattr(result, name) == value, name
    assert (result.header.frame_id, result.header.stamp.sec) == ("cell_frame", 12)
    assert math.isnan(result.insertion_depth_m) and math.isnan(result.final_z_m)
    assert result.peak_wrench.force.z == 0.0
    assert not trial_result(command, NotRun(Outcome.ABORTED, "bridge shut down"), "sim",
                            stamp).command_invalid


def test_the_fri_status_is_a_typed_capability() -> None:
    sunrise = SunriseBackend(port=1, connect_timeout_s=0.5, read_timeout_s=1.0,
                             heartbeat_period_s=0.5, connect_in_background=False)
    sim = SimBackend()
    try:
        assert isinstance(sunrise, ReportsFriStatus) and sunrise.fri_status is None
        assert not isinstance(sim, ReportsFriStatus)
    finally:
        sunrise.close()
        sim.close()
