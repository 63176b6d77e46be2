"""The ``sim`` backend: an in-process, deterministic stand-in for the KUKA cell.

The outcome of a trial is drawn from the fitted outcome model (:mod:`.model`); the wrench and
TCP z series (:mod:`.trajectory`) are then built to end where that outcome puts the peg, and
streamed at ``wrench_rate_hz`` of simulated time, paced by ``time_scale``.
"""

from __future__ import annotations

import math
import os
import threading
from typing import Final

import numpy as np

from pegimp_ros.core.impedance import PEGS, ImpedanceParameters, validate_peg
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
from pegimp_ros.robot.sim.model import OutcomeModel, load_model
from pegimp_ros.robot.sim.trajectory import PHASES, Z_ENTRY, SimTrace, simulate

#: Simulated seconds streamed between two pacing/abort/deadline checks.
CHUNK_S: Final = 0.05


def trial_rng(seed: int, peg: str, trial_id: int,
              parameters: ImpedanceParameters) -> np.random.Generator:
    """The RNG of one trial, a function of (seed, peg, trial id, parameter values) only."""
    values = [int(round(v * 1000.0)) for v in parameters.as_tuple()]
    return np.random.default_rng(
        [seed % 2**64, PEGS.index(validate_peg(peg)), trial_id % 2**64, *values])


def draw_outcome(model: OutcomeModel, peg: str, parameters: ImpedanceParameters,
                 u: float) -> Outcome:
    """SUCCESS if ``u < p_success``, else PARTIAL if ``u < p_partial``, else FAILURE."""
    p_success, p_partial = model.probabilities(peg, parameters.as_array()[None, :])
    if u < p_success[0]:
        return Outcome.SUCCESS
    if u < p_partial[0]:
        return Outcome.PARTIAL
    return Outcome.FAILURE


def _wrench_samples(trace: SimTrace) -> list[WrenchSample]:
    """The trace's series as the samples a trial streams."""
    return [WrenchSample(t, (f[0], f[1], f[2]), (q[0], q[1], q[2]), z)
            for t, f, q, z in zip(trace.t_s.tolist(), trace.force.tolist(),
                                  trace.torque.tolist(), trace.tcp_z_m.tolist())]


class SimBackend(RobotBackend):
    """Simulated cell: draws the outcome from the fitted model and streams a wrench series.

    :param seed: base seed; a trial's draws depend only on (seed, peg, trial id, parameters).
    :param time_scale: 1.0 real time (about 22 s a trial), 0 as fast as possible.
    :param wrench_rate_hz: samples per simulated second; 0 streams none.
    :param force_limit_n: insertion stops when the force along z reaches this.
    :param model_path: outcome model YAML; default the committed ``config/sim_outcome_model.yaml``.
    """

    name = "sim"
    summary = "the simulated robot (fitted outcome model)"
    options = STAND_IN_OPTIONS

    def __init__(self, seed: int = 0, time_scale: float = 0.0, wrench_rate_hz: float = 100.0,
                 force_limit_n: float = 55.0,
                 model_path: str | os.PathLike[str] | None = None) -> None:
        check_stand_in_options(time_scale, wrench_rate_hz, force_limit_n)
        self.seed = int(seed)
        self.time_scale = float(time_scale)
        self.wrench_rate_hz = float(wrench_rate_hz)
        self.force_limit_n = float(force_limit_n)
        self.model = load_model(model_path)
        super().__init__()

    def simulate(self, request: TrialRequest) -> SimTrace:
        """The trial's outcome and series, without streaming or pacing (deterministic)."""
        rng = trial_rng(self.seed, request.peg, request.trial_id, request.parameters)
        outcome = draw_outcome(self.model, request.peg, request.parameters, float(rng.random()))
        return simulate(request.parameters, request.peg, outcome, rng, self.wrench_rate_hz,
                        self.force_limit_n)

    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        pacer = Pacer(request, self.time_scale, abort_event, deadline)
        trace = self.simulate(request)
        samples = _wrench_samples(trace)
        chunk_ends = np.arange(CHUNK_S, trace.duration_s + CHUNK_S, CHUNK_S)
        bounds = np.searchsorted(trace.t_s, chunk_ends, side="left").tolist() if samples else []
        start_index = 0
        for chunk, sim_t in enumerate(chunk_ends.tolist()):
            chunk_start = sim_t - CHUNK_S
            # Pace: chunk k is released once its simulated start time has passed.
            if pacer.wait_until(chunk_start) or abort_event.is_set():
                return self._aborted(trace, chunk_start, samples, start_index)
            pacer.check_deadline(chunk_start)
            if samples:
                stop = bounds[chunk]
                for index in range(start_index, stop):
                    emit(samples[index])
                start_index = stop
        if pacer.wait_until(trace.duration_s):
            return self._aborted(trace, trace.duration_s, samples, start_index)
        return trace.robot_side_result()

    @staticmethod
    def _aborted(trace: SimTrace, sim_t: float, samples: list[WrenchSample],
                 emitted: int) -> RobotSideResult:
        phase = PHASES[max(0, int(np.searchsorted(trace.phase_starts, sim_t, side="right")) - 1)
                       ] if sim_t < trace.duration_s else "end"
        z = samples[emitted - 1].tcp_z_m if emitted > 0 else math.nan
        depth = max(0.0, Z_ENTRY - z) if math.isfinite(z) else math.nan
        return RobotSideResult(Outcome.ABORTED, f"aborted at simulated t={sim_t:.2f} s ({phase})",
                               sim_t, depth, z)
