"""The physics stand-in's added mechanisms (fit friction, load moment), the parallel sweep,
and a physics campaign through the real graph: deterministic for a seed.

Each trial is a real MuJoCo simulation (about 1 s of CPU), so the file keeps to a few dozen.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pegimp_ros.campaign.designs import paper_design
from pegimp_ros.campaign.store import RESULTS_FILE, read_results
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.physics.engine import PegCell
from pegimp_ros.robot.physics.model import PhysicsParameters
from pegimp_ros.robot.physics.sweep import run_sweep, subsample_rows
from pegimp_ros.robot.sim.trajectory import ALIGN_LOWER_M, INSERT_TRAVEL_M, Z_ENTRY

#: Free of the plate and the teaching errors: the peg slides to the bottom without fit friction.
CLEAN = PhysicsParameters(pose_error_m=0.0, angle_error_deg=0.0, tilt_deg=0.0,
                          load_moment_nm=0.0, fit_friction_n_per_m=0.0, compliance_offset_m=0.0,
                          fit_scatter=0.0, fit_factor_triangle=1.0, fit_factor_square=1.0,
                          fit_factor_hexagon=1.0, fit_factor_cylinder=1.0)
SOFT_Z = ImpedanceParameters(900.0, 900.0, 300.0, 150.0, 150.0, 150.0, 0.7, 0.7)


def _equilibrium_z(k_z: float, fit: float) -> float:
    """Tip z where the z spring at the end of the insertion path balances the fit friction."""
    z_set = Z_ENTRY - ALIGN_LOWER_M - INSERT_TRAVEL_M
    # k_z (z - z_set) = fit (Z_ENTRY - z)
    return (k_z * z_set + fit * Z_ENTRY) / (k_z + fit)


@pytest.mark.parametrize(("base", "factor"), [(1000.0, 1.0), (400.0, 2.5)])
def test_fit_friction_stops_a_soft_z_peg_where_its_spring_balances_the_friction(
        base: float, factor: float) -> None:
    free = PegCell("square", CLEAN).run(SOFT_Z, np.random.default_rng(0), 0.0, 55.0)
    assert free.outcome is Outcome.SUCCESS
    fit = base * factor     # the peg's own factor scales the base fit friction
    physics = CLEAN.with_(fit_friction_n_per_m=base, fit_factor_square=factor)
    assert physics.fit_friction_of("square") == fit
    assert physics.fit_friction_of("triangle") == base
    held = PegCell("square", physics).run(SOFT_Z, np.random.default_rng(0), 0.0, 55.0)
    expected = _equilibrium_z(SOFT_Z.k_z, fit)
    assert expected > -0.180          # the balance lies above the partial depth: a failure
    assert held.outcome is Outcome.FAILURE
    assert held.end_reason == "end of the 90 mm path"
    # Wall friction of the contacts adds a little resistance: the peg stops at or above it.
    assert expected - 0.001 <= held.final_z_m <= expected + 0.004


def test_a_stiff_z_peg_pushes_through_the_same_fit_friction() -> None:
    stiff = SOFT_Z.__class__(**{**SOFT_Z.as_dict(), "k_z": 1000.0})
    trace = PegCell("square", CLEAN.with_(fit_friction_n_per_m=600.0)).run(
        stiff, np.random.default_rng(0), 0.0, 55.0)
    assert _equilibrium_z(1000.0, 600.0) < -0.200
    assert trace.outcome is Outcome.SUCCESS


def test_load_moment_jams_a_rotationally_soft_peg_and_not_a_stiff_one() -> None:
    outcomes = {}
    for k_rot in (10.0, 150.0):
        parameters = ImpedanceParameters(900.0, 900.0, 600.0, 100.0, k_rot, k_rot, 0.7, 0.7)
        for moment in (0.0, 1.0):
            cell = PegCell("square", CLEAN.with_(load_moment_nm=moment))
            trace = cell.run(parameters, np.random.default_rng(4), 0.0, 55.0)
            outcomes[k_rot, moment] = trace.outcome
    # Without the moment both insert; with it (-1.6 Nm drawn about B) the soft peg tilts by
    # about 0.16 rad and jams at the entry, the stiff one by 0.01 rad and goes in.
    assert outcomes[10.0, 0.0] is Outcome.SUCCESS and outcomes[150.0, 0.0] is Outcome.SUCCESS
    assert outcomes[10.0, 1.0] is Outcome.FAILURE
    assert outcomes[150.0, 1.0] is Outcome.SUCCESS
    # The moment comes from the trial's generator, drawn after the teaching error.
    check = np.random.default_rng(4)
    check.normal(size=2)
    check.normal(size=2)
    assert np.allclose(cell.data.qfrc_applied[4:6], check.normal(0.0, 1.0, size=2))


def test_a_sweep_gives_the_same_outcomes_in_one_or_two_processes() -> None:
    rows = subsample_rows(4, 3)
    design = paper_design(3)[rows]
    one = run_sweep(PhysicsParameters(), ["triangle"], rows, design, seed=3, processes=1)
    two = run_sweep(PhysicsParameters(), ["triangle"], rows, design, seed=3, processes=2)
    assert list(one["triangle"].rows) == list(rows) == list(two["triangle"].rows)
    assert list(one["triangle"].outcome) == list(two["triangle"].outcome)
    assert np.array_equal(one["triangle"].final_z_m, two["triangle"].final_z_m)


def test_subsample_rows_is_seeded_sorted_and_checked() -> None:
    assert list(subsample_rows(50, 1)) == list(subsample_rows(50, 1))
    assert list(subsample_rows(50, 1)) != list(subsample_rows(50, 2))
    rows = subsample_rows(300, 0)
    assert len(set(rows)) == 300 and list(rows) == sorted(rows)
    with pytest.raises(ValueError, match="count"):
        subsample_rows(0, 0)


def _campaign(out: Path) -> dict[int, tuple[str, float]]:
    done = subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square",
         "--design", "paper", "--count", "3", "--seed", "7", "--backend", "physics",
         "--no-predictor", "--no-progress", "--out", str(out)],
        capture_output=True, text=True, timeout=300.0,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert done.returncode == 0, done.stderr
    rows = read_results(out / RESULTS_FILE).values()
    return {row.trial_id: (row.outcome, row.final_z_m) for row in rows}


@pytest.mark.slow
def test_physics_campaign_through_the_graph_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    first = _campaign(tmp_path / "a")
    second = _campaign(tmp_path / "b")
    assert len(first) == 3 and first == second
    assert {outcome for outcome, _ in first.values()} <= {"SUCCESS", "PARTIAL", "FAILURE"}


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(item) for item in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_sweep_workers_end_when_the_sweep_process_is_killed() -> None:
    # 200 rows in 4 chunks of 50: each worker is busy for tens of seconds when its parent dies.
    script = ("from pegimp_ros.campaign.designs import paper_design\n"
              "from pegimp_ros.robot.physics.model import PhysicsParameters\n"
              "from pegimp_ros.robot.physics.sweep import run_sweep, subsample_rows\n"
              "if __name__ == '__main__':\n"
              "    rows = subsample_rows(200, 0)\n"
              "    run_sweep(PhysicsParameters(), ['cylinder'], rows, paper_design(0)[rows],"
              " processes=2)\n")
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60.0
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            # The spawn context also starts a resource tracker; the workers import MuJoCo.
            workers = [pid for pid in _children(parent.pid)
                       if "mujoco" in Path(f"/proc/{pid}/maps").read_text()]
            time.sleep(0.2)
        assert len(workers) == 2, "the sweep's two workers did not start"
        others = [pid for pid in _children(parent.pid) if pid not in workers]
        time.sleep(1.0)
        parent.kill()
        parent.wait(timeout=10.0)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and any(_alive(pid) for pid in workers + others):
            time.sleep(0.1)
        assert [pid for pid in workers + others if _alive(pid)] == []
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
