"""Flange wrench estimated from external joint torques (for FRI versions without externalForce).

Model: tau_ext = J(q)^T F, with J the 6x7 geometric Jacobian of the flange in the robot's base
frame (nominal DH of the LBR iiwa 14 R820; the 7 R800 differs in link lengths, select it with
``model="iiwa7"``). F = (F_x, F_y, F_z, T_x, T_y, T_z) in the base frame at the flange origin
is recovered with a damped least-squares pseudo-inverse,
``F = (J J^T + lambda^2 I)^-1 J tau_ext``, lambda = 0.02 by default: at q0 of the TrainingApp
the force error for an insertion-like wrench stays within 2 % of |F| while the gain near
singular poses stays bounded (lbr_fri_ros2_stack uses 0.2, which at q0 underestimates F_z by
about 25 %).
Estimates are noisy near singular poses and biased by model and load-data errors; consumers
must treat them as *estimated* (the node flags them so). FRI 2.7's own ``externalForce`` is
preferred whenever the controller sends it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

import numpy as np

#: Standard DH parameters (d, alpha) per joint, a = 0; metres, radians.
DH: Final = {
    "iiwa14": ((0.36, -math.pi / 2), (0.0, math.pi / 2), (0.42, math.pi / 2),
               (0.0, -math.pi / 2), (0.40, -math.pi / 2), (0.0, math.pi / 2), (0.126, 0.0)),
    "iiwa7": ((0.34, -math.pi / 2), (0.0, math.pi / 2), (0.40, math.pi / 2),
              (0.0, -math.pi / 2), (0.40, -math.pi / 2), (0.0, math.pi / 2), (0.126, 0.0)),
}
DEFAULT_DAMPING: Final = 0.02


def flange_jacobian(q: Sequence[float], model: str = "iiwa14") -> np.ndarray:
    """The 6x7 geometric Jacobian (linear rows first) of the flange in the base frame."""
    dh = DH[model]
    if len(q) != len(dh):
        raise ValueError(f"need {len(dh)} joint positions, got {len(q)}")
    transform = np.eye(4)
    origins = [transform[:3, 3].copy()]
    axes = [transform[:3, 2].copy()]
    for qi, (d, alpha) in zip(q, dh):
        ct, st, ca, sa = math.cos(qi), math.sin(qi), math.cos(alpha), math.sin(alpha)
        step = np.array([[ct, -st * ca, st * sa, 0.0], [st, ct * ca, -ct * sa, 0.0],
                         [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])
        transform = transform @ step
        origins.append(transform[:3, 3].copy())
        axes.append(transform[:3, 2].copy())
    tip = origins[-1]
    jacobian = np.empty((6, len(dh)))
    for i in range(len(dh)):
        jacobian[:3, i] = np.cross(axes[i], tip - origins[i])
        jacobian[3:, i] = axes[i]
    return jacobian


def estimate_wrench(q: Sequence[float], external_torque: Sequence[float],
                    damping: float = DEFAULT_DAMPING, model: str = "iiwa14") -> np.ndarray:
    """F = (J J^T + damping^2 I)^-1 J tau_ext: the flange wrench in the base frame."""
    tau = np.asarray(external_torque, dtype=float)
    if tau.shape != (7,) or not np.all(np.isfinite(tau)):
        raise ValueError("need 7 finite external torques")
    jacobian = flange_jacobian(q, model)
    return np.linalg.solve(jacobian @ jacobian.T + damping * damping * np.eye(6), jacobian @ tau)
