"""The robot_bridge node on real DDS (loopback): results, rejection, namespaces, diagnostics."""

from __future__ import annotations

import collections
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from helpers import just_inside, just_outside, near_limit_cases
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS, RENDERABLE_LIMITS, ImpedanceParameters
from pegimp_ros.nodes.common import RELIABLE_QOS, SENSOR_QOS
from pegimp_ros.nodes.robot_bridge import RobotBridge

GOOD = ImpedanceParameters(600, 600, 800, 5, 120, 120, 0.7, 0.7)


def make_command(trial_id: int, values: dict[str, float] | None = None, peg: str = "square",
                 campaign: str = "c1", timeout_s: float = 10.0) -> TrialCommand:
    command = TrialCommand()
    command.campaign_id = campaign
    command.trial_id = trial_id
    command.attempt = 1
    command.peg = peg
    command.parameters = ImpedanceParametersMsg(**(values or GOOD.as_dict()))
    command.timeout_s = timeout_s
    return command


@pytest.fixture(params=["sim", "sunrise"])
def robot_side(request):
    """Bridge parameters for the sim, or for the sunrise backend against the fake server."""
    if request.param == "sim":
        yield [Parameter("backend", value="sim"), Parameter("time_scale", value=0.0),
               Parameter("wrench_rate_hz", value=50.0), Parameter("seed", value=3)], None
        return
    from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer

    with FakeSunriseServer(seed=3, time_scale=0.0, wrench_rate_hz=50.0) as server:
        # A generous silence limit: the fake server shares this process (and a loaded
        # machine) with the bridge; losing the link is tested in test_sunrise_faults.py.
        yield [Parameter("backend", value="sunrise"), Parameter("port", value=server.port),
               Parameter("read_timeout_s", value=10.0)], server


@pytest.fixture
def bridge_graph(ros_context, robot_side):
    """A bridge in namespace /cell7 (sim, or sunrise over loopback TCP) and a test node."""
    import rclpy

    overrides, server = robot_side
    bridge = RobotBridge(context=ros_context, namespace="/cell7", parameter_overrides=[
        *overrides, Parameter("diagnostics_period_s", value=0.2)])
    bridge.fake_server = server
    tester = rclpy.create_node("bridge_tester", context=ros_context)
    results = Collector(tester, TrialResult, "/cell7/pegimp/trial_result", RELIABLE_QOS)
    wrenches = Collector(tester, WrenchStamped, "/cell7/pegimp/wrench", SENSOR_QOS)
    diagnostics = Collector(tester, DiagnosticArray, "/diagnostics", 10)
    publisher = tester.create_publisher(TrialCommand, "/cell7/pegimp/trial_command", RELIABLE_QOS)
    with Spinner(ros_context, bridge, tester):
        assert wait_until(lambda: publisher.get_subscription_count() > 0
                          and bridge.count_subscribers("/cell7/pegimp/trial_result") > 0)
        yield bridge, publisher, results, wrenches, diagnostics
    bridge.destroy_node()
    tester.destroy_node()


def test_one_result_per_command_echoing_ids(bridge_graph):
    bridge, publisher, results, wrenches, _ = bridge_graph
    for trial_id in range(5):
        publisher.publish(make_command(trial_id))
        assert results.wait_count(trial_id + 1), f"no result for trial {trial_id}"
    assert [r.trial_id for r in results.messages] == list(range(5))
    for result in results.messages:
        assert result.campaign_id == "c1" and result.attempt == 1
        assert result.outcome in (TrialResult.SUCCESS, TrialResult.PARTIAL, TrialResult.FAILURE)
        assert result.backend == bridge.config.backend
        assert ImpedanceParameters.from_message(result.parameters) == GOOD
        assert result.wrench_samples > 0
    assert wrenches.wait_count(1)
    assert wrenches.messages[0].header.frame_id == "lbr_tcp"


def test_invalid_set_is_rejected_with_reason(bridge_graph):
    _, publisher, results, _, _ = bridge_graph
    bad = GOOD.as_dict() | {"k_z": 5000.0}
    publisher.publish(make_command(1, bad))
    publisher.publish(make_command(2, GOOD.as_dict() | {"zeta_r": math.nan}))
    publisher.publish(make_command(3, peg="octagon"))
    assert results.wait_count(3)
    by_id = {r.trial_id: r for r in results.messages}
    assert all(r.outcome == TrialResult.REJECTED for r in by_id.values())
    assert "k_z" in by_id[1].detail and "1000" in by_id[1].detail
    assert "zeta_r" in by_id[2].detail and "NaN" in by_id[2].detail
    assert "octagon" in by_id[3].detail


def test_each_bound_of_each_field_is_held_by_the_bridge(bridge_graph):
    """Just outside either bound of any field: rejected naming the field, nothing reaches the
    robot; on the bound and just inside: the trial runs with exactly that value."""
    bridge, publisher, results, _, _ = bridge_graph
    server = bridge.fake_server
    counts = {True: 0, False: 0}
    for trial_id, (name, value, valid) in enumerate(near_limit_cases(), start=800):
        publisher.publish(make_command(trial_id, GOOD.as_dict() | {name: value}))
        assert results.wait_for(lambda m, t=trial_id: any(r.trial_id == t for r in m)), trial_id
        (result,) = [r for r in results.messages if r.trial_id == trial_id]
        counts[valid] += 1
        if valid:
            assert result.outcome in FINAL and result.trial_started, (name, value, result.detail)
            assert getattr(result.parameters, name) == value
        else:
            assert result.outcome == TrialResult.REJECTED and result.command_invalid, (name, value)
            assert name in result.detail and not result.trial_started
            assert result.wrench_samples == 0
    assert counts == {True: 48, False: 48}, counts  # both paths, every field and bound
    if server is not None:  # what reached the socket: the valid trials, nothing else
        assert server.received_invalid == 0 and server.received_trials == counts[True]


def test_command_while_running_is_rejected(ros_context):
    import rclpy

    bridge = RobotBridge(context=ros_context, parameter_overrides=[
        Parameter("time_scale", value=0.2), Parameter("wrench_rate_hz", value=10.0)])
    tester = rclpy.create_node("busy_tester", context=ros_context)
    results = Collector(tester, TrialResult, "/pegimp/trial_result", RELIABLE_QOS)
    publisher = tester.create_publisher(TrialCommand, "/pegimp/trial_command", RELIABLE_QOS)
    with Spinner(ros_context, bridge, tester):
        assert wait_until(lambda: publisher.get_subscription_count() > 0)
        publisher.publish(make_command(1, timeout_s=60.0))
        assert wait_until(lambda: bridge.backend.busy)
        publisher.publish(make_command(2))
        assert results.wait_for(lambda m: any(r.trial_id == 2 for r in m))
        second = next(r for r in results.messages if r.trial_id == 2)
        assert second.outcome == TrialResult.REJECTED and "busy" in second.detail
        # Shutdown aborts the running trial, and its one result still goes out.
        bridge.destroy_node()
        assert results.wait_for(lambda m: any(r.trial_id == 1 for r in m))
        first = next(r for r in results.messages if r.trial_id == 1)
        assert first.outcome == TrialResult.ABORTED
    tester.destroy_node()


def test_diagnostics_report_connection(bridge_graph):
    _, _, _, _, diagnostics = bridge_graph
    assert diagnostics.wait_for(lambda m: any(
        s.name.startswith("/cell7/robot_bridge") for a in m for s in a.status))
    status = next(s for a in diagnostics.messages for s in a.status
                  if s.name.startswith("/cell7/robot_bridge"))
    assert diagnostics.wait_for(lambda m: any(
        kv.key == "connection" and kv.value == "connected"
        for a in m for s in a.status for kv in s.values))
    values = {kv.key: kv.value for kv in status.values}
    assert values["backend"] in ("sim", "sunrise")


def _valid_values() -> st.SearchStrategy[dict[str, float]]:
    """A valid set; each field anywhere in its range or on / within 0.1 % of a bound."""
    return st.fixed_dictionaries({n: st.one_of(st.floats(RENDERABLE_LIMITS[n].low,
                                                         RENDERABLE_LIMITS[n].high),
                                               just_inside(n)) for n in PARAMETER_NAMES})


def _bad_field(name: str) -> st.SearchStrategy[tuple[str, float]]:
    """``(name, value)``: a value field ``name`` must refuse, most often just outside it."""
    far = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e9]),
                    st.floats(1001.0, 1e12), st.floats(-1e12, 0.09))
    return st.tuples(st.just(name), st.one_of(just_outside(name), far))


def _invalid_values() -> st.SearchStrategy[dict[str, float]]:
    bad = st.lists(st.sampled_from(PARAMETER_NAMES).flatmap(_bad_field), min_size=1, max_size=3)
    return st.tuples(_valid_values(), bad).map(lambda p: p[0] | dict(p[1]))


def _near_limit(values: dict[str, float]) -> bool:
    """Every out-of-range field of ``values`` lies within 10 % beyond its bound."""
    outside = [(n, v) for n, v in values.items() if v not in RENDERABLE_LIMITS[n]]
    return bool(outside) and all(
        RENDERABLE_LIMITS[n].low * 0.9 <= v <= RENDERABLE_LIMITS[n].high * 1.1 for n, v in outside)


#: ROS strings are UTF-8 and end at a NUL character, so drawn text has neither a NUL nor a lone
#: surrogate (which has no UTF-8 form).
NO_NUL = st.characters(exclude_categories=("Cs",), exclude_characters="\x00")
VALID_PEGS = st.sampled_from(["triangle", "square", "hexagon", "cylinder"])
INVALID_PEGS = st.one_of(st.sampled_from(["", "octagon", "Square", "square ", "sq\u00e4re"]),
                         st.text(NO_NUL, max_size=30).filter(lambda t: t not in PEGS))
VALID_TIMEOUTS = st.one_of(st.just(0.0), st.floats(0.5, 1e6))
INVALID_TIMEOUTS = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -1.0, -1e-9]),
                             st.floats(max_value=-1e-6, allow_infinity=True))


@st.composite
def random_command(draw) -> tuple[dict, bool]:
    """Every field drawn; the command is invalid in 0..3 of parameters, peg and timeout."""
    broken = draw(st.sets(st.sampled_from(["parameters", "peg", "timeout"]), max_size=3))
    fields = {
        "values": draw(_invalid_values() if "parameters" in broken else _valid_values()),
        "peg": draw(INVALID_PEGS if "peg" in broken else VALID_PEGS),
        "timeout_s": draw(INVALID_TIMEOUTS if "timeout" in broken else VALID_TIMEOUTS),
        "campaign": draw(st.text(NO_NUL, max_size=40)),
        "attempt": draw(st.integers(0, 2**32 - 1)),
    }
    return fields, not broken


FINAL = (TrialResult.SUCCESS, TrialResult.PARTIAL, TrialResult.FAILURE)


def test_random_commands_get_exactly_one_result_and_the_bridge_keeps_working(bridge_graph):
    """Random commands in random batches: one result each, only valid sets reach the robot.

    After every batch a valid trial still runs (a bad command must not brick the bridge).
    """
    bridge, publisher, results, _, _ = bridge_graph
    server = bridge.fake_server
    seen = {"valid": 0, "invalid": 0, "near_limit": 0, "ran": 0, "busy": 0}
    next_id = [100_000]

    @settings(max_examples=40, deadline=None)
    @given(batch=st.lists(random_command(), min_size=1, max_size=25))
    def check(batch):
        sent = {}
        for fields, valid in batch:
            next_id[0] += 1
            command = make_command(next_id[0], fields["values"], peg=fields["peg"],
                                   campaign=fields["campaign"], timeout_s=fields["timeout_s"])
            command.attempt = fields["attempt"]
            sent[next_id[0]] = (command, valid)
        before = len(results.messages)
        trials_before = server.received_trials if server is not None else 0
        for command, _ in sent.values():
            publisher.publish(command)
        assert results.wait_count(before + len(sent), 20.0), "a command got no result"
        # A valid probe after the batch must run (the bridge is idle again by then).
        next_id[0] += 1
        probe = next_id[0]
        assert wait_until(lambda: not bridge.backend.busy)
        publisher.publish(make_command(probe))
        assert results.wait_for(lambda m: any(r.trial_id == probe for r in m), 20.0)
        got = [r for r in results.messages[before:] if r.trial_id in sent]
        assert sorted(r.trial_id for r in got) == sorted(sent), "not exactly one result each"
        for result in got:
            command, valid = sent[result.trial_id]
            assert result.campaign_id == command.campaign_id
            assert result.attempt == command.attempt
            if valid:
                seen["valid"] += 1
                assert not result.command_invalid
                if result.outcome == TrialResult.REJECTED:
                    seen["busy"] += 1
                    assert "busy" in result.detail
                else:
                    seen["ran"] += 1
                    assert result.outcome in FINAL and result.trial_started
            else:
                seen["invalid"] += 1
                values = {n: getattr(command.parameters, n) for n in PARAMETER_NAMES}
                seen["near_limit"] += _near_limit(values)
                assert result.outcome == TrialResult.REJECTED and result.command_invalid
                assert result.wrench_samples == 0 and "invalid trial command" in result.detail
                assert not result.trial_started
        (last,) = [r for r in results.messages if r.trial_id == probe]
        assert last.outcome in FINAL, last.detail
        if server is not None:  # the robot side saw every trial that ran, and nothing else
            assert server.received_invalid == 0
            started = sum(1 for r in got if r.trial_started) + 1
            assert server.received_trials - trials_before == started

    check()
    print(f"commands: {seen}")
    assert seen["valid"] >= 20 and seen["invalid"] >= 20 and seen["ran"] >= 5, seen
    assert seen["near_limit"] >= 10, seen


def test_burst_of_commands_each_get_one_result(bridge_graph):
    """90 commands at once (more than one can run): one result each, then a trial runs."""
    _, publisher, results, _, _ = bridge_graph
    for trial_id in range(500, 590):
        publisher.publish(make_command(trial_id, timeout_s=math.inf if trial_id % 3 == 0
                                       else 10.0))
    assert results.wait_count(90, 30.0)
    by_id = collections.Counter(r.trial_id for r in results.messages)
    assert sorted(by_id) == list(range(500, 590)) and set(by_id.values()) == {1}
    infinite = [r for r in results.messages if r.trial_id % 3 == 0]
    assert all(r.outcome == TrialResult.REJECTED and "timeout_s" in r.detail for r in infinite)
    publisher.publish(make_command(600))
    assert results.wait_for(lambda m: any(r.trial_id == 600 and r.outcome in FINAL for r in m))


def test_unexpected_backend_exception_aborts_the_trial_and_the_bridge_recovers(bridge_graph):
    """A bug in the backend (any exception) is one ABORTED result and ERROR diagnostics."""
    bridge, publisher, results, _, diagnostics = bridge_graph
    backend = bridge.backend
    original = backend.run_trial

    def broken(request, on_wrench=None):
        raise KeyError("simulated bug")

    backend.run_trial = broken
    try:
        publisher.publish(make_command(700))
        assert results.wait_for(lambda m: any(r.trial_id == 700 for r in m))
        (result,) = [r for r in results.messages if r.trial_id == 700]
        assert result.outcome == TrialResult.ABORTED and "KeyError" in result.detail
        assert diagnostics.wait_for(lambda m: any(
            s.level == DiagnosticStatus.ERROR and "KeyError" in s.message
            for a in m for s in a.status))
    finally:
        backend.run_trial = original
    publisher.publish(make_command(701))
    assert results.wait_for(lambda m: any(r.trial_id == 701 and r.outcome in FINAL for r in m))
    count = len(diagnostics.messages)
    assert diagnostics.wait_for(lambda m: len(m) > count + 1 and all(
        s.level == DiagnosticStatus.OK for s in m[-1].status))
