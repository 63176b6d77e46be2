"""Run many physics trials in parallel worker processes (calibration and validation sweeps).

Each worker builds its own :class:`~.engine.PegCell` per peg and runs the rows it is given; a
trial depends only on (seed, peg, row, parameters), so the split over workers does not change
any outcome. Workers are started with ``spawn`` and joined before the call returns; a worker
whose parent dies (a sweep script killed) gets SIGTERM from the kernel.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pegimp_ros.core.outcome import Outcome
from pegimp_ros.core.processes import die_with_parent
from pegimp_ros.robot.physics.model import PhysicsParameters


@dataclass(frozen=True)
class SweepResult:
    """One peg's sweep: outcome code (:class:`~pegimp_ros.core.outcome.Outcome` values), final
    tip z and wall seconds per row."""

    peg: str
    rows: np.ndarray
    outcome: np.ndarray
    final_z_m: np.ndarray
    wall_s: np.ndarray

    @property
    def success(self) -> np.ndarray:
        return self.outcome == Outcome.SUCCESS


def _work(job: tuple[PhysicsParameters, str, int, list[int], np.ndarray]
          ) -> list[tuple[int, int, float, float]]:
    """Worker: run ``rows`` of ``design`` for one peg; (row, code, final z, wall s) each."""
    import time

    from pegimp_ros.core.impedance import ImpedanceParameters
    from pegimp_ros.robot.physics.engine import PegCell
    from pegimp_ros.robot.sim.backend import trial_rng

    physics, peg, seed, rows, design = job
    cell = PegCell(peg, physics)
    out = []
    for row, values in zip(rows, design, strict=True):
        parameters = ImpedanceParameters.from_sequence(values)
        started = time.perf_counter()
        trace = cell.run(parameters, trial_rng(seed, peg, row, parameters), 0.0, 55.0)
        out.append((row, int(Outcome[trace.outcome.name]), trace.final_z_m,
                    time.perf_counter() - started))
    return out


def run_sweep(physics: PhysicsParameters, pegs: Sequence[str], rows: np.ndarray,
              design: np.ndarray, seed: int = 0, processes: int = 2) -> dict[str, SweepResult]:
    """Run ``design`` (the rows ``rows`` of the paper design) on every peg in ``processes``
    workers. Trial ids are the row numbers, so results match a campaign of the same rows."""
    rows = np.asarray(rows, dtype=int)
    chunks = max(1, processes) * 2
    jobs = []
    for peg in pegs:
        for part in np.array_split(np.arange(len(rows)), chunks):
            if len(part):
                jobs.append((physics, peg, seed, [int(r) for r in rows[part]], design[part]))
    if processes <= 1:
        done = [_work(job) for job in jobs]
    else:
        context = multiprocessing.get_context("spawn")
        with context.Pool(processes, initializer=die_with_parent,
                          initargs=(os.getpid(),)) as pool:
            done = pool.map(_work, jobs, chunksize=1)
    results: dict[str, SweepResult] = {}
    for peg in pegs:
        items = sorted(item for job, part in zip(jobs, done, strict=True) if job[1] == peg
                       for item in part)
        results[peg] = SweepResult(
            peg, np.array([i[0] for i in items], dtype=int),
            np.array([i[1] for i in items], dtype=int),
            np.array([i[2] for i in items], dtype=float),
            np.array([i[3] for i in items], dtype=float))
    return results


def subsample_rows(count: int, seed: int) -> np.ndarray:
    """``count`` rows of the 6,561-row paper design, seeded, spread over its bin cells: the
    rows are drawn without replacement and sorted (a random subsample of the bin grid)."""
    if not 1 <= count <= 6561:
        raise ValueError(f"count must be in 1..6561, got {count}")
    rng = np.random.default_rng([seed, 6561])
    return np.sort(rng.choice(6561, size=count, replace=False))
