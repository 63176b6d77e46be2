"""SimBackend: determinism, a series consistent with the outcome, pacing, abort and timeout."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from pegimp_ros.campaign.designs import paper_design
from pegimp_ros.core.impedance import PEGS, ImpedanceError, ImpedanceParameters
from pegimp_ros.core.outcome import Outcome, outcome_from_final_z
from pegimp_ros.robot.base import TrialRequest, WrenchSample
from pegimp_ros.robot.errors import InvalidRequestError
from pegimp_ros.robot.registry import open_backend
from pegimp_ros.robot.sim.backend import SimBackend
from pegimp_ros.robot.sim.model import SimModelError
from pegimp_ros.robot.sim.trajectory import Z_ENTRY

DESIGN = paper_design(0)


def _request(trial_id: int, peg: str = "square", **kwargs: float) -> TrialRequest:
    return TrialRequest(trial_id, peg, ImpedanceParameters.from_sequence(DESIGN[trial_id]),
                        **kwargs)


def _run(backend: SimBackend, request: TrialRequest):
    samples: list[WrenchSample] = []
    report = backend.run_trial(request, samples.append)
    return report, samples


def test_same_seed_same_trial_whatever_the_order() -> None:
    with SimBackend(seed=5) as first, SimBackend(seed=5) as second, SimBackend(seed=6) as other:
        report_a, samples_a = _run(first, _request(6560))
        _run(second, _request(17))  # another trial first must not change trial 6560
        report_b, samples_b = _run(second, _request(6560))
        report_c, samples_c = _run(other, _request(6560))
    assert report_a.outcome == report_b.outcome
    assert report_a.final_z_m == report_b.final_z_m
    assert samples_a == samples_b
    assert samples_a != samples_c


def test_registry_opens_the_sim() -> None:
    with open_backend("sim", seed=1, wrench_rate_hz=0.0) as backend:
        assert isinstance(backend, SimBackend) and backend.name == "sim"
        report = backend.run_trial(_request(3))
    assert report.backend == "sim" and report.wrench_samples == 0


def test_series_ends_where_the_outcome_says() -> None:
    """Across pegs and designs rows: the final z is the authors' rule applied to the series."""
    seen = set()
    rows = np.random.default_rng(0).choice(len(DESIGN), 40, replace=False)
    # Rows with large k_z and k_C, where successes are common, so every outcome appears.
    rows = np.concatenate([rows, np.flatnonzero((DESIGN[:, 2] > 700) & (DESIGN[:, 5] > 80))[:40]])
    with SimBackend(seed=2) as backend:
        for peg in PEGS:
            for trial_id in rows.tolist():
                report, samples = _run(backend, _request(trial_id, peg))
                z = np.array([s.tcp_z_m for s in samples])
                t = np.array([s.t_s for s in samples])
                seen.add(report.outcome)
                assert report.outcome is outcome_from_final_z(report.final_z_m)
                assert z.min() == pytest.approx(report.final_z_m, abs=1e-9)
                assert report.insertion_depth_m == pytest.approx(Z_ENTRY - report.final_z_m)
                assert report.wrench_samples == len(samples)
                assert np.allclose(np.diff(t), 0.01)
                assert report.duration_s == pytest.approx(t[-1], abs=0.011)
                # Held at the final z before the lift, then lifted 175 mm.
                assert (z == report.final_z_m).sum() >= 25
                assert z[-1] == pytest.approx(report.final_z_m + 0.175, abs=1e-6)
    assert seen == {Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE}


@pytest.mark.parametrize("limit", [55.0, 20.0])
def test_force_stays_within_the_limit(limit: float) -> None:
    stopped_by_limit = 0
    with SimBackend(seed=3, force_limit_n=limit) as backend:
        for trial_id in range(0, len(DESIGN), 97):
            request = _request(trial_id, "hexagon")
            trace = backend.simulate(request)
            insert = (trace.t_s >= trace.phase_starts[4]) & (trace.t_s < trace.phase_starts[5])
            assert np.abs(trace.force[insert, 2]).max() <= limit + 1.0
            report = backend.run_trial(request)
            assert abs(report.peak_force[2]) <= limit + 1.0
            stopped_by_limit += trace.end_reason == "force limit"
    assert stopped_by_limit > 0


def test_approach_stops_at_ten_newtons_and_sine_is_at_four_and_a_half_hertz() -> None:
    with SimBackend(seed=4, wrench_rate_hz=200.0) as backend:
        trace = backend.simulate(_request(6560, "triangle"))
    slide = (trace.t_s >= trace.phase_starts[1]) & (trace.t_s < trace.phase_starts[2])
    resultant = np.linalg.norm(trace.force[slide], axis=1)
    assert 9.0 <= resultant[-5:].max() <= 11.0
    assert resultant[:5].max() < 1.0
    insert = (trace.t_s >= trace.phase_starts[4]) & (trace.t_s < trace.phase_starts[5])
    torque_a = trace.torque[insert, 2]
    spectrum = np.abs(np.fft.rfft(torque_a - torque_a.mean()))
    frequencies = np.fft.rfftfreq(torque_a.size, d=1 / 200.0)
    assert frequencies[spectrum.argmax()] == pytest.approx(4.5, abs=0.15)


def test_zero_rate_streams_nothing_and_keeps_the_outcome() -> None:
    with SimBackend(seed=8) as streaming, SimBackend(seed=8, wrench_rate_hz=0.0) as silent:
        for trial_id in (1, 2000, 6000):
            loud = streaming.run_trial(_request(trial_id))
            calls: list[WrenchSample] = []
            quiet = silent.run_trial(_request(trial_id), calls.append)
            assert not calls and quiet.wrench_samples == 0
            assert (quiet.outcome, quiet.final_z_m) == (loud.outcome, loud.final_z_m)
            assert quiet.duration_s == pytest.approx(loud.duration_s)


def test_time_scale_paces_the_trial() -> None:
    with SimBackend(time_scale=0.02, wrench_rate_hz=50.0) as backend:
        started = time.monotonic()
        report = backend.run_trial(_request(10))
        elapsed = time.monotonic() - started
    assert elapsed >= 0.9 * 0.02 * report.duration_s


def _natural_length_s(trial_id: int) -> float:
    """Simulated length of the unaborted trial (22.7 s here): at time scale 1 also its wall time."""
    with SimBackend(time_scale=0.0) as unpaced:
        return unpaced.run_trial(_request(trial_id)).duration_s


def test_abort_from_another_thread_ends_the_trial_at_once() -> None:
    """Aborted 0.3 s in: the trial ends then, far from its natural end (bounds: half of it)."""
    length_s = _natural_length_s(6560)
    with SimBackend(time_scale=1.0) as backend:
        timer = threading.Timer(0.3, backend.abort)
        timer.start()
        started = time.monotonic()
        samples: list[WrenchSample] = []
        report = backend.run_trial(_request(6560), samples.append)
        elapsed = time.monotonic() - started
        timer.join()
        assert report.outcome is Outcome.ABORTED
        assert report.detail.startswith("aborted at simulated t="), report.detail
        aborted_at = float(report.detail.split("t=")[1].split(" ")[0])
        assert elapsed < length_s / 2 and aborted_at < length_s / 2, (elapsed, length_s)
        assert report.wrench_samples == len(samples) and samples[-1].t_s <= aborted_at
        assert not backend.busy
        again = backend.run_trial(_request(6560, timeout_s=0.2))  # usable after an abort
        assert again.outcome is Outcome.ABORTED


def test_deadline_gives_aborted() -> None:
    """A 0.3 s limit ends the 22.7 s trial as a timeout, long before its natural end."""
    length_s = _natural_length_s(42)
    with SimBackend(time_scale=1.0) as backend:
        started = time.monotonic()
        report = backend.run_trial(_request(42, timeout_s=0.3))
    assert report.outcome is Outcome.ABORTED
    assert report.detail.startswith("timeout: trial 42 passed its 0.3 s limit"), report.detail
    assert time.monotonic() - started < length_s / 2


def test_an_invalid_trial_cannot_even_be_requested() -> None:
    """What run_trial takes is valid by construction: no invalid set, peg or limit gets in."""
    good = ImpedanceParameters.from_sequence(DESIGN[0])
    for name, value in (("k_z", 5000.0), ("zeta_t", math.nan)):
        with pytest.raises(ImpedanceError, match=name):
            ImpedanceParameters(**(good.as_dict() | {name: value}))
    with pytest.raises(ImpedanceError, match="unknown peg"):
        TrialRequest(1, "star", good)
    for timeout_s in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidRequestError, match="timeout_s"):
            TrialRequest(1, "square", good, timeout_s=timeout_s)
    with pytest.raises(InvalidRequestError, match="ImpedanceParameters"):
        TrialRequest(1, "square", good.as_tuple())  # type: ignore[arg-type]


def test_bad_constructor_arguments_are_clear(tmp_path) -> None:
    with pytest.raises(ValueError, match="time_scale"):
        SimBackend(time_scale=-1.0)
    with pytest.raises(ValueError, match="wrench_rate_hz"):
        SimBackend(wrench_rate_hz=math.inf)
    missing = tmp_path / "none.yaml"
    with pytest.raises(SimModelError, match="cannot read"):
        SimBackend(model_path=missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("format: something-else\n")
    with pytest.raises(SimModelError, match="not a sim outcome model"):
        SimBackend(model_path=broken)
