"""The ``physics`` backend: each trial simulated in MuJoCo, the outcome caused by the contact.

Same interface and streaming rules as ``sim`` (docs/sim.md): deterministic for (seed, peg,
trial id, parameters); ``time_scale`` paces the series against wall time; ``abort()`` and the
trial deadline are checked every 50 ms of simulated time. MuJoCo is imported when a backend
is made, not with this module, so that the registry can read the class's options cheaply.
"""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING

from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import (
    STAND_IN_OPTIONS,
    Pacer,
    RobotBackend,
    RobotSideResult,
    TrialRequest,
    WrenchCallback,
    WrenchSample,
    check_stand_in_options,
)
from pegimp_ros.robot.physics.model import PhysicsParameters, SolverSettings
from pegimp_ros.robot.sim.backend import trial_rng
from pegimp_ros.robot.sim.trajectory import PHASES, Z_ENTRY

if TYPE_CHECKING:
    from pegimp_ros.robot.physics.engine import PegCell, PhysicsTrace


class PhysicsBackend(RobotBackend):
    """Simulated cell with rigid-body contact: peg, hole and Cartesian impedance in MuJoCo.

    :param seed: base seed; a trial depends only on (seed, peg, trial id, parameters).
    :param time_scale: 1.0 real time (about 17-23 s a trial), 0 as fast as possible.
    :param wrench_rate_hz: samples per simulated second; 0 streams none.
    :param force_limit_n: insertion stops when the force along tool z reaches this.
    :param physics: free physical parameters (defaults: the calibrated values of docs/physics.md).
    :param solver: integration settings.
    """

    name = "physics"
    summary = "MuJoCo contact simulation"
    options = STAND_IN_OPTIONS

    def __init__(self, seed: int = 0, time_scale: float = 0.0, wrench_rate_hz: float = 100.0,
                 force_limit_n: float = 55.0, physics: PhysicsParameters | None = None,
                 solver: SolverSettings | None = None) -> None:
        check_stand_in_options(time_scale, wrench_rate_hz, force_limit_n)
        from pegimp_ros.robot.physics import engine  # MuJoCo, only once a backend is made

        self._engine = engine
        self.seed = int(seed)
        self.time_scale = float(time_scale)
        self.wrench_rate_hz = float(wrench_rate_hz)
        self.force_limit_n = float(force_limit_n)
        self.physics = physics or PhysicsParameters()
        self.solver = solver or SolverSettings()
        self._cells: dict[str, PegCell] = {}
        super().__init__()

    def _cell(self, peg: str) -> PegCell:
        if peg not in self._cells:
            self._cells[peg] = self._engine.PegCell(peg, self.physics, self.solver)
        return self._cells[peg]

    def simulate(self, request: TrialRequest) -> PhysicsTrace:
        """The trial's outcome and series, without streaming or pacing (deterministic)."""
        rng = trial_rng(self.seed, request.peg, request.trial_id, request.parameters)
        return self._cell(request.peg).run(request.parameters, rng, self.wrench_rate_hz,
                                           self.force_limit_n)

    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        pacer = Pacer(request, self.time_scale, abort_event, deadline)
        cell = self._cell(request.peg)
        rng = trial_rng(self.seed, request.peg, request.trial_id, request.parameters)
        emitted = 0

        def flush(until_t: float) -> None:
            # Stream the samples simulated so far (up to until_t), each exactly once.
            nonlocal emitted
            samples = cell.samples
            while emitted < len(samples.t) and samples.t[emitted] <= until_t:
                w = samples.wrench[emitted]
                emit(WrenchSample(samples.t[emitted], (w[0], w[1], w[2]), (w[5], w[4], w[3]),
                                  samples.z[emitted]))
                emitted += 1

        def on_chunk(sim_t: float) -> None:
            flush(sim_t)
            if pacer.wait_until(sim_t):
                raise self._engine.TrialAborted(sim_t)
            pacer.check_deadline(sim_t)

        try:
            trace = cell.run(request.parameters, rng, self.wrench_rate_hz, self.force_limit_n,
                             on_chunk, abort_event)
        except self._engine.TrialAborted as aborted:
            sim_t = float(aborted.args[0])
            z = cell.tip_z()
            return RobotSideResult(Outcome.ABORTED, f"aborted at simulated t={sim_t:.2f} s",
                                   sim_t, max(0.0, Z_ENTRY - z), z)
        # Free motion at the end of the lift is appended in closed form; stream the rest.
        if abort_event.is_set():
            return RobotSideResult(Outcome.ABORTED, "aborted during the lift", trace.duration_s,
                                   trace.insertion_depth_m, trace.final_z_m)
        flush(math.inf)
        if pacer.wait_until(trace.duration_s):
            return RobotSideResult(Outcome.ABORTED, "aborted at the end of the lift",
                                   trace.duration_s, trace.insertion_depth_m, trace.final_z_m)
        return trace.robot_side_result()

    def _close(self) -> None:
        self._cells.clear()


__all__ = ["PHASES", "PhysicsBackend"]
