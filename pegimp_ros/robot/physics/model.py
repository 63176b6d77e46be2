"""Geometry and MJCF of the physics stand-in: four pegs, their holes, the impedance-driven TCP.

Frame as in docs/sim.md: world-aligned, metres, z up, TCP = peg tip. The hole entry (bottom of
the chamfer) is at ``Z_ENTRY`` on the world z axis; the workpiece may be inclined about world x
by ``tilt_deg`` about the entry centre. Pure numpy/string code: MuJoCo is imported by
:mod:`.engine` only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Final

import numpy as np

from pegimp_ros.robot.sim.trajectory import Z_BOTTOM, Z_ENTRY, Z_SURFACE

#: Nominal diametral clearances of the published pegs, metres (hole width - peg width).
CLEARANCE_M: Final[Mapping[str, float]] = {
    "square": 0.14e-3, "hexagon": 0.18e-3, "cylinder": 0.20e-3, "triangle": 0.20e-3,
}
#: Peg inscribed radius (apothem), metres: 10 mm for all pegs (20 mm across flats / diameter).
PEG_APOTHEM_M: Final = 0.010
#: Sides of the polygonal cross-section; the cylinder's hole is a 32-sided polygon (see docs).
SIDES: Final[Mapping[str, int]] = {"triangle": 3, "square": 4, "hexagon": 6, "cylinder": 32}
CHAMFER_M: Final = Z_SURFACE - Z_ENTRY      #: 2.5 mm, 45 degrees.
HOLE_DEPTH_M: Final = Z_ENTRY - Z_BOTTOM    #: 61 mm from entry to bottom.
PEG_LENGTH_M: Final = 0.080
WALL_M: Final = 0.006                       #: wall box thickness (static, invisible to the peg).


@dataclass(frozen=True)
class PhysicsParameters:
    """Free physical parameters of the stand-in (calibrated by ``scripts/calibrate_physics``).

    :param friction: Coulomb coefficient PLA on PLA (sliding).
    :param torsional_friction: MuJoCo torsional coefficient, metres (contact patch radius).
    :param pose_error_m: standard deviation per horizontal axis of the taught hole frame.
    :param angle_error_deg: standard deviation per axis (B, C) of the taught hole orientation.
    :param tilt_deg: inclination of the workpiece about a horizontal axis through the entry
        centre (the hole axis leans from world z by this angle).
    :param tilt_axis_deg: direction of that axis in the world x-y plane, degrees from world x
        (0: about x, the hole axis leans in y-z; 90: about y).
    :param compliance_offset_m: compliance centre above the peg tip, along the peg axis.
    :param contact_timeconst_s: MuJoCo solref time constant of the contacts (softness).
    :param mass_kg: apparent translational inertia of the arm at the TCP.
    :param inertia_kgm2: apparent rotational inertia about the compliance centre.
    :param peg_oversize_m: radial print oversize of the peg (positive: tighter than nominal,
        beyond the nominal half-clearance an interference fit held by the soft contact).
    :param sine_rot_damping: rotational damping ratio during insertion (Sunrise default; the
        TrainingApp never sets the sine mode's rotational damping).
    :param fit_friction_n_per_m: dry friction of the printed fit per metre of engaged length
        (N/m): the axial force needed to slide the peg with ``L`` metres inside the hole is
        ``fit_friction_n_per_m * L`` (docs/physics.md, "Fit friction").
    :param load_moment_nm: standard deviation per axis (B, C) of a static moment on the peg,
        drawn per trial: the residual of the controller's tool-load compensation and of the
        arm's joint friction; it tilts a rotationally soft peg by ``moment / k``.
    :param fit_scatter: standard deviation of the log of a per-trial factor on the fit friction
        (trial-to-trial scatter of the printed fit: which faces touch, dust, wear).
    :param fit_factor_triangle: this peg's factor on ``fit_friction_n_per_m``: a rate dial,
        set from this peg's published success rate alone (``scripts/calibrate_physics
        --fit-per-peg``), standing for a peg-specific fit of the printed parts that is not
        modelled (no geometry or measurement gives it). With it the peg's success rate is a
        calibration target, not a prediction; ``scripts/loo_physics`` predicts each peg
        with one factor shared by all four instead. Likewise the next three.
    :param slide_overshoot_m: how far past the hole centre the step-3 slide path ends (along
        the slide direction); 0 puts the path's end over the centre. The path's height is
        taught so that the peg clears the top plate until it is over the hole
        (:func:`slide_start_tip`).
    """

    friction: float = 0.30
    torsional_friction: float = 0.0005
    pose_error_m: float = 0.0005
    angle_error_deg: float = 0.5
    tilt_deg: float = 1.0
    tilt_axis_deg: float = 0.0
    compliance_offset_m: float = 0.12
    contact_timeconst_s: float = 0.002
    mass_kg: float = 4.0
    inertia_kgm2: float = 0.05
    peg_oversize_m: float = 0.0
    sine_rot_damping: float = 0.7
    fit_friction_n_per_m: float = 400.0
    load_moment_nm: float = 1.0
    fit_scatter: float = 0.3
    # Rate dials, one per peg (x2.0, x0.39, x2.0, x2.38): calibrated on the published per-peg
    # success rates by `scripts/calibrate_physics --fit-per-peg 5` (docs/physics.md), standing
    # for an unmodelled per-peg fit. Powers of 2 on its bisection grid, each the measured one
    # closest to the peg's published rate.
    fit_factor_triangle: float = 2.0
    fit_factor_square: float = 2.0 ** -1.375
    fit_factor_hexagon: float = 2.0
    fit_factor_cylinder: float = 2.0 ** 1.25
    slide_overshoot_m: float = 0.001

    def with_(self, **changes: float) -> PhysicsParameters:
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def fit_friction_of(self, peg: str) -> float:
        """Fit friction per metre of engaged length of ``peg``'s fit, N/m: the base times the
        peg's rate dial ``fit_factor_<peg>``."""
        factor: float = getattr(self, f"fit_factor_{peg}")
        return self.fit_friction_n_per_m * factor


@dataclass(frozen=True)
class SolverSettings:
    """Integration settings (chosen by measurement, docs/physics.md)."""

    timestep_s: float = 0.001
    control_period_steps: int = 2      #: set point / sine updated every this many steps.
    iterations: int = 30
    cone: str = "elliptic"
    impratio: float = 1.0


def workpiece_rotation(physics: PhysicsParameters) -> np.ndarray:
    """Rotation matrix of the workpiece (hole frame) in the world: ``tilt_deg`` about the
    horizontal axis at ``tilt_axis_deg`` from world x (Rodrigues' formula)."""
    axis_angle = math.radians(physics.tilt_axis_deg)
    u = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    angle = math.radians(physics.tilt_deg)
    cross = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def zyx_angles(rotation: np.ndarray) -> np.ndarray:
    """KUKA's (A, B, C) of a rotation matrix: R = Rz(A) Ry(B) Rx(C)."""
    return np.array([math.atan2(rotation[1, 0], rotation[0, 0]),
                     -math.asin(max(-1.0, min(1.0, float(rotation[2, 0])))),
                     math.atan2(rotation[2, 1], rotation[2, 2])])


def _footprint(peg: str, apothem: float, step_m: float = 2.5e-4) -> np.ndarray:
    """Points on the rim of the peg's end face (x, y relative to the tip), ``step_m`` apart."""
    if peg == "cylinder":
        count = max(16, int(2.0 * math.pi * apothem / step_m))
        angles = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
        return np.column_stack([apothem * np.cos(angles), apothem * np.sin(angles)])
    vertices = np.array(_polygon_vertices(SIDES[peg], apothem))
    points = []
    for start, end in zip(vertices, np.roll(vertices, -1, axis=0)):
        count = max(2, int(np.linalg.norm(end - start) / step_m))
        points.append(start + np.outer(np.linspace(0.0, 1.0, count, endpoint=False), end - start))
    return np.concatenate(points)


def slide_start_tip(peg: str, physics: PhysicsParameters, slide_xy_m: tuple[float, float],
                    slide_z_m: float, samples: int = 200) -> np.ndarray:
    """Tip position where the step-3 slide starts, as the cell's start pose is taught.

    The path (``slide_xy_m``, ``slide_z_m``) ends ``slide_overshoot_m`` past the hole centre,
    and its height is the lowest at which the rim of the peg's end face stays above the top
    plate of the (inclined) part for every point of the path up to the hole centre: the peg
    slides in over the hole without catching the plate, and what stops it is the far side of
    the chamfer or of the plate. (The cell's layout is not published; on the robot a peg with
    50 N/m lateral stiffness, which cannot be dragged across the plate, does succeed.)
    """
    slide = np.array(slide_xy_m, dtype=float)
    length = float(np.hypot(*slide))
    direction = slide / length
    end_xy = direction * physics.slide_overshoot_m
    start_xy = end_xy - slide
    rotation = workpiece_rotation(physics)
    normal = rotation[:, 2]
    plane_point = np.array([0.0, 0.0, Z_ENTRY]) + rotation @ np.array([0.0, 0.0, CHAMFER_M])
    opening = hole_apothem(peg) + CHAMFER_M
    rim = _footprint(peg, PEG_APOTHEM_M + physics.peg_oversize_m)
    sides = SIDES[peg]
    normals = np.array([[math.cos(2.0 * math.pi * i / sides), math.sin(2.0 * math.pi * i / sides)]
                        for i in range(sides)])
    to_centre = float(np.dot(-start_xy, direction))
    lowest = -math.inf
    for travelled in np.linspace(0.0, max(0.0, min(to_centre, length)), samples):
        xy = start_xy + direction * travelled + rim
        plane_z = plane_point[2] - (normal[0] * (xy[:, 0] - plane_point[0])
                                    + normal[1] * (xy[:, 1] - plane_point[1])) / normal[2]
        local = (np.column_stack([xy, plane_z]) - plane_point) @ rotation
        on_plate = np.max(local[:, :2] @ normals.T, axis=1) > opening
        if np.any(on_plate):
            # Tip height needed here, carried back to the start along the path's descent.
            needed = float(np.max(plane_z[on_plate])) - slide_z_m * travelled / length
            lowest = max(lowest, needed)
    if lowest == -math.inf:
        lowest = Z_SURFACE
    return np.array([start_xy[0], start_xy[1], lowest + 1e-4])


def hole_apothem(peg: str) -> float:
    """Inscribed radius of the hole: peg apothem + half the diametral clearance."""
    return PEG_APOTHEM_M + CLEARANCE_M[peg] / 2.0


def _polygon_vertices(sides: int, apothem: float) -> list[tuple[float, float]]:
    # Flats face +x first (angle 0 is the normal of the first side), vertices between normals.
    radius = apothem / math.cos(math.pi / sides)
    return [(radius * math.cos(math.pi / sides * (2 * i + 1)),
             radius * math.sin(math.pi / sides * (2 * i + 1))) for i in range(sides)]


def _peg_geoms(peg: str, apothem: float) -> str:
    half = PEG_LENGTH_M / 2.0
    if peg == "cylinder":
        return (f'<geom name="peg" type="cylinder" size="{apothem:.7f} {half:.6f}" '
                f'pos="0 0 {half:.6f}" class="peg"/>')
    if peg == "square":
        return (f'<geom name="peg" type="box" size="{apothem:.7f} {apothem:.7f} '
                f'{half:.6f}" pos="0 0 {half:.6f}" class="peg"/>')
    return '<geom name="peg" type="mesh" mesh="peg_mesh" class="peg"/>'


def _peg_mesh(peg: str, apothem: float) -> str:
    if peg in ("cylinder", "square"):
        return ""
    vertices = _polygon_vertices(SIDES[peg], apothem)
    coords = " ".join(f"{x:.7f} {y:.7f} {z:.6f}" for z in (0.0, PEG_LENGTH_M)
                      for x, y in vertices)
    return f'<mesh name="peg_mesh" vertex="{coords}"/>'


def _hole_geoms(peg: str) -> str:
    """Walls, chamfer faces, top plate and bottom of the hole, in the workpiece frame.

    Workpiece frame: origin at the entry centre, z along the hole axis. Every box of side i lies
    in that side's outer half-space (straight wall: r_i > apothem; chamfer: beyond the 45-degree
    plane; plate: r_i > apothem + chamfer), so the hole interior is exactly the polygon and the
    union of the boxes (long along the side) is solid everywhere else.
    """
    sides = SIDES[peg]
    apothem = hole_apothem(peg)
    # Half-length of a box along its side: long enough that neighbouring boxes overlap out to
    # the wall's outer radius (the union stays solid), at most 70 mm. Short boxes keep the
    # 32-sided cylinder hole from sending every box to the narrow phase.
    spread = math.tan(math.pi / sides)
    wall_lateral = min(0.070, (apothem + CHAMFER_M + WALL_M * 2.0) * spread + 0.001)
    ch_half = CHAMFER_M * math.sqrt(2.0) / 2.0
    plate_half_z = 0.005
    out: list[str] = []
    for i in range(sides):
        angle = 2.0 * math.pi * i / sides
        cx, cy = math.cos(angle), math.sin(angle)
        deg = math.degrees(angle)
        r = apothem + WALL_M
        out.append(f'<geom type="box" size="{WALL_M:.6f} {wall_lateral:.6f} '
                   f'{HOLE_DEPTH_M / 2:.6f}" '
                   f'pos="{r * cx:.7f} {r * cy:.7f} {-HOLE_DEPTH_M / 2:.6f}" '
                   f'euler="0 0 {deg:.6f}" class="part"/>')
        mid_r = apothem + CHAMFER_M / 2.0 + WALL_M / math.sqrt(2.0)
        mid_z = CHAMFER_M / 2.0 - WALL_M / math.sqrt(2.0)
        out.append(f'<body pos="{mid_r * cx:.7f} {mid_r * cy:.7f} {mid_z:.7f}" '
                   f'euler="0 0 {deg:.6f}"><geom type="box" '
                   f'size="{WALL_M:.6f} {wall_lateral:.6f} {ch_half:.7f}" euler="0 45 0" '
                   f'class="part"/>'
                   f'</body>')
        rp = apothem + CHAMFER_M + 0.03
        plate_lateral = min(0.070, (rp + 0.03) * spread + 0.001)
        out.append(f'<geom type="box" size="0.03 {plate_lateral:.6f} {plate_half_z}" '
                   f'pos="{rp * cx:.7f} {rp * cy:.7f} {CHAMFER_M - plate_half_z:.6f}" '
                   f'euler="0 0 {deg:.6f}" class="part"/>')
    out.append(f'<geom type="box" size="0.03 0.03 0.005" pos="0 0 {-HOLE_DEPTH_M - 0.005:.6f}" '
               f'class="part"/>')
    return "\n        ".join(out)


#: Constraint settings of the joints' dry friction (the fit friction on z): the stiffest the
#: solver allows at 1 ms (time constant 2 steps, impedance 0.99-0.9999), so a held peg creeps
#: little; with MuJoCo's defaults a peg slid 13-17 mm past the static force balance.
FIT_FRICTION_SOLVER: Final = 'solreffriction="0.002 1" solimpfriction="0.99 0.9999 0.001 0.5 2"'

#: The six joints at the compliance centre (name, type, axis): slides x, y, z carry it; hinges
#: A (z), B (y), C (x) nest as KUKA's ZYX angles.
_JOINTS: Final = (("x", "slide", "1 0 0"), ("y", "slide", "0 1 0"), ("z", "slide", "0 0 1"),
                  ("a", "hinge", "0 0 1"), ("b", "hinge", "0 1 0"), ("c", "hinge", "1 0 0"))


def _joint_chain_open(physics: PhysicsParameters) -> str:
    """The opening tags of the nested joint bodies; the armature is the apparent mass/inertia."""
    tags = []
    for name, kind, axis in _JOINTS:
        armature = physics.mass_kg if kind == "slide" else physics.inertia_kgm2
        tags.append(
            f'<body name="j{name}"><inertial pos="0 0 0" mass="1e-4" diaginertia="1e-8 1e-8 1e-8"/>'
            f'<joint name="{name}" type="{kind}" axis="{axis}" armature="{armature:.6f}" '
            f'damping="0" {FIT_FRICTION_SOLVER}/>')
    return "".join(tags)


def build_mjcf(peg: str, physics: PhysicsParameters, solver: SolverSettings) -> str:
    """The MJCF text of one peg's cell. Impedance gains are set per trial by the engine."""
    peg_apothem = PEG_APOTHEM_M + physics.peg_oversize_m
    tilt_axis = math.radians(physics.tilt_axis_deg)
    axisangle = f"{math.cos(tilt_axis):.9f} {math.sin(tilt_axis):.9f} 0 {physics.tilt_deg:.6f}"
    off = physics.compliance_offset_m
    friction = f"{physics.friction:.4f} {physics.torsional_friction:.6f} 0.0001"
    solref = f"{physics.contact_timeconst_s:.6f} 1"
    chain_open = _joint_chain_open(physics)
    chain_close = "</body>" * len(_JOINTS)
    actuators = "\n    ".join(
        f'<position name="p{name}" joint="{name}" kp="1" kv="0.1"/>' for name, _, _ in _JOINTS)
    return f"""<mujoco model="pegimp_{peg}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{solver.timestep_s}" gravity="0 0 0" integrator="implicitfast"
          cone="{solver.cone}" impratio="{solver.impratio}" iterations="{solver.iterations}"
          tolerance="1e-10" ls_iterations="20" ccd_iterations="200" ccd_tolerance="1e-9">
    <flag warmstart="enable"/>
  </option>
  <asset>{_peg_mesh(peg, peg_apothem)}</asset>
  <default>
    <default class="part">
      <geom contype="1" conaffinity="2" condim="4" friction="{friction}" solref="{solref}"
            solimp="0.95 0.99 0.0001 0.5 2" margin="0" rgba="0.8 0.8 0.7 1"/>
    </default>
    <default class="peg">
      <geom contype="2" conaffinity="1" condim="4" friction="{friction}" solref="{solref}"
            solimp="0.95 0.99 0.0001 0.5 2" margin="0" density="1240" rgba="0.2 0.4 0.9 1"/>
    </default>
  </default>
  <worldbody>
    <body name="workpiece" pos="0 0 {Z_ENTRY}" axisangle="{axisangle}">
        {_hole_geoms(peg)}
    </body>
    <body name="base" pos="0 0 0">
      {chain_open}
        <body name="peg" pos="0 0 {-off:.6f}">
          <site name="tip" pos="0 0 0"/>
          {_peg_geoms(peg, peg_apothem)}
        </body>
      {chain_close}
    </body>
  </worldbody>
  <actuator>
    {actuators}
    <motor name="sine_a" joint="a" gear="1"/>
  </actuator>
</mujoco>
"""
