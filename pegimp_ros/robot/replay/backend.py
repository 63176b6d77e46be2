"""The ``replay`` backend: answers each trial from recorded data, like a cell that remembers.

A set equal (at the data's resolution) to a recorded trial of the peg gets the recorded
outcome, the recorded final z where the source has one, and the ``sim`` backend's Algorithm-1
wrench series built to end there, streamed and paced by ``time_scale`` exactly like ``sim``.
Several recorded trials of one set are answered in turn (cycling). A set not in the data ends
as REJECTED with the detail "not in the replay data": nothing was run, so it is no trial; the
rejection is final (marked invalid for this data), so a campaign records it and does not retry it.
"""

from __future__ import annotations

import math
import os
import threading

from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import (
    STAND_IN_OPTIONS,
    BackendOption,
    RobotSideResult,
    TrialRequest,
    WrenchCallback,
)
from pegimp_ros.robot.replay.data import RecordedTrial, ReplayData
from pegimp_ros.robot.sim.backend import SimBackend, trial_rng
from pegimp_ros.robot.sim.trajectory import SimTrace, simulate

#: Detail of a trial whose set has no recorded trial (prefix; the set follows).
NOT_IN_DATA = "not in the replay data"


class ReplayBackend(SimBackend):
    """Replays recorded outcomes with a consistent wrench series.

    :param replay_data: campaign directory (``results.csv``), bag, authors' file or directory of
        ``parameters_<peg>.txt``; or an already loaded :class:`ReplayData`.
    :param seed: seed of the wrench series (the outcome comes from the data).
    :param time_scale: 1.0 real time, 0 as fast as possible (as ``sim``).
    :param wrench_rate_hz: samples per trial second; 0 streams none.
    :param force_limit_n: insertion stops when the force along z reaches this.
    """

    name = "replay"
    summary = "answers from recorded data"
    options = (
        BackendOption("replay_data", "", "recorded data the replay backend answers from: a "
                      "directory of the authors' parameters_<peg>.txt, one such file, a bag or a "
                      "campaign directory", required=True),
        *STAND_IN_OPTIONS,
    )

    def __init__(self, replay_data: str | os.PathLike[str] | ReplayData, seed: int = 0,
                 time_scale: float = 0.0, wrench_rate_hz: float = 100.0,
                 force_limit_n: float = 55.0) -> None:
        self.data = (replay_data if isinstance(replay_data, ReplayData)
                     else ReplayData.load(replay_data))
        self._served: dict[tuple[str, tuple[int, ...]], int] = {}
        self._current: RecordedTrial | None = None
        super().__init__(seed=seed, time_scale=time_scale, wrench_rate_hz=wrench_rate_hz,
                         force_limit_n=force_limit_n)

    def next_recorded(self, request: TrialRequest) -> tuple[RecordedTrial, int, int] | None:
        """The recorded trial that answers ``request`` (advancing the turn), index and count."""
        recorded = self.data.lookup(request.peg, request.parameters)
        if not recorded:
            return None
        key = (request.peg, self.data.key(request.parameters.as_tuple()))
        turn = self._served.get(key, 0)
        self._served[key] = turn + 1
        return recorded[turn % len(recorded)], turn % len(recorded), len(recorded)

    def simulate(self, request: TrialRequest) -> SimTrace:
        """The series of the recorded trial chosen by :meth:`next_recorded` for this request."""
        trial = self._current
        if trial is None:
            raise RuntimeError("simulate() is called by run_trial after the lookup")
        rng = trial_rng(self.seed, request.peg, request.trial_id, request.parameters)
        final_z = trial.final_z_m if math.isfinite(trial.final_z_m) else None
        return simulate(request.parameters, request.peg, trial.outcome, rng, self.wrench_rate_hz,
                        self.force_limit_n, final_z_m=final_z)

    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        found = self.next_recorded(request)
        if found is None:
            # Final for this data: the set can never run here, so a campaign records it as
            # REJECTED (not a trial, never retried) instead of waiting for it.
            return RobotSideResult(Outcome.REJECTED,
                            f"{NOT_IN_DATA}: {request.parameters} on {request.peg}",
                            0.0, math.nan, math.nan, expected_samples=0, started=False,
                            invalid=True)
        self._current, index, count = found
        key = (request.peg, self.data.key(request.parameters.as_tuple()))
        try:
            end = super()._run_trial(request, emit, abort_event, deadline)
        except BaseException:
            self._served[key] -= 1  # a trial cut short does not use up its recorded answer
            raise
        finally:
            self._current = None
        if end.outcome is Outcome.ABORTED:
            self._served[key] -= 1
            return end
        if count == 1:
            return end
        return RobotSideResult(end.outcome, f"{end.detail} (recorded trial {index + 1} of {count})",
                        end.duration_s, end.insertion_depth_m, end.final_z_m)
