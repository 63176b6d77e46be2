"""The adaptive design's planner: the plan grows from the learner's proposals while it runs.

ROS-free. :class:`~pegimp_ros.campaign.scheduler.CampaignRun` asks :meth:`AdaptivePlanner.top_up`
for new trials whenever it could dispatch (the planner offers what
:class:`~pegimp_ros.campaign.plan.GrowingPlan` asks); the planner derives each peg's state from
the campaign store alone (finished rows in trial-id order, proposed trials without an outcome),
asks the peg's :class:`~pegimp_ros.adaptive.learner.AdaptiveLearner` for the next sets and
appends them to ``trials.csv`` (with their trial ids) before they are dispatched. A resumed
run therefore rebuilds the same state and proposes the same next sets for a given seed.

Pegs run one after the other, in the configured order; the stop rules hold per peg:

* ``target_successes`` K: the peg is done once K trials ended SUCCESS on the robot (trials in
  flight finish and are recorded; proposals not yet sent stay in ``trials.csv`` without an
  outcome and are cancelled for this run);
* ``budget`` N: at most N trials of the peg are proposed: finished ones with an outcome plus
  those without one yet. REJECTED sets (the robot side refused them, e.g. "not in the replay
  data") are no trials and do not count;
* every pool set tried, or :data:`MAX_REJECTED_IN_A_ROW` proposals refused in a row (the pool
  does not fit the robot side, e.g. free proposals on a replay backend).

``batch`` B > 0: B sets per model update, proposed once none of the peg's trials is queued or
in flight (deterministic for any number of cells). ``batch`` 0: one set per idle cell, the sets
in flight on other cells passed to the learner as pending.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from pegimp_ros.adaptive.learner import AdaptiveLearner, Finished, finished_from_rows
from pegimp_ros.adaptive.pools import AdaptiveSetupError, build_learners, check_prior
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.store import CampaignStore, PlannedTrial, ResultRow
from pegimp_ros.core.impedance import ImpedanceError, ImpedanceParameters
from pegimp_ros.core.outcome import Outcome

#: A peg stops when this many proposals in a row were refused by the robot side.
MAX_REJECTED_IN_A_ROW: Final = 50
#: One row per run of the campaign (created, then each resume): the stop rules it ran with and
#: the campaign's pegs whose own data its prior was trained on, as the prior's card says ('' for
#: none, ``unknown`` when the card does not say; only a run with ``allow_prior_on_target`` can
#: have any).
RUNS_FILE: Final = "adaptive_runs.csv"
RUNS_COLUMNS: Final = ("started_at", "target_successes", "budget", "prior_on_target")


@dataclass(frozen=True)
class PegState:
    """One peg of an adaptive campaign as the store has it."""

    peg: str
    #: Labelled trials (SUCCESS, PARTIAL, FAILURE) in trial-id order: the learner's input.
    finished: list[Finished]
    #: Proposed trials without an outcome (queued, in flight, set aside, or left by a crash).
    unresolved: list[PlannedTrial]
    #: Parameter sets the robot side refused (REJECTED rows), never proposed again.
    rejected: list[tuple[float, ...]]
    rejected_in_a_row: int

    @property
    def successes(self) -> int:
        return sum(1 for f in self.finished if f.outcome == Outcome.SUCCESS.name)


class AdaptivePlanner:
    """Proposes the adaptive campaign's next trials and decides when each peg is done."""

    def __init__(self, config: CampaignConfig, store: CampaignStore,
                 learners: Mapping[str, AdaptiveLearner] | None = None,
                 on_proposal: Callable[[float], None] | None = None,
                 allow_prior_on_target: bool = False) -> None:
        """``allow_prior_on_target``: use a prior whose card says it was trained on one of the
        campaign's pegs (or does not say which pegs); refused otherwise
        (:func:`~pegimp_ros.adaptive.pools.check_prior`)."""
        self.config = config
        self.store = store
        try:
            prior_on_target = (check_prior(config.prior, config.pegs, allow_prior_on_target)
                               if config.prior else "")
        except AdaptiveSetupError as error:
            raise CampaignConfigError(str(error)) from error
        #: The campaign's pegs whose own data the prior was trained on ('' for none,
        #: ``unknown`` when its card does not say; only with ``allow_prior_on_target``).
        self.prior_on_target = prior_on_target
        self.learners = (dict(learners) if learners is not None
                         else build_learners(config, allow_prior_on_target))
        # Imported now, not during the first model update between two trials (seconds).
        import sklearn.ensemble  # noqa: F401
        #: Called with the seconds each proposal (model update included) took.
        self.on_proposal = on_proposal
        self._states: dict[str, PegState] = {}
        self._reasons: dict[str, str] = {}
        self._state_key: tuple[int, int] = (-1, -1)
        self._pool_empty_at: dict[str, tuple[int, int]] = {}
        record_run(store.directory, config, prior_on_target)

    # --- state ----------------------------------------------------------------------------------
    def state(self, peg: str) -> PegState:
        """The peg's state, re-derived from the store whenever it changed."""
        key = (len(self.store.plan), len(self.store.finished))
        if key != self._state_key:
            self._states = {p: self._derive(p) for p in self.config.pegs}
            self._reasons = {}
            self._state_key = key
        return self._states[peg]

    def _derive(self, peg: str) -> PegState:
        rows: list[ResultRow] = sorted((r for r in self.store.finished.values() if r.peg == peg),
                                       key=lambda r: r.trial_id)
        rejected = [r.parameters.as_tuple() for r in rows if r.outcome == Outcome.REJECTED.name]
        in_a_row = 0
        for row in reversed(rows):
            if row.outcome != Outcome.REJECTED.name:
                break
            in_a_row += 1
        unresolved = [t for t in self.store.plan
                      if t.peg == peg and t.trial_id not in self.store.finished]
        return PegState(peg, finished_from_rows(rows), unresolved, rejected, in_a_row)

    def stop_reason(self, peg: str) -> str:
        """Why the peg is done ('' while it is not)."""
        state = self.state(peg)
        if peg not in self._reasons:
            self._reasons[peg] = self._stop_reason(peg, state)
        return self._reasons[peg]

    def _stop_reason(self, peg: str, state: PegState) -> str:
        if state.rejected_in_a_row >= MAX_REJECTED_IN_A_ROW:
            return (f"{peg}: the last {state.rejected_in_a_row} proposed sets were rejected by "
                    "the robot side (does the pool fit the backend? on replay use --pool replay)")
        learner = self.learners[peg]
        done, why = learner.stop(state.finished,
                                 target_successes=self.config.target_successes or None,
                                 budget=self.config.budget or None)
        if done:
            return f"{peg}: {why}"
        if learner.pool is not None and state.rejected and not state.unresolved \
                and _pool_left(learner.pool, [f.x for f in state.finished] + state.rejected) == 0:
            return (f"{peg}: every set of the pool was tried or rejected ({state.successes} "
                    f"successes, {len(state.rejected)} rejected)")
        return ""

    def active_peg(self) -> str | None:
        """The first peg that is not done (pegs run in the configured order)."""
        return next((peg for peg in self.config.pegs if not self.stop_reason(peg)), None)

    def all_done(self) -> bool:
        """Every peg reached a stop rule."""
        return self.active_peg() is None

    def remaining_budget(self, peg: str) -> int | None:
        """Trials the peg may still be proposed (``None``: no budget)."""
        if not self.config.budget:
            return None
        state = self.state(peg)
        return self.config.budget - len(state.finished) - len(state.unresolved)

    def blocked(self) -> bool:
        """Nothing more can be proposed in this run: every peg done, the active peg's budget
        is held by trials without an outcome, or its pool has no untried set left."""
        peg = self.active_peg()
        if peg is None:
            return True
        remaining = self.remaining_budget(peg)
        if remaining is not None and remaining <= 0:
            return True
        return self._pool_empty_at.get(peg) == self._state_key

    # --- proposals ------------------------------------------------------------------------------
    def cancelled(self, queued: Collection[PlannedTrial]) -> list[int]:
        """Queued (not yet sent) trials of pegs that are done: they are not run."""
        return [t.trial_id for t in queued if self.stop_reason(t.peg)]

    def top_up(self, idle_cells: int, queued: int, busy: Collection[int]) -> list[PlannedTrial]:
        """New trials to queue (already in ``trials.csv``), possibly none.

        :param idle_cells: cells that could take a command now.
        :param queued: trials queued and not yet sent (any peg).
        :param busy: ids of trials queued, in flight or waiting for the recorder.
        """
        peg = self.active_peg()
        if peg is None:
            return []
        state = self.state(peg)
        if self.config.batch > 0:
            outstanding = any(t.trial_id in busy for t in state.unresolved)
            want = 0 if outstanding else self.config.batch
        else:
            want = idle_cells - queued
        remaining = self.remaining_budget(peg)
        if remaining is not None:
            want = min(want, remaining)
        if want <= 0:
            return []
        return self._propose(peg, state, want)

    def _propose(self, peg: str, state: PegState, n: int) -> list[PlannedTrial]:
        import time

        started = time.perf_counter()
        pending = [t.parameters.as_tuple() for t in state.unresolved] + state.rejected
        x = self.learners[peg].propose(state.finished, n=n, pending=pending)
        if self.on_proposal is not None:
            self.on_proposal(time.perf_counter() - started)
        if len(x) == 0:
            self._pool_empty_at[peg] = self._state_key
            return []
        first = len(self.store.plan)
        try:
            trials = [PlannedTrial(first + i, peg, ImpedanceParameters.from_sequence(row))
                      for i, row in enumerate(np.asarray(x, dtype=np.float64))]
        except ImpedanceError as error:  # the learner validates; this is a second line
            raise CampaignConfigError(f"the learner proposed a set outside the limits: "
                                      f"{error}") from error
        self.store.add_trials(trials)
        return trials


def record_run(directory: Path, config: CampaignConfig, prior_on_target: str = "") -> None:
    """Append this run's stop rules and ``prior_on_target`` (:data:`RUNS_COLUMNS`) to
    ``directory/adaptive_runs.csv`` (flushed to disk).

    ``campaign.yaml`` keeps the rules the campaign was created with; a resumed run may raise
    them, and the report states both. A file of an older campaign (without the last column)
    is first rewritten with it, its runs' values left empty.
    """
    import csv
    import io
    import os
    import time

    path = Path(directory) / RUNS_FILE
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    text = path.read_text(encoding="utf-8-sig") if path.exists() else ""
    lines = text.splitlines()
    if not lines:
        writer.writerow(RUNS_COLUMNS)
    elif tuple(lines[0].split(",")) != RUNS_COLUMNS:
        _add_columns(path, lines)
    elif not text.endswith("\n"):
        buffer.write("\n")  # a torn last line (crash while writing) stays a line of its own
    writer.writerow([time.strftime("%Y-%m-%dT%H:%M:%S%z"), config.target_successes,
                     config.budget, prior_on_target])
    with open(path, "a", encoding="utf-8", newline="") as handle:
        handle.write(buffer.getvalue())
        handle.flush()
        os.fsync(handle.fileno())


def _add_columns(path: Path, lines: list[str]) -> None:
    """Rewrite an older runs file with :data:`RUNS_COLUMNS`, its rows' new columns empty."""
    import os

    missing = len(RUNS_COLUMNS) - len(lines[0].split(","))
    rows = [line + "," * max(0, missing) for line in lines[1:] if line]
    temporary = path.with_suffix(".csv.tmp")
    with open(temporary, "w", encoding="utf-8", newline="") as handle:
        handle.write("\n".join([",".join(RUNS_COLUMNS), *rows]) + "\n")
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)


def read_runs(directory: Path) -> list[dict[str, int | str]]:
    """The runs recorded by :func:`record_run`, oldest first ([] for a campaign without)."""
    import csv

    path = Path(directory) / RUNS_FILE
    if not path.is_file():
        return []
    runs: list[dict[str, int | str]] = []
    with open(path, encoding="utf-8-sig", newline="") as handle:
        for row in csv.DictReader(handle):
            try:
                runs.append({"started_at": row["started_at"],
                             "target_successes": int(row["target_successes"]),
                             "budget": int(row["budget"]),
                             "prior_on_target": row.get("prior_on_target") or ""})
            except (KeyError, TypeError, ValueError):
                continue  # a torn last line after a crash
    return runs


def _pool_left(pool: np.ndarray, used: list[tuple[float, ...]]) -> int:
    """Pool rows not used up by ``used`` (each used set takes one copy of itself)."""
    counts = collections.Counter(tuple(np.round(row, 6)) for row in pool)
    for row in used:
        key = tuple(np.round(row, 6))
        if counts.get(key, 0) > 0:
            counts[key] -= 1
    return sum(counts.values())
