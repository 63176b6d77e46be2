"""One Algorithm-1 trial simulated in MuJoCo: contact causes the outcome, the impedance drives it.

The peg hangs on six joints at the compliance centre (slides x, y, z, then hinges A about z,
B about y, C about x, nested as KUKA's ZYX angles). Each joint has a position actuator with
``kp`` = the trial's stiffness and ``kv`` = 2 zeta sqrt(k m), where ``m`` is the joint's armature
(the robot's apparent inertia), so the peg obeys K (x_set - x) - D xdot + F_contact = M xddot per
axis: KUKA's Cartesian impedance law about a fixed compliance centre. The set point follows the
TrainingApp motion steps (kuka_sunrise.md section 1). This module imports MuJoCo; import it only
when the physics backend is chosen.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Final

import mujoco
import numpy as np

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import outcome_from_final_z
from pegimp_ros.robot.physics.model import (
    PEG_LENGTH_M,
    PhysicsParameters,
    SolverSettings,
    build_mjcf,
    slide_start_tip,
    workpiece_rotation,
    zyx_angles,
)
from pegimp_ros.robot.sim.trajectory import (
    ALIGN_LOWER_M,
    ALIGN_S,
    APPROACH_FORCE_N,
    DOWN_S,
    HOLD_S,
    INSERT_SPEED,
    INSERT_TRAVEL_M,
    LIFT_M,
    LIFT_S,
    PAUSE_S,
    PTP_S,
    SINE_HZ,
    SINE_TORQUE_NM,
    SLIDE_SPEED,
    SLIDE_XY_M,
    SLIDE_Z_M,
    Z_ENTRY,
    Z_SURFACE,
    SimTrace,
)

#: Position-controlled motion (steps 1-4) rendered as a stiff impedance.
POSITION_GAINS: Final = (20000.0, 20000.0, 20000.0, 2000.0, 2000.0, 2000.0)
#: Step 7 (joint impedance, 400 Nm/rad per joint) as an equivalent stiff Cartesian hold.
HOLD_GAINS: Final = (5000.0, 5000.0, 5000.0, 400.0, 400.0, 400.0)
#: Step 9 impedance of TrainingApp's lift.
LIFT_GAINS: Final = (350.0, 350.0, 500.0, 20.0, 35.0, 35.0)
#: Simulated seconds between two chunk yields (pacing, abort and deadline checks).
CHUNK_S: Final = 0.05
#: Time constant of the low-pass on the contact force that the break conditions test.
FORCE_FILTER_S: Final = 0.01


class TrialAborted(Exception):
    """Raised inside the simulation loop when the abort event is set."""


@dataclass(frozen=True)
class PhysicsTrace(SimTrace):
    """A :class:`SimTrace` with the contact engine's own numbers."""

    steps: int = 0
    #: Deepest contact penetration up to the depth decision (steps 3-7).
    max_penetration_m: float = 0.0
    #: Deepest penetration including the lift (wedged pegs pulled out).
    lift_penetration_m: float = 0.0


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass
class _Samples:
    rate_hz: float
    next_t: float = 0.0
    t: list[float] = field(default_factory=list)
    wrench: list[tuple[float, ...]] = field(default_factory=list)
    z: list[float] = field(default_factory=list)

    def offer(self, t: float, wrench: np.ndarray, z: float) -> None:
        """Record the state at ``t`` if a sample is due; at most one sample per control step."""
        if self.rate_hz <= 0.0 or t + 1e-12 < self.next_t:
            return
        self.t.append(t)
        self.wrench.append(tuple(wrench.tolist()))
        self.z.append(z)
        self.next_t = (math.floor(t * self.rate_hz + 1e-9) + 1.0) / self.rate_hz


@dataclass
class _Stepper:
    """Steps one trial's MuJoCo state a control period at a time and keeps its running numbers."""

    cell: PegCell
    samples: _Samples
    #: Simulated time at which the contact simulation starts (end of the free approach).
    t0: float
    control_dt: float
    #: MuJoCo steps per control period.
    n_sub: int
    #: Smoothing factor of the contact-force low-pass per control period.
    alpha: float
    #: Simulated time since ``t0``.
    t: float = 0.0
    steps: int = 0
    #: Deepest contact penetration so far.
    penetration_m: float = 0.0
    #: Low-passed contact force (world x, y, z) that the break conditions test.
    force_filtered: np.ndarray = field(default_factory=lambda: np.zeros(3))
    next_chunk_t: float = CHUNK_S

    @property
    def now(self) -> float:
        """Simulated time since the trial started."""
        return self.t0 + self.t

    def advance(self, setpoint: np.ndarray, sine: float = 0.0) -> None:
        """One control period towards ``setpoint`` (with ``sine`` Nm about A); samples it."""
        model, data = self.cell.model, self.cell.data
        self.cell.update_fit_friction()
        data.ctrl[:6] = setpoint
        data.ctrl[6] = sine
        mujoco.mj_step(model, data, self.n_sub)
        self.t += self.control_dt
        self.steps += self.n_sub
        wrench = data.qfrc_constraint[:6].copy()
        self.force_filtered += (wrench[:3] - self.force_filtered) * self.alpha
        if data.ncon:
            penetration = -float(np.min(data.contact.dist[:data.ncon]))
            if penetration > self.penetration_m:
                self.penetration_m = penetration
        self.samples.offer(self.t0 + self.t, wrench, self.cell.tip_z())

    def chunk_due(self) -> bool:
        """True once every ``CHUNK_S`` simulated seconds: time to yield."""
        if self.t >= self.next_chunk_t:
            self.next_chunk_t += CHUNK_S
            return True
        return False


def _stiffness(params: ImpedanceParameters) -> tuple[float, ...]:
    return (params.k_x, params.k_y, params.k_z, params.k_a, params.k_b, params.k_c)


class PegCell:
    """A compiled MuJoCo model of one peg's cell, reused across trials (reset per trial)."""

    def __init__(self, peg: str, physics: PhysicsParameters | None = None,
                 solver: SolverSettings | None = None) -> None:
        self.peg = peg
        self.physics = physics or PhysicsParameters()
        self.solver = solver or SolverSettings()
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(peg, self.physics, self.solver))
        self.data = mujoco.MjData(self.model)
        self._armature = np.array([self.model.dof_armature[i] + 1e-4 for i in range(6)])
        self._tip_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tip")
        peg_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "peg")
        self._peg_body = peg_body
        #: This trial's factor on the fit friction (drawn per trial, ``fit_scatter``).
        self.fit_factor = 1.0
        self._fit_friction = self.physics.fit_friction_of(peg)
        self._hole_angles = zyx_angles(workpiece_rotation(self.physics))
        self._slide_start = slide_start_tip(peg, self.physics, SLIDE_XY_M, SLIDE_Z_M)

    # --- low-level helpers ----------------------------------------------------------------------
    def _set_gains(self, stiffness: tuple[float, ...] | np.ndarray,
                   damping_ratio: tuple[float, ...] | np.ndarray) -> None:
        k = np.asarray(stiffness, dtype=float)
        zeta = np.asarray(damping_ratio, dtype=float)
        kv = 2.0 * zeta * np.sqrt(k * self._armature)
        self.model.actuator_gainprm[:6, 0] = k
        self.model.actuator_biasprm[:6, 1] = -k
        self.model.actuator_biasprm[:6, 2] = -kv

    def _centre_from_tip(self, tip: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Joint set point (centre position + ZYX angles) for a desired tip pose."""
        a, b, c = angles
        axis = np.array([math.cos(a) * math.sin(b) * math.cos(c) + math.sin(a) * math.sin(c),
                         math.sin(a) * math.sin(b) * math.cos(c) - math.cos(a) * math.sin(c),
                         math.cos(b) * math.cos(c)])
        return np.concatenate([tip + self.physics.compliance_offset_m * axis, angles])

    def engaged_length_m(self) -> float:
        """Length of the peg inside the hole (below the entry), metres."""
        return min(max(Z_ENTRY - self.tip_z(), 0.0), PEG_LENGTH_M)

    def update_fit_friction(self) -> None:
        """Set the dry friction of the axial (z) joint to the fit friction of the length now
        engaged; MuJoCo's constraint solver applies it as Coulomb friction (static and
        sliding) against the peg's axial motion."""
        self.model.dof_frictionloss[2] = (self._fit_friction * self.fit_factor
                                          * self.engaged_length_m())

    def tip_z(self) -> float:
        return float(self.data.site_xpos[self._tip_site][2])

    def tip_pos(self) -> np.ndarray:
        return self.data.site_xpos[self._tip_site].copy()

    # --- one trial ------------------------------------------------------------------------------
    def run(self, parameters: ImpedanceParameters, rng: np.random.Generator,
            wrench_rate_hz: float, force_limit_n: float,
            on_chunk: Callable[[float], None] | None = None,
            abort_event: threading.Event | None = None) -> PhysicsTrace:
        """Simulate one trial. ``on_chunk(sim_t)`` is called every ``CHUNK_S`` simulated seconds
        (pacing, deadline checks); a set ``abort_event`` raises :class:`TrialAborted`."""
        for sim_t in self._run(parameters, rng, wrench_rate_hz, force_limit_n):
            if abort_event is not None and abort_event.is_set():
                raise TrialAborted(sim_t)
            if on_chunk is not None:
                on_chunk(sim_t)
        return self._trace

    def _run(self, params: ImpedanceParameters, rng: np.random.Generator, rate: float,
             force_limit_n: float) -> Iterator[float]:
        """The trial, phase by phase (Algorithm-1 steps); yields at each chunk's end."""
        mujoco.mj_resetData(self.model, self.data)
        align_to = self._taught_setpoint(rng)
        # Static load moment about B and C (drawn after the teaching error).
        self.data.qfrc_applied[4:6] = rng.normal(0.0, self.physics.load_moment_nm, size=2)
        self.fit_factor = math.exp(rng.normal(0.0, self.physics.fit_scatter))
        samples = _Samples(rate)
        self.samples = samples
        control_dt = self.model.opt.timestep * self.solver.control_period_steps
        t0 = self._free_approach(samples, control_dt)
        run = _Stepper(self, samples, t0, control_dt, self.solver.control_period_steps,
                       alpha=1.0 - math.exp(-control_dt / FORCE_FILTER_S))
        phase_starts = [0.0, t0]
        setpoint = yield from self._slide(run)
        phase_starts.append(run.now)
        yield from self._hold(run, setpoint, PAUSE_S)
        phase_starts.append(run.now)
        setpoint = yield from self._align(run, params, setpoint, align_to)
        phase_starts.append(run.now)
        end_reason = yield from self._insert(run, params, setpoint, force_limit_n)
        # Step 7: hold (joint impedance, 400 Nm/rad): stiff hold about the pose reached.
        phase_starts.append(run.now)
        self._set_gains(HOLD_GAINS, (0.7,) * 6)
        setpoint = self.data.qpos[:6].copy()
        yield from self._hold(run, setpoint, HOLD_S)
        # Step 8: the depth rule on the TCP z.
        final_z = self.tip_z()
        decided_penetration_m = run.penetration_m
        phase_starts.append(run.now)
        duration = yield from self._lift(run, setpoint)
        phase_starts.append(duration)
        wrench_arr = np.asarray(samples.wrench, dtype=float).reshape(-1, 6)
        # Report the external wrench on the peg: force in world axes; torque about the
        # compliance centre's A (z), B (y), C (x) joint axes, reordered to x, y, z.
        torque = wrench_arr[:, [5, 4, 3]]
        self._trace = PhysicsTrace(
            outcome=outcome_from_final_z(final_z), final_z_m=final_z,
            insertion_depth_m=max(0.0, Z_ENTRY - final_z), duration_s=duration,
            end_reason=end_reason, t_s=np.asarray(samples.t, dtype=float),
            force=wrench_arr[:, :3].copy(), torque=torque.copy(),
            tcp_z_m=np.asarray(samples.z, dtype=float), phase_starts=tuple(phase_starts),
            steps=run.steps, max_penetration_m=decided_penetration_m,
            lift_penetration_m=run.penetration_m)

    def _taught_setpoint(self, rng: np.random.Generator) -> np.ndarray:
        """Joint set point of the taught hole frame lowered 6 mm: the true hole entry centre
        and axis plus the seeded teaching error."""
        err_xy = rng.normal(0.0, self.physics.pose_error_m, size=2)
        err_bc = np.radians(rng.normal(0.0, self.physics.angle_error_deg, size=2))
        taught_tip = np.array([err_xy[0], err_xy[1], Z_ENTRY - ALIGN_LOWER_M])
        # The hole axis (the workpiece's inclination) in KUKA's ZYX angles, plus the error.
        taught_angles = self._hole_angles + np.array([0.0, err_bc[0], err_bc[1]])
        return self._centre_from_tip(taught_tip, taught_angles)

    def _free_approach(self, samples: _Samples, control_dt: float) -> float:
        """Steps 1-2 (ptp to q0, 20 mm down): free motion in position control, zero contact
        force, sampled in closed form; puts the peg at the slide start. Returns the end time."""
        free_s = PTP_S + DOWN_S
        zero = np.zeros(6)
        start_tip = self._slide_start
        t_free = 0.0
        while t_free < free_s - 1e-12:
            z = start_tip[2] + 0.020 if t_free < PTP_S else start_tip[2] + 0.020 * (
                1.0 - _min_jerk((t_free - PTP_S) / DOWN_S))
            samples.offer(t_free, zero, z)
            t_free += control_dt
        self.data.qpos[:6] = self._centre_from_tip(start_tip, np.zeros(3))
        self.data.ctrl[:6] = self.data.qpos[:6]
        mujoco.mj_forward(self.model, self.data)
        samples.offer(free_s, zero, self.tip_z())
        return free_s

    def _slide(self, run: _Stepper) -> Generator[float, None, np.ndarray]:
        """Step 3: slide to contact in position control, stop at 10 N resultant force.
        Returns the set point reached."""
        self._set_gains(POSITION_GAINS, (1.0,) * 6)
        slide = np.array([SLIDE_XY_M[0], SLIDE_XY_M[1], SLIDE_Z_M])
        slide_s = float(np.linalg.norm(slide)) / SLIDE_SPEED
        t_phase = 0.0
        setpoint = self.data.qpos[:6].copy()
        start_set = setpoint.copy()
        while t_phase < slide_s:
            t_phase += run.control_dt
            setpoint = start_set.copy()
            setpoint[:3] += slide * min(t_phase / slide_s, 1.0)
            run.advance(setpoint)
            if float(np.linalg.norm(run.force_filtered)) >= APPROACH_FORCE_N:
                break
            if run.chunk_due():
                yield run.now
        return setpoint

    def _hold(self, run: _Stepper, setpoint: np.ndarray,
              seconds: float) -> Generator[float, None, None]:
        """Steps 4 and 7: ``setpoint`` held for ``seconds`` with the gains already set."""
        end = run.t + seconds
        while run.t < end - 1e-12:
            run.advance(setpoint)
            if run.chunk_due():
                yield run.now

    def _align(self, run: _Stepper, params: ImpedanceParameters, setpoint: np.ndarray,
               align_to: np.ndarray) -> Generator[float, None, np.ndarray]:
        """Step 5: align in Cartesian impedance with the trial's gains; the set point starts at
        the commanded pose and moves (min-jerk) to ``align_to``. Returns the set point reached."""
        self._set_gains(_stiffness(params), (params.zeta_t,) * 3 + (params.zeta_r,) * 3)
        align_from = setpoint.copy()
        t_phase = 0.0
        while t_phase < ALIGN_S - 1e-12:
            t_phase += run.control_dt
            setpoint = align_from + (align_to - align_from) * _min_jerk(t_phase / ALIGN_S)
            run.advance(setpoint)
            if run.chunk_due():
                yield run.now
        return setpoint

    def _insert(self, run: _Stepper, params: ImpedanceParameters, setpoint: np.ndarray,
                force_limit_n: float) -> Generator[float, None, str]:
        """Step 6: insertion, set point 90 mm down along world z at 8 mm/s, 0.6 Nm sine about A,
        rotational damping = the Sunrise default (the app never sets it for the sine mode).
        Returns what ended it."""
        self._set_gains(_stiffness(params),
                        (params.zeta_t,) * 3 + (self.physics.sine_rot_damping,) * 3)
        insert_from = setpoint.copy()
        insert_s = INSERT_TRAVEL_M / INSERT_SPEED
        omega = 2.0 * math.pi * SINE_HZ
        t_phase = 0.0
        while t_phase < insert_s - 1e-12:
            t_phase += run.control_dt
            setpoint = insert_from.copy()
            setpoint[2] -= INSERT_SPEED * t_phase
            run.advance(setpoint, SINE_TORQUE_NM * math.sin(omega * t_phase))
            axis = self.data.xmat[self._peg_body].reshape(3, 3)[:, 2]
            if float(run.force_filtered @ axis) >= force_limit_n:
                return f"force along tool z >= {force_limit_n:g} N"
            if run.chunk_due():
                yield run.now
        return "end of the 90 mm path"

    def _lift(self, run: _Stepper, setpoint: np.ndarray) -> Generator[float, None, float]:
        """Step 9: lift 175 mm in 3 s with TrainingApp's lift impedance; simulated while the peg
        is near the part, closed-form free motion once it is 5 mm clear of the surface.
        Returns the trial's duration."""
        self._set_gains(LIFT_GAINS, (0.7,) * 6)
        lift_from = setpoint.copy()
        t_phase = 0.0
        while t_phase < LIFT_S - 1e-12:
            t_phase += run.control_dt
            setpoint = lift_from.copy()
            setpoint[2] += LIFT_M * _min_jerk(t_phase / LIFT_S)
            run.advance(setpoint)
            if self.tip_z() > Z_SURFACE + 0.005 and self.data.ncon == 0:
                break
            if run.chunk_due():
                yield run.now
        offset = self.physics.compliance_offset_m
        lag = self.tip_z() - (lift_from[2] - offset + LIFT_M * _min_jerk(t_phase / LIFT_S))
        zero = np.zeros(6)
        t_free = run.t
        lift_end = t_free - t_phase + LIFT_S
        while t_free < lift_end - 1e-12:
            t_free += run.control_dt
            t_phase += run.control_dt
            z = lift_from[2] + LIFT_M * _min_jerk(t_phase / LIFT_S) + lag * math.exp(
                -(t_free - run.t) / 0.05) - offset
            run.samples.offer(run.t0 + t_free, zero, z)
        return run.t0 + max(t_free, run.t)
