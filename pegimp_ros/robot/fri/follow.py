"""Joint motion of the fake FRI controller in step with the simulated trial the bridge runs.

Model (documented in docs/fri.md): the ``sim`` backend is deterministic, so the follower
rebuilds the bridge's trial from its TrialCommand (same seed, same model,
:meth:`SimBackend.simulate`) and plays its series against the wall clock from the moment the
command arrived, one simulated second per ``time_scale`` seconds (0 = the bridge runs as fast as it
can: the arm jumps to the trial's last pose). Joints: an IK-free, first-order mapping of the
TCP height, ``q = q0 + J(q0)^+ (0, 0, z - z0, 0, 0, 0)`` with ``J`` the flange Jacobian at the
start configuration q0 and ``z0`` the TCP height there. External force: the trial's simulated
wrench at the flange; external joint torques ``J(q)^T F``; measured torques gravity-like plus
the external ones. A TrialResult that comes before the series' end (an aborted trial) stops
the arm where it was. Between trials the arm holds the pose the last trial ended in (lifted),
without contact.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Final

import numpy as np

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.fri.fake_robot import Q0_RAD, JointState
from pegimp_ros.robot.fri.wrench import flange_jacobian

#: Gravity-like torque amplitudes of the measured torques (Nm), as in the fixed trial shape.
GRAVITY_NM: Final = (0.0, 38.0, 1.5, -17.0, 0.8, 2.5, 0.1)
#: Sample rate of the rebuilt series when the bridge streams none.
DEFAULT_RATE_HZ: Final = 100.0


@dataclass(frozen=True)
class _Series:
    t_s: np.ndarray
    z_m: np.ndarray
    wrench: np.ndarray   # n x 6: Fx Fy Fz Tx Ty Tz


def _z_to_joints() -> np.ndarray:
    """7-vector: joint change per metre of TCP z (pseudo-inverse of the Jacobian at q0)."""
    jacobian = flange_jacobian(Q0_RAD)
    return np.asarray(np.linalg.pinv(jacobian)[:, 2], dtype=float)


class SimTrialFollower:
    """A fake-robot trajectory (``t -> JointState``) following the bridge's simulated trials."""

    def __init__(self, seed: int = 0, time_scale: float = 0.0,
                 wrench_rate_hz: float = DEFAULT_RATE_HZ) -> None:
        from pegimp_ros.robot.sim.backend import SimBackend
        from pegimp_ros.robot.sim.trajectory import Z_START

        rate = wrench_rate_hz if wrench_rate_hz > 0 else DEFAULT_RATE_HZ
        self._backend = SimBackend(seed=seed, time_scale=0.0, wrench_rate_hz=rate)
        self._time_scale = float(time_scale)
        self._z0 = Z_START
        self._per_metre = _z_to_joints()
        self._lock = threading.Lock()
        self._series: _Series | None = None
        self._started = 0.0
        self._final_z = Z_START
        #: Trials followed (commands whose series was rebuilt).
        self.trials = 0
        self.last_trial_id = -1

    def on_command(self, trial_id: int, peg: str, parameters: ImpedanceParameters,
                   received_at: float | None = None) -> None:
        """A TrialCommand reached the bridge: rebuild its series and play it from now."""
        trace = self._backend.simulate(TrialRequest(trial_id, peg, parameters))
        series = _Series(trace.t_s, trace.tcp_z_m,
                         np.column_stack([trace.force, trace.torque]))
        with self._lock:
            self._series = series
            self._started = time.monotonic() if received_at is None else received_at
            self._final_z = float(trace.tcp_z_m[-1]) if trace.tcp_z_m.size else self._final_z
            self.trials += 1
            self.last_trial_id = trial_id

    def on_result(self, trial_id: int, received_at: float | None = None) -> None:
        """The bridge's TrialResult: a trial that ended early (aborted) stops where it was."""
        now = time.monotonic() if received_at is None else received_at
        with self._lock:
            if self._series is None or trial_id != self.last_trial_id:
                return
            z, _ = self._lookup_locked(now)
            self._series, self._final_z = None, z

    def _lookup(self, now: float) -> tuple[float, np.ndarray]:
        with self._lock:
            return self._lookup_locked(now)

    def _lookup_locked(self, now: float) -> tuple[float, np.ndarray]:
        series, started, final_z = self._series, self._started, self._final_z
        none = np.zeros(6)
        if series is None or not series.t_s.size:
            return final_z, none
        sim_t = (now - started) / self._time_scale if self._time_scale > 0 else math.inf
        if sim_t > float(series.t_s[-1]):
            return final_z, none
        index = int(np.searchsorted(series.t_s, sim_t, side="right")) - 1
        index = min(max(index, 0), series.t_s.size - 1)
        return float(series.z_m[index]), series.wrench[index]

    def __call__(self, _t: float) -> JointState:
        z, wrench = self._lookup(time.monotonic())
        position = tuple(float(q) for q in np.asarray(Q0_RAD) + self._per_metre * (z - self._z0))
        if np.any(wrench):
            external = tuple(float(v) for v in flange_jacobian(position).T @ wrench)
        else:
            external = (0.0,) * len(position)
        torque = tuple(g * math.cos(q) + e for g, q, e in zip(GRAVITY_NM, position, external))
        return JointState(position, torque, external, tuple(float(v) for v in wrench))
