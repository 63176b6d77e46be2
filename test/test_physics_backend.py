"""The ``physics`` backend without DDS: registry, determinism, depth rule, abort, timeout, faults.

Every trial here is a real MuJoCo simulation (about 1 s of CPU each), so the suite keeps to a
few dozen trials.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pegimp_ros.core.impedance import ImpedanceError, ImpedanceParameters
from pegimp_ros.core.outcome import Outcome, outcome_from_final_z
from pegimp_ros.robot.base import TrialRequest, WrenchSample
from pegimp_ros.robot.errors import BackendClosedError, RobotBusyError
from pegimp_ros.robot.physics.backend import PhysicsBackend
from pegimp_ros.robot.physics.engine import PegCell
from pegimp_ros.robot.physics.model import CLEARANCE_M, PhysicsParameters, hole_apothem
from pegimp_ros.robot.registry import backend_class, open_backend
from pegimp_ros.robot.sim.trajectory import Z_BOTTOM, Z_ENTRY, Z_SURFACE

STIFF = ImpedanceParameters(900.0, 900.0, 900.0, 150.0, 150.0, 150.0, 0.7, 0.7)
SOFT_Z = ImpedanceParameters(600.0, 600.0, 60.0, 100.0, 100.0, 100.0, 0.5, 0.5)
SETS = [STIFF, SOFT_Z,
        ImpedanceParameters(100.0, 120.0, 900.0, 6.0, 8.0, 150.0, 0.2, 0.8),
        ImpedanceParameters(200.0, 250.0, 300.0, 7.0, 9.0, 10.0, 0.3, 0.3)]


@pytest.fixture()
def backend():
    made: list[PhysicsBackend] = []

    def factory(**options) -> PhysicsBackend:
        made.append(PhysicsBackend(**options))
        return made[-1]

    yield factory
    for item in made:
        item.close()


def test_registry_opens_physics_and_importing_the_registry_does_not_load_mujoco() -> None:
    assert backend_class("physics") is PhysicsBackend
    with open_backend("physics", seed=1) as opened:
        assert opened.name == "physics"
    # Describing every backend (the bridge's parameters, --backend help) loads no MuJoCo.
    code = ("import sys; from pegimp_ros.robot import registry; registry.all_backend_options(); "
            "registry.backend_help(); print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "False"


def test_same_seed_same_trial_gives_identical_results_across_instances(backend) -> None:
    first, second = backend(seed=11), backend(seed=11)
    request = TrialRequest(3, "square", STIFF)
    a_samples: list[WrenchSample] = []
    b_samples: list[WrenchSample] = []
    # Run a different trial first on one instance: state must not leak between trials.
    second.run_trial(TrialRequest(9, "square", SOFT_Z))
    a = first.run_trial(request, a_samples.append)
    b = second.run_trial(request, b_samples.append)
    assert a.outcome is b.outcome and a.final_z_m == b.final_z_m
    assert a_samples == b_samples and len(a_samples) > 1000
    other = backend(seed=12).simulate(request)
    assert other.final_z_m != a.final_z_m or not np.array_equal(
        other.force, np.array([s.force for s in a_samples]))


def test_outcome_is_the_depth_rule_and_differs_with_the_impedance(backend) -> None:
    sim = backend(seed=0)
    outcomes = set()
    for index, parameters in enumerate(SETS):
        report = sim.run_trial(TrialRequest(index, "square", parameters))
        assert report.backend == "physics"
        assert report.outcome is outcome_from_final_z(report.final_z_m)
        assert report.insertion_depth_m == pytest.approx(max(0.0, Z_ENTRY - report.final_z_m))
        assert Z_BOTTOM - 0.001 < report.final_z_m < Z_SURFACE + 0.001
        assert report.detail.startswith(report.outcome.name.lower())
        outcomes.add(report.outcome)
    assert Outcome.SUCCESS in outcomes and Outcome.FAILURE in outcomes


def test_wrench_is_the_contact_wrench_at_the_requested_rate(backend) -> None:
    sim = backend(seed=2, wrench_rate_hz=100.0)
    samples: list[WrenchSample] = []
    report = sim.run_trial(TrialRequest(1, "hexagon", STIFF), samples.append)
    times = np.array([s.t_s for s in samples])
    assert np.all(np.diff(times) > 0.0) and np.max(np.diff(times)) <= 0.01 + 1e-9
    assert len(samples) == report.wrench_samples
    assert times[-1] <= report.duration_s + 1e-9
    force = np.array([s.force for s in samples])
    z = np.array([s.tcp_z_m for s in samples])
    free = z > Z_SURFACE + 0.003
    assert free.any() and (~free).any(), "both free motion and contact must be in the series"
    assert np.all(force[free] == 0.0), "no contact, no force"
    assert force[~free, 2].max() > 10.0, "pushing on the part reads as positive F_z"
    assert report.peak_force[2] == max((s.force[2] for s in samples), key=abs)
    with PhysicsBackend(seed=2, wrench_rate_hz=1000.0) as fast:
        dense = fast.simulate(TrialRequest(1, "hexagon", STIFF))
    # Above the 500 Hz control rate: one sample per 2 ms control step, never a repeated time.
    assert np.all(np.diff(dense.t_s) > 0.0) and len(dense.t_s) > 1.5 * len(samples)
    assert dense.final_z_m == report.final_z_m
    with PhysicsBackend(seed=2, wrench_rate_hz=0.0) as silent:
        quiet = silent.run_trial(TrialRequest(1, "hexagon", STIFF))
    assert quiet.wrench_samples == 0 and quiet.final_z_m == report.final_z_m


def test_contact_stays_inside_the_clearance() -> None:
    for peg in ("square", "cylinder"):
        cell = PegCell(peg)
        trace = cell.run(STIFF, np.random.default_rng(4), 0.0, 55.0)
        # The solver's penetration stays a fraction of the radial clearance.
        assert trace.max_penetration_m < CLEARANCE_M[peg] / 2.0 * 0.5, trace.max_penetration_m
        assert hole_apothem(peg) > 0.010


def test_initial_pose_error_is_seeded_and_spreads_the_outcome() -> None:
    cell = PegCell("square", PhysicsParameters(pose_error_m=0.0015))
    finals = {round(cell.run(SETS[2], np.random.default_rng(seed), 0.0, 55.0).final_z_m, 5)
              for seed in range(4)}
    assert len(finals) >= 2
    again = {round(cell.run(SETS[2], np.random.default_rng(seed), 0.0, 55.0).final_z_m, 5)
             for seed in range(4)}
    assert again == finals


def _natural_length_s(backend, peg: str) -> float:
    """Simulated length of the unaborted ``STIFF`` trial on ``peg`` (about 22.5 s)."""
    return float(backend(time_scale=0.0).run_trial(TrialRequest(1, peg, STIFF)).duration_s)


def test_abort_ends_a_running_trial_as_aborted(backend) -> None:
    """Aborted at its first sample: it ends then, not at its natural end (bounds: half of it)."""
    length_s = _natural_length_s(backend, "square")
    sim = backend(time_scale=0.5)
    first = threading.Event()
    box: list = []
    thread = threading.Thread(target=lambda: box.append(
        sim.run_trial(TrialRequest(1, "square", STIFF), lambda s: first.set())), daemon=True)
    thread.start()
    assert first.wait(30.0)
    started = time.monotonic()
    sim.abort()
    thread.join(0.5 * length_s / 2)
    assert not thread.is_alive() and time.monotonic() - started < 0.5 * length_s / 2
    report = box[0]
    assert report.outcome is Outcome.ABORTED, report.detail
    assert report.detail.startswith("aborted at simulated t="), report.detail
    assert report.duration_s < length_s / 2
    # The backend runs the next trial normally.
    sim.time_scale = 0.0
    assert sim.run_trial(TrialRequest(2, "square", STIFF)).outcome is not Outcome.ABORTED


def test_a_passed_deadline_is_reported_as_a_timeout(backend) -> None:
    """A 0.5 s limit ends the trial as a timeout, long before its natural end."""
    length_s = _natural_length_s(backend, "triangle")
    sim = backend(time_scale=1.0)
    started = time.monotonic()
    report = sim.run_trial(TrialRequest(1, "triangle", STIFF, timeout_s=0.5))
    assert report.outcome is Outcome.ABORTED
    assert report.detail.startswith("timeout: trial 1 passed its 0.5 s limit"), report.detail
    assert time.monotonic() - started < length_s / 2


def test_invalid_sets_never_reach_the_simulation_and_one_trial_at_a_time(backend) -> None:
    sim = backend(time_scale=0.5)
    for bad in ([math.nan, 300, 300, 10, 10, 10, 0.5, 0.5], [5000, 300, 300, 10, 10, 10, 0.5, 0.5]):
        with pytest.raises(ImpedanceError):
            sim.run_trial(TrialRequest(1, "square", ImpedanceParameters.from_sequence(bad)))
    with pytest.raises(ImpedanceError):
        sim.run_trial(TrialRequest(1, "octagon", STIFF))
    assert sim._cells == {}, "nothing was simulated for a rejected request"
    first = threading.Event()
    box: list = []
    thread = threading.Thread(target=lambda: box.append(
        sim.run_trial(TrialRequest(1, "square", STIFF), lambda s: first.set())), daemon=True)
    thread.start()
    assert first.wait(30.0)
    with pytest.raises(RobotBusyError):
        sim.run_trial(TrialRequest(2, "square", STIFF))
    sim.close()
    thread.join(10.0)
    assert box[0].outcome is Outcome.ABORTED
    with pytest.raises(BackendClosedError):
        sim.run_trial(TrialRequest(3, "square", STIFF))


@pytest.mark.parametrize("option", [{"time_scale": -1.0}, {"wrench_rate_hz": math.inf},
                                    {"force_limit_n": 0.0}])
def test_bad_options_are_refused(option) -> None:
    with pytest.raises(ValueError):
        PhysicsBackend(**option)
