"""A spring-contact time series of one Algorithm-1 trial, consistent with a drawn outcome.

Frame: world-aligned, metres, z up; the TCP is the peg tip (see docs/sim.md). The force is the
external force acting on the peg (pushing down onto the part reads as positive ``F_z``). The
outcome is drawn first; the series is then built so that the peg stops where that outcome says.
Everything is closed-form per phase and vectorised over the sample times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Z_PARTIAL_M, Z_SUCCESS_M, Outcome
from pegimp_ros.robot.base import RobotSideResult

# --- frame (metres, authors' world frame as reconstructed for the sim) ----------------------------
Z_START: Final = -0.130          #: TCP z at the start configuration q0.
Z_ABOVE: Final = Z_START - 0.020  #: after step 2 (20 mm down).
Z_SURFACE: Final = -0.1515       #: top of the part: the slide touches it here.
Z_ENTRY: Final = -0.154          #: bottom of the entry chamfer = hole entry; depth 0 here.
Z_BOTTOM: Final = -0.215         #: bottom of the hole.
# Success and partial thresholds: the authors' depth rule, core.outcome (Z_SUCCESS_M, Z_PARTIAL_M).
#: Distance kept from the thresholds when placing the final z, so the outcome is unambiguous.
THRESHOLD_MARGIN: Final = 0.0005

# --- motion (Algorithm 1 / TrainingApp steps, see kuka_sunrise.md section 1) ---------------------
PTP_S: Final = 2.0               #: step 1, joint move to q0.
DOWN_S: Final = 2.0              #: step 2, 20 mm down.
SLIDE_XY_M: Final = (-0.015, -0.020)  #: step 3 lateral part of the slide.
SLIDE_Z_M: Final = -0.002        #: step 3 vertical part of the slide.
SLIDE_SPEED: Final = 0.010       #: m/s during the slide.
APPROACH_FORCE_N: Final = 10.0   #: step 3 stops when the resultant force reaches this.
PAUSE_S: Final = 0.2             #: step 4.
ALIGN_S: Final = 1.5             #: step 5.
ALIGN_LOWER_M: Final = 0.006     #: step 5 target lies 6 mm below the hole entry.
INSERT_TRAVEL_M: Final = 0.090   #: step 6 commanded travel along -z.
INSERT_SPEED: Final = 0.008      #: m/s of the step-6 set point.
SINE_TORQUE_NM: Final = 0.6      #: step 6 sine overlay about A (tool z).
SINE_HZ: Final = 4.5
HOLD_S: Final = 0.3              #: step 7.
LIFT_M: Final = 0.175            #: step 9.
LIFT_S: Final = 3.0

# --- contact model --------------------------------------------------------------------------------
SURFACE_STIFFNESS: Final = 20000.0  #: N/m, part surface in series with the position-held arm.
FRICTION: Final = 0.3               #: Coulomb coefficient peg/part.
CHAMFER_FORCE_N: Final = 1.0        #: contact force while the peg sits in the chamfer.
EXTRACT_FORCE_N: Final = 1.5        #: friction pulling on the peg while it is lifted out.
BREAKAWAY_S: Final = 0.3           #: time constant of the peg leaving the chamfer in step 6.
MASS_KG: Final = 4.0                #: apparent mass for the translational transient.
INERTIA_KGM2: Final = 0.05          #: apparent inertia for the rotational transient.
FORCE_NOISE_N: Final = 0.15
TORQUE_NOISE_NM: Final = 0.01

#: The trial's phases in order (Algorithm-1 steps 1-2, 3, 4, 5, 6, 7, 9).
PHASES: Final = ("approach", "slide", "pause", "align", "insert", "hold", "lift")


@dataclass(frozen=True)
class SimTrace:
    """One simulated trial: outcome, where it ended, and the sampled series (possibly empty)."""

    outcome: Outcome
    final_z_m: float
    insertion_depth_m: float
    duration_s: float
    end_reason: str
    t_s: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    tcp_z_m: np.ndarray
    #: Start times of the phases (approach, slide, pause, align, insert, hold, lift, end).
    phase_starts: tuple[float, ...]

    def robot_side_result(self) -> RobotSideResult:
        """The end of the trial when it ran to its end as simulated."""
        return RobotSideResult(
            self.outcome,
            f"{self.outcome.name.lower()}: final z {self.final_z_m * 1000:.1f} mm, "
            f"insertion ended by {self.end_reason}",
            self.duration_s, self.insertion_depth_m, self.final_z_m)


def draw_final_z(outcome: Outcome, rng: np.random.Generator) -> float:
    """Where the peg ends for ``outcome``: inside that outcome's band of final TCP z."""
    if outcome is Outcome.SUCCESS:
        # Most successes reach the bottom; some stop (wedged) between bottom and threshold.
        if rng.random() < 0.6:
            return Z_BOTTOM
        return float(rng.uniform(Z_BOTTOM, Z_SUCCESS_M - THRESHOLD_MARGIN))
    if outcome is Outcome.PARTIAL:
        return float(rng.uniform(Z_SUCCESS_M + THRESHOLD_MARGIN,
                                 Z_PARTIAL_M - THRESHOLD_MARGIN))
    if outcome is Outcome.FAILURE:
        return float(rng.uniform(Z_PARTIAL_M + THRESHOLD_MARGIN, Z_ENTRY - 0.001))
    raise ValueError(f"no final position for outcome {outcome.name}")


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _decay(t: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """Normalised free response of an underdamped second-order system (1 at t=0, -> 0)."""
    zeta = min(zeta, 0.99)
    omega_d = omega * math.sqrt(1.0 - zeta * zeta)
    return np.exp(-zeta * omega * t) * (
        np.cos(omega_d * t) + zeta / math.sqrt(1.0 - zeta * zeta) * np.sin(omega_d * t))


@dataclass(frozen=True)
class _Contact:
    """One trial's drawn contact geometry and residual misalignment."""

    lateral_error: float
    lateral_dir: float
    residual: np.ndarray
    tilt: np.ndarray
    lever: np.ndarray
    slide_friction: float

    @classmethod
    def draw(cls, rng: np.random.Generator) -> _Contact:
        # Keyword arguments are evaluated in order: the draws keep the trial's RNG sequence.
        return cls(lateral_error=rng.uniform(0.5e-3, 2.0e-3),
                   lateral_dir=rng.uniform(0.0, 2.0 * math.pi),
                   residual=rng.uniform(0.05e-3, 0.4e-3, size=2),
                   tilt=rng.uniform(-3e-3, 3e-3, size=2),
                   lever=rng.uniform(-3e-3, 3e-3, size=2),
                   slide_friction=rng.uniform(1.0, 4.0))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector (x, y) of the lateral error."""
        return np.array([math.cos(self.lateral_dir), math.sin(self.lateral_dir)])


@dataclass(frozen=True)
class _Plan:
    """The closed-form timeline of one trial: phase start times and how the insertion ends."""

    t_slide: float
    t_pause: float
    t_align: float
    t_insert: float
    t_hold: float
    t_lift: float
    t_end: float
    #: Duration of the whole step-3 slide path (the slide stops early, at contact).
    slide_full_s: float
    #: Normal force on the surface when the slide stops.
    normal_stop: float
    #: Step-6 set point z at the start of the insertion.
    z_cmd0: float
    #: Friction lag of the peg behind the insertion set point.
    lag: float
    slide_force: float
    end_reason: str
    end_force: float

    @property
    def phase_starts(self) -> tuple[float, ...]:
        return (0.0, self.t_slide, self.t_pause, self.t_align, self.t_insert, self.t_hold,
                self.t_lift, self.t_end)


def _plan(params: ImpedanceParameters, final_z: float, slide_friction: float,
          force_limit_n: float) -> _Plan:
    """Phase times: step 3 stops at |F| = 10 N; step 6 at the force limit or the path end."""
    # Step 3: contact where the set point crosses the surface, stop at |F| = 10 N.
    slide_len = math.hypot(math.hypot(*SLIDE_XY_M), SLIDE_Z_M)
    slide_full_s = slide_len / SLIDE_SPEED
    s_contact = (Z_SURFACE - Z_ABOVE) / SLIDE_Z_M
    normal_stop = APPROACH_FORCE_N / math.sqrt(1.0 + FRICTION * FRICTION)
    s_stop = min(1.0, s_contact + normal_stop / SURFACE_STIFFNESS / -SLIDE_Z_M)
    t_slide = PTP_S + DOWN_S
    t_pause = t_slide + s_stop * slide_full_s
    t_align = t_pause + PAUSE_S
    t_insert = t_align + ALIGN_S

    # Step 6: the set point runs down at constant speed; the peg follows with a friction lag,
    # stops at final_z, and the force builds up k_z * (final_z - z_cmd) until the force limit.
    z_cmd0 = Z_ENTRY - ALIGN_LOWER_M
    z_cmd_end = z_cmd0 - INSERT_TRAVEL_M
    lag = min(slide_friction / params.k_z, 0.8 * (final_z - z_cmd_end))
    t_full = INSERT_TRAVEL_M / INSERT_SPEED
    # z_cmd(t) where the peg starts moving, reaches final_z, and the force limit is reached.
    t_reach = (z_cmd0 - (final_z - lag)) / INSERT_SPEED
    t_limit = (z_cmd0 - (final_z - force_limit_n / params.k_z)) / INSERT_SPEED
    if t_limit < t_full:
        t_ins_len, end_reason = max(t_limit, t_reach), "force limit"
    else:
        t_ins_len, end_reason = t_full, "end of path"
    t_hold = t_insert + t_ins_len
    t_lift = t_hold + HOLD_S
    return _Plan(t_slide=t_slide, t_pause=t_pause, t_align=t_align, t_insert=t_insert,
                 t_hold=t_hold, t_lift=t_lift, t_end=t_lift + LIFT_S, slide_full_s=slide_full_s,
                 normal_stop=normal_stop, z_cmd0=z_cmd0, lag=lag, slide_force=lag * params.k_z,
                 end_reason=end_reason,
                 end_force=params.k_z * (final_z - (z_cmd0 - INSERT_SPEED * t_ins_len)))


@dataclass
class _Series:
    """The sampled series of one trial, filled phase by phase (noise-free)."""

    t: np.ndarray
    z: np.ndarray
    fz: np.ndarray
    fxy: np.ndarray
    txy: np.ndarray
    tz: np.ndarray

    @classmethod
    def at(cls, t: np.ndarray) -> _Series:
        n = t.size
        return cls(t, np.empty(n), np.zeros(n), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n))


def _fill_approach(series: _Series, plan: _Plan) -> None:
    """Steps 1-4: joint move, 20 mm down, slide to contact, pause on the surface."""
    t, z = series.t, series.z
    slide_dir = -np.asarray(SLIDE_XY_M) / math.hypot(*SLIDE_XY_M)  # friction opposes the slide
    m = t < PTP_S                                                       # step 1
    z[m] = Z_START
    m = (t >= PTP_S) & (t < plan.t_slide)                               # step 2
    z[m] = Z_START - 0.020 * (t[m] - PTP_S) / DOWN_S
    m = (t >= plan.t_slide) & (t < plan.t_pause)                        # step 3
    s = (t[m] - plan.t_slide) / plan.slide_full_s
    z_set = Z_ABOVE + SLIDE_Z_M * s
    normal = np.clip(SURFACE_STIFFNESS * (Z_SURFACE - z_set), 0.0, None)
    z[m] = np.maximum(z_set, Z_SURFACE)
    series.fz[m] = normal
    series.fxy[m] = FRICTION * normal[:, None] * slide_dir
    m = (t >= plan.t_pause) & (t < plan.t_align)                        # step 4
    z[m] = Z_SURFACE
    series.fz[m] = plan.normal_stop
    series.fxy[m] = FRICTION * plan.normal_stop * slide_dir * 0.5


def _fill_align(series: _Series, plan: _Plan, params: ImpedanceParameters,
                contact: _Contact) -> None:
    """Step 5: min-jerk down into the chamfer; lateral and rotational transients decay."""
    t, z = series.t, series.z
    m = (t >= plan.t_align) & (t < plan.t_insert)
    tau = t[m] - plan.t_align
    z_set = Z_SURFACE + (plan.z_cmd0 - Z_SURFACE) * _min_jerk(tau / ALIGN_S)
    z[m] = np.maximum(z_set, Z_ENTRY)
    series.fz[m] = params.k_z * (z[m] - z_set) + CHAMFER_FORCE_N
    lateral = contact.lateral_error * _decay(tau, math.sqrt(params.k_x / MASS_KG),
                                             params.zeta_t)
    series.fxy[m] = lateral[:, None] * np.array([params.k_x, params.k_y]) * contact.direction
    rot = _decay(tau, math.sqrt(params.k_c / INERTIA_KGM2), params.zeta_r)
    series.txy[m] = np.outer(rot, contact.tilt * np.array([params.k_c, params.k_b]))


def _fill_insert(series: _Series, plan: _Plan, params: ImpedanceParameters, contact: _Contact,
                 peg: str, final_z: float) -> None:
    """Step 6: the set point runs down; the peg breaks free of the chamfer and stops at
    ``final_z``, wedging harder the further the set point runs on."""
    t, z = series.t, series.z
    direction = contact.direction
    m = (t >= plan.t_insert) & (t < plan.t_hold)
    tau = t[m] - plan.t_insert
    z_set = plan.z_cmd0 - INSERT_SPEED * tau
    # The peg starts held in the chamfer (lag = the 6 mm of step 5) and breaks free.
    lag_now = plan.lag + max(ALIGN_LOWER_M - plan.lag, 0.0) * np.exp(-tau / BREAKAWAY_S)
    z[m] = np.clip(z_set + lag_now, final_z, Z_ENTRY)
    series.fz[m] = params.k_z * (z[m] - z_set)
    # Wedging load once the peg has stopped.
    pushing = np.clip(series.fz[m] - plan.slide_force, 0.0, None)
    series.fxy[m] = (contact.residual * np.array([params.k_x, params.k_y]) * direction
                     + 0.1 * pushing[:, None] * direction)
    series.txy[m] = (contact.tilt * np.array([params.k_c, params.k_b]) * 0.3
                     + pushing[:, None] * contact.lever)
    coupling = 0.3 if peg == "cylinder" else 0.9
    series.tz[m] = coupling * SINE_TORQUE_NM * np.sin(2.0 * math.pi * SINE_HZ * tau)


def _fill_hold_and_lift(series: _Series, plan: _Plan, contact: _Contact,
                        final_z: float) -> None:
    """Step 7 (the hold force relaxes) and step 9 (lift, friction until clear of the hole)."""
    t, z = series.t, series.z
    m = (t >= plan.t_hold) & (t < plan.t_lift)                          # step 7
    relax = 0.2 + 0.8 * np.exp(-(t[m] - plan.t_hold) / 0.05)
    z[m] = final_z
    series.fz[m] = plan.end_force * relax
    series.txy[m] = np.outer(relax, plan.end_force * contact.lever)
    m = t >= plan.t_lift                                                # step 9
    z[m] = final_z + LIFT_M * _min_jerk((t[m] - plan.t_lift) / LIFT_S)
    series.fz[m] = np.where(z[m] < Z_ENTRY, -EXTRACT_FORCE_N, 0.0)


def simulate(parameters: ImpedanceParameters, peg: str, outcome: Outcome,
             rng: np.random.Generator, rate_hz: float, force_limit_n: float,
             final_z_m: float | None = None) -> SimTrace:
    """Build the series of one trial ending in ``outcome``; ``rate_hz = 0`` gives no samples.

    ``final_z_m`` (e.g. a recorded end position) replaces the drawn final z; it is clipped to
    the hole (entry to bottom).
    """
    final_z = draw_final_z(outcome, rng)
    if final_z_m is not None and math.isfinite(final_z_m):
        final_z = min(max(float(final_z_m), Z_BOTTOM), Z_ENTRY - 0.001)
    contact = _Contact.draw(rng)
    plan = _plan(parameters, final_z, contact.slide_friction, force_limit_n)
    if rate_hz <= 0.0:
        empty = np.zeros((0, 3))
        return SimTrace(outcome, final_z, Z_ENTRY - final_z, plan.t_end, plan.end_reason,
                        np.zeros(0), empty, empty, np.zeros(0), plan.phase_starts)

    series = _Series.at(np.arange(int(math.floor(plan.t_end * rate_hz)) + 1) / rate_hz)
    _fill_approach(series, plan)
    _fill_align(series, plan, parameters, contact)
    _fill_insert(series, plan, parameters, contact, peg, final_z)
    _fill_hold_and_lift(series, plan, contact, final_z)
    n = series.t.size
    force = np.column_stack([series.fxy, series.fz]) + rng.normal(0.0, FORCE_NOISE_N, size=(n, 3))
    torque = (np.column_stack([series.txy, series.tz])
              + rng.normal(0.0, TORQUE_NOISE_NM, size=(n, 3)))
    return SimTrace(outcome, final_z, Z_ENTRY - final_z, plan.t_end, plan.end_reason, series.t,
                    force, torque, series.z, plan.phase_starts)
