"""The physics stand-in's slide (step 3) and inclined workpiece, checked with MuJoCo's own
collision detection: the taught slide clears the plate until the peg is over the hole, ends
past the hole centre, and a laterally soft peg (which cannot be dragged across the plate) gets
into the hole."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mujoco

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.robot.physics.engine import PegCell
from pegimp_ros.robot.physics.model import (
    PhysicsParameters,
    slide_start_tip,
    workpiece_rotation,
    zyx_angles,
)
from pegimp_ros.robot.sim.trajectory import SLIDE_XY_M, SLIDE_Z_M, Z_ENTRY, Z_SURFACE

SLIDE = np.array([SLIDE_XY_M[0], SLIDE_XY_M[1], SLIDE_Z_M])


def _contacts_along_path(cell: PegCell, start: np.ndarray, until: float) -> list[float]:
    """Fractions of the slide path (up to ``until``) at which the peg, placed there with zero
    orientation, touches the part."""
    touching = []
    for fraction in np.linspace(0.0, until, 120):
        cell.data.qpos[:6] = cell._centre_from_tip(start + SLIDE * fraction, np.zeros(3))
        mujoco.mj_forward(cell.model, cell.data)
        if cell.data.ncon:
            touching.append(float(fraction))
    return touching


@pytest.mark.parametrize(("peg", "tilt", "axis"), [
    ("square", 0.0, 0.0), ("triangle", 1.0, 0.0), ("cylinder", 4.0, 0.0),
    ("hexagon", 3.0, 90.0)])
def test_the_taught_slide_clears_the_plate_until_the_peg_is_over_the_hole(
        peg: str, tilt: float, axis: float) -> None:
    physics = PhysicsParameters(tilt_deg=tilt, tilt_axis_deg=axis, slide_overshoot_m=0.002)
    start = slide_start_tip(peg, physics, SLIDE_XY_M, SLIDE_Z_M)
    end = start + SLIDE
    direction = SLIDE[:2] / np.linalg.norm(SLIDE[:2])
    # The path ends 2 mm past the hole centre, along the slide direction.
    assert np.allclose(end[:2], 0.002 * direction, atol=1e-9)
    cell = PegCell(peg, physics)
    over_centre = float(np.dot(-start[:2], direction) / np.linalg.norm(SLIDE[:2]))
    assert _contacts_along_path(cell, start, over_centre) == []
    # It is the lowest such height: 0.3 mm lower, the rim catches the plate on the way.
    assert _contacts_along_path(cell, start - [0.0, 0.0, 3e-4], over_centre) != []


def test_a_laterally_soft_peg_gets_into_the_hole() -> None:
    # 100 N/m sideways cannot drag the peg across the plate against the friction of its own
    # z push; with the slide ending over the hole it does not have to.
    soft = ImpedanceParameters(100.0, 100.0, 900.0, 40.0, 150.0, 150.0, 0.5, 0.5)
    physics = PhysicsParameters(fit_friction_n_per_m=0.0, load_moment_nm=0.0)
    trace = PegCell("square", physics).run(soft, np.random.default_rng(1000), 0.0, 55.0)
    assert trace.final_z_m < Z_ENTRY - 0.005
    # A slide ending 5 mm short of the centre leaves it on the plate, where it stays.
    short = physics.with_(slide_overshoot_m=-0.005)
    stuck = PegCell("square", short).run(soft, np.random.default_rng(1000), 0.0, 55.0)
    assert stuck.final_z_m > Z_SURFACE - 0.001


def test_the_workpiece_inclination_is_the_compiled_one_and_the_taught_hole_axis() -> None:
    physics = PhysicsParameters(tilt_deg=3.0, tilt_axis_deg=30.0)
    rotation = workpiece_rotation(physics)
    cell = PegCell("square", physics)
    mujoco.mj_forward(cell.model, cell.data)
    body = mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_BODY, "workpiece")
    assert np.allclose(cell.data.xmat[body].reshape(3, 3), rotation, atol=1e-8)
    # The hole axis leans 3 degrees from world z, in the direction normal to the tilt axis.
    assert math.degrees(math.acos(rotation[2, 2])) == pytest.approx(3.0)
    assert np.dot(rotation[:2, 2], [math.cos(math.radians(30.0)),
                                    math.sin(math.radians(30.0))]) == pytest.approx(0.0)
    # KUKA's A, B, C of it rebuild it as Rz(A) Ry(B) Rx(C).
    a, b, c = zyx_angles(rotation)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    assert np.allclose(rz @ ry @ rx, rotation, atol=1e-12)
