"""One behaviour suite for every robot backend: ``sim`` directly, ``sunrise`` over loopback TCP.

The ``sunrise`` backend talks to :class:`FakeSunriseServer` (driven by the sim) through a real
socket on 127.0.0.1, so both must give the same outcomes for the same seed.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import pytest
from helpers import unchecked

from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceError, ImpedanceParameters
from pegimp_ros.robot.base import (
    BackendResult,
    ConnectionState,
    Outcome,
    RobotBackend,
    TrialRequest,
    WrenchSample,
)
from pegimp_ros.robot.errors import BackendClosedError, RobotBusyError
from pegimp_ros.robot.registry import backend_class
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sunrise.backend import SunriseBackend
from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer

WAIT_S = 20.0
SETS = [
    ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7),
    ImpedanceParameters(100.0, 120.0, 900.0, 6.0, 8.0, 150.0, 0.2, 0.8),
    ImpedanceParameters(1000.0, 50.0, 50.0, 200.0, 5.0, 10.0, 0.9, 0.1),
    ImpedanceParameters(200.0, 250.0, 300.0, 7.0, 9.0, 10.0, 0.3, 0.3),
]


@dataclass
class Harness:
    """A backend under test, and the fake robot side when there is one."""

    kind: str
    backend: RobotBackend
    server: FakeSunriseServer | None = None
    extra: list = field(default_factory=list)


Factory = Callable[..., Harness]


@pytest.fixture(params=["sim", "sunrise"])
def make(request: pytest.FixtureRequest) -> Iterator[Factory]:
    made: list[Harness] = []

    def factory(seed: int = 0, time_scale: float = 0.0, wrench_rate_hz: float = 100.0) -> Harness:
        if request.param == "sim":
            harness = Harness("sim", SimBackend(seed=seed, time_scale=time_scale,
                                                wrench_rate_hz=wrench_rate_hz))
        else:
            server = FakeSunriseServer(seed=seed, time_scale=time_scale,
                                       wrench_rate_hz=wrench_rate_hz).start()
            backend = backend_class("sunrise")(port=server.port, connect_timeout_s=3.0,
                                               read_timeout_s=2.0, heartbeat_period_s=0.5)
            harness = Harness("sunrise", backend, server)
        made.append(harness)
        return harness

    yield factory
    for harness in made:
        harness.backend.close()
        if harness.server is not None:
            harness.server.stop()


def run_in_thread(backend: RobotBackend, request: TrialRequest,
                  on_wrench: Callable[[WrenchSample], None]) -> tuple[threading.Thread, list]:
    box: list = []

    def target() -> None:
        try:
            box.append(backend.run_trial(request, on_wrench))
        except BaseException as error:  # noqa: BLE001 - handed to the test thread
            box.append(error)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, box


def test_trials_report_the_sims_outcomes_for_the_same_seed(make: Factory) -> None:
    harness = make(seed=7)
    reference = SimBackend(seed=7)
    try:
        outcomes = []
        for trial_id in range(24):
            request = TrialRequest(trial_id, ("square", "triangle", "hexagon", "cylinder")[
                trial_id % 4], SETS[trial_id % len(SETS)])
            report = harness.backend.run_trial(request)
            expected = reference.simulate(request)
            assert report.outcome is expected.outcome
            assert report.outcome in (Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)
            assert report.final_z_m == pytest.approx(expected.final_z_m, abs=1e-12)
            assert report.insertion_depth_m == pytest.approx(expected.insertion_depth_m,
                                                             abs=1e-12)
            assert report.duration_s == pytest.approx(expected.duration_s)
            assert report.backend == harness.kind and report.trial_id == trial_id
            assert report.detail.startswith(report.outcome.name.lower())
            outcomes.append(report.outcome)
        assert len(set(outcomes)) >= 2, "24 trials over four pegs should not all end alike"
    finally:
        reference.close()
    if harness.server is not None:
        assert harness.server.received_trials == 24
        assert harness.server.received_invalid == 0


def test_wrench_samples_stream_at_100_hz_of_simulated_time(make: Factory) -> None:
    harness = make(seed=3, wrench_rate_hz=200.0)
    samples: list[WrenchSample] = []
    request = TrialRequest(5, "square", SETS[0])
    report = harness.backend.run_trial(request, samples.append)
    assert report.wrench_samples == len(samples) > 0
    times = [s.t_s for s in samples]
    assert all(b > a for a, b in zip(times, times[1:])), "timestamps strictly increase"
    assert max(b - a for a, b in zip(times, times[1:])) <= 1.0 / 100.0 + 1e-9
    assert len(samples) / report.duration_s >= 100.0
    # The series is the sim's own, value for value (the wire format loses nothing).
    with SimBackend(seed=3, wrench_rate_hz=200.0) as reference:
        trace = reference.simulate(request)
    assert len(samples) == len(trace.t_s)
    assert [s.force for s in samples[::97]] == [tuple(f) for f in trace.force.tolist()[::97]]
    assert [s.tcp_z_m for s in samples[::97]] == trace.tcp_z_m.tolist()[::97]
    assert abs(report.peak_force[2]) == max(abs(s.force[2]) for s in samples) > 0.0


def test_abort_ends_a_running_trial_as_aborted(make: Factory) -> None:
    harness = make(time_scale=0.2)
    first = threading.Event()
    thread, box = run_in_thread(harness.backend, TrialRequest(1, "square", SETS[0]),
                                lambda sample: first.set())
    assert first.wait(WAIT_S), "no wrench sample arrived"
    harness.backend.abort()
    thread.join(WAIT_S)
    assert not thread.is_alive()
    report = box[0]
    assert isinstance(report, BackendResult), report
    assert report.outcome is Outcome.ABORTED
    assert report.duration_s < 20.0, "aborted long before the simulated 22 s trial ended"
    if harness.server is not None:
        assert harness.server.aborts_received >= 1
    assert not harness.backend.busy


def test_close_twice_and_closed_backend_refuses_trials(make: Factory) -> None:
    harness = make()
    assert harness.backend.run_trial(TrialRequest(1, "cylinder", SETS[1])).outcome in (
        Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)
    harness.backend.close()
    harness.backend.close()
    assert harness.backend.closed
    assert harness.backend.connection_state is ConnectionState.CLOSED
    with pytest.raises(BackendClosedError):
        harness.backend.run_trial(TrialRequest(2, "cylinder", SETS[1]))


@pytest.mark.parametrize("index, value", [(0, math.nan), (3, math.inf), (6, -0.5), (2, 5000.0),
                                          (7, 0.95), (4, 4.0)])
def test_invalid_parameters_raise_before_anything_is_sent(make: Factory, index: int,
                                                          value: float) -> None:
    """An invalid set or peg cannot become a request; one that bypasses the value object
    anyway is refused by the Sunrise encoder, the last guard before the robot's socket."""
    harness = make()
    values = list(SETS[0].as_tuple())
    values[index] = value
    with pytest.raises(ImpedanceError, match=PARAMETER_NAMES[index]):
        TrialRequest(1, "square", ImpedanceParameters.from_sequence(values))
    with pytest.raises(ImpedanceError, match="peg"):
        TrialRequest(2, "star", SETS[0])
    if harness.server is not None:
        with pytest.raises(ImpedanceError, match=PARAMETER_NAMES[index]):
            harness.backend.run_trial(TrialRequest(1, "square", unchecked(values)))
        assert harness.server.received_trials == 0
        assert harness.server.received_invalid == 0
    # The backend is not left busy or broken.
    assert harness.backend.run_trial(TrialRequest(3, "square", SETS[0])).outcome is not \
        Outcome.ABORTED


def test_second_trial_while_busy_raises_busy(make: Factory) -> None:
    harness = make(time_scale=0.2)
    first = threading.Event()
    thread, box = run_in_thread(harness.backend, TrialRequest(1, "hexagon", SETS[2]),
                                lambda sample: first.set())
    assert first.wait(WAIT_S)
    assert harness.backend.busy
    with pytest.raises(RobotBusyError):
        harness.backend.run_trial(TrialRequest(2, "hexagon", SETS[2]))
    harness.backend.abort()
    thread.join(WAIT_S)
    assert isinstance(box[0], BackendResult) and box[0].outcome is Outcome.ABORTED
    if harness.server is not None:
        assert harness.server.received_trials == 1


def test_sunrise_backend_keeps_the_bridge_constructor_signature() -> None:
    backend = SunriseBackend(host="127.0.0.1", port=1, connect_timeout_s=0.5, read_timeout_s=1.0,
                             heartbeat_period_s=0.5, reconnect_backoff_s=(0.5, 8.0),
                             connect_in_background=False)
    try:
        assert backend.name == "sunrise" and backend.address == "127.0.0.1:1"
        assert backend.connection_state is ConnectionState.DISCONNECTED
    finally:
        backend.close()
    assert backend.connection_state is ConnectionState.CLOSED
    with pytest.raises(ValueError, match="heartbeat"):
        SunriseBackend(heartbeat_period_s=3.0, read_timeout_s=2.0)
