"""The campaign state machine: one trial in flight per cell, retries, exactly-once results.

ROS-free: the ``trial_scheduler`` node feeds it results and clock ticks and sends the commands
it returns. Every trial with an outcome is written to the :class:`CampaignStore` before it
counts; every attempt goes to the attempts log.

An ABORTED attempt is not an outcome: the trial is tried again, and after ``max_retries + 1``
aborts that reached the robot it is set aside for this run (a resumed run tries it again). A
cell whose attempts fail in a row (unreachable robot, aborts, busy) gets no command until its
back-off passes (1 s, doubling up to :data:`MAX_CELL_BACKOFF_S`). With ``max_outage_s``, the run
ends once every cell has failed without a break for that long.

With ``confirm_recording``, an outcome is written only once the recorder confirms that the
result is in the bag (:meth:`CampaignRun.on_recorded`). A late confirmation is waited for: a
trial runs again only when its result is not in the bag and will not be. After
``confirm_timeout_s`` without a confirmation that is so when

- the recorder that was running when the result came in is gone and another records now (it
  restarted before it flushed the result; the node reports the recorders it sees with
  :meth:`CampaignRun.set_recorders`), unless the result is in one of this run's finished bags
  (the old recorder flushed it, and its confirmation was lost with it: the outcome counts);
- the recorder has confirmed a result of the same cell that came in later: a reliable reader
  gets one writer's samples in order, so it never got this one;
- the running recorder has flushed :data:`CONFIRM_GIVE_UP_FLUSHES` times since without it
  (the node reports each flush with :meth:`CampaignRun.on_recorder_flushed`), e.g. the
  bridge ended before the recorder had it. A stalled recorder flushes nothing and is waited for.
"""

from __future__ import annotations

import collections
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Final

from pegimp_ros.campaign.notices import Notice, NoticeKind
from pegimp_ros.campaign.store import AttemptRow, CampaignStore, PlannedTrial, ResultRow
from pegimp_ros.core.outcome import FINAL_OUTCOMES, Outcome

if TYPE_CHECKING:
    from pegimp_ros.campaign.plan import GrowingPlan

#: Outcomes that end a trial at the first attempt.
#: Wait before a cell that answered "busy" (REJECTED) gets its next command.
BUSY_BACKOFF_S: Final = 0.5
#: First wait after an aborted attempt on a cell; doubles with every failure in a row.
CELL_BACKOFF_S: Final = 1.0
MAX_CELL_BACKOFF_S: Final = 30.0
#: A running recorder that flushed this often since a result came in without confirming it
#: never got it (about a minute at its default flush period): the last result of a cell whose
#: bridge ended before the recorder had it, where no later result can show that.
CONFIRM_GIVE_UP_FLUSHES: Final = 60
#: Why a held result will not be confirmed, as the operator's notice says.
RESTARTED_REASON: Final = "the recorder restarted before it wrote it to its bag"
SKIPPED_REASON: Final = "the recorder never got it: it has later results of the same cell"


class RunEnd(enum.Enum):
    """How a finished run ended."""

    #: Every planned trial has its outcome (adaptive: every peg reached a stop rule).
    COMPLETE = "complete"
    #: This run recorded as many trials as its limit allows.
    AT_LIMIT = "at_limit"
    #: Trials were left without an outcome (they kept aborting, or every cell was out).
    STOPPED = "stopped"


@dataclass
class _Held:
    """An outcome waiting for the recorder's confirmation."""

    report: AttemptResult
    cell: str
    since: float
    #: The recorders running when it came in (None: none seen yet; the next ones seen).
    recorders: frozenset[bytes] | None
    #: Its place among the cell's results, in the order they came in.
    seq: int
    #: Recorder flushes seen when it came in.
    flushes: int
    slow_notice: bool = False


@dataclass(frozen=True)
class Dispatch:
    """A command to send: this trial, this attempt, to this cell."""

    cell: str
    trial: PlannedTrial
    attempt: int
    timeout_s: float


@dataclass(frozen=True)
class AttemptResult:
    """What a bridge reported for one attempt (decoupled from the message type)."""

    trial_id: int
    attempt: int
    outcome: Outcome
    detail: str = ""
    duration_s: float = math.nan
    insertion_depth_m: float = math.nan
    final_z_m: float = math.nan
    backend: str = ""
    #: False when the attempt never reached the robot (it does not use up the trial's retries).
    started: bool = True
    #: REJECTED because the command can never run: recorded as the trial's outcome.
    invalid: bool = False
    wrench_samples: int = -1
    wrench_samples_expected: int = -1
    #: False when no result came from the cell (the scheduler's timeout ended the attempt).
    received: bool = True


@dataclass
class _InFlight:
    trial: PlannedTrial
    attempt: int
    sent_at: float


@dataclass
class CellHealth:
    """Failures in a row of one cell and when it may get its next command."""

    failures: int = 0
    failing_since: float = 0.0
    not_before: float = 0.0
    reason: str = ""


@dataclass(frozen=True)
class WaitingCell:
    """A cell that gets no command now: why, and in how many seconds it is tried again."""

    cell: str
    reason: str
    retry_in_s: float


@dataclass
class CampaignProgress:
    """How far the campaign is, for ``campaign_status`` and the log.

    Trial counts cover every run of the campaign unless their name says ``this_run``; the
    aborted count is of attempts (an aborted trial runs again, so one trial can add several).
    """

    #: Trials the campaign will have: its plan (adaptive design: its budget over all pegs).
    trials_total: int
    #: Trials with a recorded outcome.
    trials_done: int = 0
    #: Trials with a recorded outcome, by outcome name (never ABORTED: an abort is no outcome).
    by_outcome: dict[str, int] = field(default_factory=lambda: {o.name: 0 for o in Outcome})
    #: Trials this run recorded an outcome for.
    trials_done_this_run: int = 0
    #: Seconds since this run started (see :meth:`CampaignRun.update_elapsed`).
    elapsed_s: float = 0.0
    #: Attempts that ended ABORTED in this run.
    aborted_attempts: int = 0
    #: Trials without an outcome that this run left: those set aside because they kept
    #: aborting; once the run stopped short (:meth:`CampaignRun.end`), every one of the plan.
    trials_not_run: int = 0

    @property
    def success_rate(self) -> float:
        """Successes over trials done (0 when none is done)."""
        return self.by_outcome[Outcome.SUCCESS.name] / self.trials_done if self.trials_done else 0.0

    @property
    def eta_s(self) -> float:
        """Seconds until the remaining trials are done at this run's pace (-1: unknown)."""
        if self.trials_done_this_run == 0 or self.elapsed_s <= 0:
            return -1.0
        return ((self.trials_total - self.trials_done) * self.elapsed_s
                / self.trials_done_this_run)

    def line(self) -> str:
        eta = "?" if self.eta_s < 0 else f"{self.eta_s:.0f} s"
        return (f"{self.trials_done}/{self.trials_total} trials, "
                f"{self.by_outcome['SUCCESS']} succeeded "
                f"({100 * self.success_rate:.2f}%), {self.by_outcome['PARTIAL']} partial, "
                f"{self.aborted_attempts} aborted attempts"
                + (f", {self.trials_not_run} set aside" if self.trials_not_run else "")
                + f", ETA {eta}")


class CampaignRun:
    """Decides what each cell runs next and records outcomes exactly once."""

    def __init__(self, store: CampaignStore, cells: tuple[str, ...], trial_timeout_s: float,
                 max_retries: int, limit: int = 0, clock: Callable[[], float] = time.monotonic,
                 max_outage_s: float = 0.0,
                 wall_clock: Callable[[], float] = time.time, confirm_recording: bool = False,
                 confirm_timeout_s: float = 10.0,
                 planner: GrowingPlan | None = None) -> None:
        self.store = store
        self.cells = cells
        self.trial_timeout_s = trial_timeout_s
        self.max_retries = max_retries
        self.limit = limit
        self.max_outage_s = max_outage_s
        self._clock = clock
        self._wall_clock = wall_clock
        self._started = clock()
        self._pending: collections.deque[PlannedTrial] = collections.deque(
            trial for trial in store.plan if trial.trial_id not in store.finished)
        self._by_id = {trial.trial_id: trial for trial in store.plan}
        self._attempts: dict[int, int] = collections.defaultdict(int, store.last_attempt)
        self._aborts: dict[int, int] = collections.defaultdict(int)
        self._set_aside: dict[int, PlannedTrial] = {}
        self._in_flight: dict[str, _InFlight] = {}
        self._health: dict[str, CellHealth] = {cell: CellHealth() for cell in cells}
        self._outage_stop = False
        self.confirm_recording = confirm_recording
        self.confirm_timeout_s = confirm_timeout_s
        #: Outcomes waiting for the recorder, by (trial id, attempt).
        self._held: dict[tuple[int, int], _Held] = {}
        self._confirmed_early: set[tuple[int, int]] = set()
        self._recorders: frozenset[bytes] = frozenset()
        #: Per cell: results that came in (held or confirmed early), and the place of the
        #: latest of them the recorder confirmed.
        self._cell_results: dict[str, int] = collections.defaultdict(int)
        self._cell_confirmed: dict[str, int] = {}
        self._flushes = 0
        #: Outcome names per trial id in this run's finished bags, read when a recorder
        #: restart leaves results unconfirmed (keyed by the bags read); the bags finished
        #: before this run are not this run's.
        self._bag_outcomes: tuple[tuple[Path, ...], dict[int, set[str]]] | None = None
        self._earlier_bags = frozenset(self._finished_bags())
        #: Events for the operator (back-off, recovery); the node logs and clears them.
        self.notices: list[Notice] = []
        #: Adaptive design: proposes trials while the run goes (the plan grows).
        self.planner = planner
        self.progress = CampaignProgress(trials_total=self._total())
        for row in store.finished.values():
            self._count(row.outcome)

    def _total(self) -> int:
        """Trials the campaign will have: the plan, or an adaptive campaign's budget."""
        if self.planner is not None and self.planner.config.budget:
            rejected = sum(1 for r in self.store.finished.values()
                           if r.outcome == Outcome.REJECTED.name)
            return max(len(self.store.plan),
                       self.planner.config.budget * len(self.planner.config.pegs) + rejected)
        return len(self.store.plan)

    # --- queries --------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """True when no more commands will be sent and none is in flight."""
        if self._in_flight or self._held:
            return False
        if self._limit_reached() or self._outage_stop:
            return True
        return not self._pending and (self.planner is None or self.planner.blocked())

    @property
    def complete(self) -> bool:
        """True when every planned trial has a recorded outcome (adaptive: every peg reached
        a stop rule)."""
        if self.planner is not None:
            return self.planner.all_done()
        return len(self.store.finished) == len(self.store.plan)

    @property
    def stopped_by_outage(self) -> bool:
        """True when the run ended because every cell was out longer than ``max_outage_s``."""
        return self._outage_stop

    def not_run(self) -> list[int]:
        """Trial ids of the plan without an outcome (after :attr:`finished`: left for later)."""
        return [t.trial_id for t in self.store.plan if t.trial_id not in self.store.finished]

    def end(self) -> RunEnd:
        """How the run ended (call once :attr:`finished`); a stopped run counts every trial of
        the plan without an outcome in ``progress.trials_not_run``."""
        if self.complete:
            return RunEnd.COMPLETE
        if self.limit and not self._outage_stop \
                and self.progress.trials_done_this_run >= self.limit:
            return RunEnd.AT_LIMIT
        self.progress.trials_not_run = len(self.not_run())
        return RunEnd.STOPPED

    def waiting(self) -> list[WaitingCell]:
        """Cells in back-off right now."""
        now = self._clock()
        return [WaitingCell(cell, health.reason, health.not_before - now)
                for cell, health in self._health.items()
                if health.failures and health.not_before > now]

    def planned(self, trial_id: int) -> PlannedTrial | None:
        """The planned trial with this id (None: not of this campaign's plan)."""
        return self._by_id.get(trial_id)

    def is_late_duplicate(self, cell: str, trial_id: int, attempt: int) -> bool:
        """A result of a trial that has its outcome already, other than the attempt ``cell``
        runs now (e.g. kept by a bridge across a network cut and delivered again)."""
        flight = self._in_flight.get(cell)
        current = (flight is not None and flight.trial.trial_id == trial_id
                   and flight.attempt == attempt)
        return trial_id in self.store.finished and not current

    def _limit_reached(self) -> bool:
        held = len({trial_id for trial_id, _ in self._held})
        return (self.limit > 0
                and self.progress.trials_done_this_run + len(self._in_flight) + held >= self.limit)

    # --- transitions ----------------------------------------------------------------------------
    def next_dispatches_for(self, ready_cells: tuple[str, ...] | None = None) -> list[Dispatch]:
        """Commands to send now: one for every idle (and ready) cell while trials remain."""
        now = self._clock()
        self._check_outage(now)
        dispatches: list[Dispatch] = []
        if self._outage_stop:
            return dispatches
        cells = self.cells if ready_cells is None else ready_cells
        if self.planner is not None and not self._limit_reached():
            self._top_up(sum(1 for c in cells if c not in self._in_flight
                             and self._health[c].not_before <= now))
        for cell in cells:
            if cell in self._in_flight or self._health[cell].not_before > now:
                continue
            if not self._pending or self._limit_reached():
                break
            trial = self._pending.popleft()
            self._attempts[trial.trial_id] += 1
            attempt = self._attempts[trial.trial_id]
            self._in_flight[cell] = _InFlight(trial, attempt, now)
            dispatches.append(Dispatch(cell, trial, attempt, self.trial_timeout_s))
        return dispatches

    def _top_up(self, idle_cells: int) -> None:
        """Adaptive design: drop queued trials of pegs that are done, queue new proposals."""
        assert self.planner is not None
        cancelled = set(self.planner.cancelled(self._pending))
        if cancelled:
            self._pending = collections.deque(t for t in self._pending
                                              if t.trial_id not in cancelled)
        if self._held:
            # Outcomes waiting for the recorder are finished trials the learner has not seen
            # yet: propose once they are recorded (the same proposal a resumed run makes).
            return
        busy = ({t.trial_id for t in self._pending}
                | {f.trial.trial_id for f in self._in_flight.values()}
                | {trial_id for trial_id, _ in self._held})
        for trial in self.planner.top_up(idle_cells, len(self._pending), busy):
            self._by_id[trial.trial_id] = trial
            self._pending.append(trial)
        self.progress.trials_total = self._total()

    def on_result(self, cell: str, report: AttemptResult) -> ResultRow | None:
        """Take a bridge's report; returns the row written when the trial got its outcome."""
        flight = self._in_flight.get(cell)
        current = (flight is not None and flight.trial.trial_id == report.trial_id
                   and flight.attempt == report.attempt)
        if current:
            del self._in_flight[cell]
        trial = self._by_id.get(report.trial_id)
        if trial is None:
            return None  # not ours
        self._log_attempt(trial, report, cell)
        if report.outcome in FINAL_OUTCOMES or (report.outcome is Outcome.REJECTED
                                                and report.invalid):
            if current or report.outcome in FINAL_OUTCOMES:
                self._cell_ok(cell)
            if report.trial_id in self.store.finished:
                return None  # a late duplicate of a recorded trial
            self._forget_pending(report.trial_id)
            self._set_aside.pop(report.trial_id, None)
            key = (report.trial_id, report.attempt)
            if self.confirm_recording:
                self._cell_results[cell] += 1
                seq = self._cell_results[cell]
                if key not in self._confirmed_early:
                    self._held[key] = _Held(report, cell, self._clock(),
                                            self._recorders or None, seq, self._flushes)
                    return None
                self._cell_confirmed[cell] = max(self._cell_confirmed.get(cell, 0), seq)
            self._confirmed_early.discard(key)
            return self._record(trial, report.outcome.name, report, cell)
        if not current:
            return None  # a late ABORTED/REJECTED of an attempt already dealt with
        if report.outcome is Outcome.ABORTED:
            self.progress.aborted_attempts += 1
        self._cell_failed(cell, report)
        held = any(key[0] == report.trial_id for key in self._held)
        if report.trial_id not in self.store.finished and not held:
            self._retry_or_set_aside(trial, report)
        return None

    def on_recorded(self, trial_id: int, attempt: int) -> ResultRow | None:
        """The recorder has this attempt's result on disk: record the held outcome."""
        key = (trial_id, attempt)
        held = self._held.pop(key, None)
        if held is None:
            if trial_id in self._by_id and trial_id not in self.store.finished:
                self._confirmed_early.add(key)  # the result itself is still on its way
            return None
        self._cell_confirmed[held.cell] = max(self._cell_confirmed.get(held.cell, 0), held.seq)
        for other in [k for k in self._held if k[0] == trial_id]:
            del self._held[other]
        if trial_id in self.store.finished:
            return None
        self._forget_pending(trial_id)
        return self._record(self._by_id[trial_id], held.report.outcome.name, held.report,
                            held.cell)

    def set_recorders(self, recorders: frozenset[bytes]) -> None:
        """The recorders running now (their confirmation publishers' ids)."""
        self._recorders = recorders
        if recorders:
            for held in self._held.values():
                if held.recorders is None:
                    held.recorders = recorders

    def on_recorder_flushed(self) -> None:
        """The running recorder has flushed its bag (it said so in its status)."""
        self._flushes += 1

    def awaiting(self) -> int:
        """Results this run still waits for: attempts in flight and outcomes held for the
        recorder's confirmation."""
        return len(self._in_flight) + len(self._held)

    def _lost_reason(self, held: _Held) -> str:
        """Why ``held`` will never be confirmed ('' while it still may be)."""
        then = held.recorders
        if then is not None and self._recorders and not then & self._recorders:
            return RESTARTED_REASON
        if self._cell_confirmed.get(held.cell, 0) > held.seq:
            # A recorder that started since (a dead one stays in the graph for a while) has
            # later results: the one that got this one may have flushed it before it died.
            restarted = then is not None and bool(self._recorders - then)
            return RESTARTED_REASON if restarted else SKIPPED_REASON
        if self._flushes - held.flushes >= CONFIRM_GIVE_UP_FLUSHES:
            return (f"the running recorder flushed its bag {self._flushes - held.flushes} "
                    "times without it")
        return ""

    def _release_unconfirmed(self, now: float) -> list[ResultRow]:
        rows: list[ResultRow] = []
        for key, held in list(self._held.items()):
            waited = now - held.since
            if waited <= self.confirm_timeout_s or key not in self._held:
                continue
            trial_id = key[0]
            reason = self._lost_reason(held)
            if not reason:
                if not held.slow_notice:
                    held.slow_notice = True
                    self.notices.append(Notice(
                        NoticeKind.CONFIRM_SLOW, trial_id=trial_id,
                        outcome=held.report.outcome.name, waited_s=waited))
                continue
            del self._held[key]
            if trial_id in self.store.finished or any(k[0] == trial_id for k in self._held):
                continue
            if reason == RESTARTED_REASON and held.report.outcome.name in \
                    self._outcomes_in_finished_bags().get(trial_id, set()):
                # The old recorder flushed it; only its confirmation was lost with it.
                self.notices.append(Notice(NoticeKind.CONFIRM_FOUND, trial_id=trial_id,
                                           outcome=held.report.outcome.name,
                                           waited_s=waited))
                for other in [k for k in self._held if k[0] == trial_id]:
                    del self._held[other]
                self._forget_pending(trial_id)
                rows.append(self._record(self._by_id[trial_id], held.report.outcome.name,
                                         held.report, held.cell))
                continue
            self.notices.append(Notice(NoticeKind.CONFIRM_LOST, trial_id=trial_id,
                                       outcome=held.report.outcome.name, waited_s=waited,
                                       reason=reason))
            self._pending.appendleft(self._by_id[trial_id])
        return rows

    def _finished_bags(self) -> list[Path]:
        """The campaign's bags with their metadata: closed, or recovered after their recorder
        died."""
        from pegimp_ros.bag.reader import has_metadata
        from pegimp_ros.campaign.bag_check import campaign_bags

        return [bag for bag in campaign_bags(self.store.directory) if has_metadata(bag)]

    def _outcomes_in_finished_bags(self) -> dict[int, set[str]]:
        """Outcome names per trial of this campaign in this run's finished bags; {} when one
        cannot be read."""
        from pegimp_ros.campaign.bag_check import bag_results
        from pegimp_ros.records import RecordsError

        bags = tuple(b for b in self._finished_bags() if b not in self._earlier_bags)
        if self._bag_outcomes is None or self._bag_outcomes[0] != bags:
            try:
                found = bag_results(list(bags), self.store.config.campaign_id)
            except RecordsError:
                found = {}
            self._bag_outcomes = (bags, dict(found))
        return self._bag_outcomes[1]

    def in_flight(self, cell: str) -> bool:
        """Whether ``cell`` runs an attempt now."""
        return cell in self._in_flight

    def abandon(self, cell: str, detail: str) -> None:
        """The attempt in flight on ``cell`` will get no result (its bridge was replaced):
        abort it now instead of waiting for its timeout."""
        flight = self._in_flight.get(cell)
        if flight is not None:
            self.on_result(cell, AttemptResult(flight.trial.trial_id, flight.attempt,
                                               Outcome.ABORTED, detail=detail))

    def stop(self, detail: str) -> None:
        """The run stops: every attempt still in flight goes to the attempts log as one that
        got no result (so that the log has every command sent)."""
        for cell, flight in list(self._in_flight.items()):
            self.on_result(cell, AttemptResult(flight.trial.trial_id, flight.attempt,
                                               Outcome.ABORTED, detail=detail, started=False,
                                               received=False))

    def on_tick(self) -> list[ResultRow]:
        """Handle attempts whose result did not come in time (the command or result was lost)
        and held outcomes that will not be confirmed; returns the rows written (a held outcome
        found in a finished bag)."""
        now = self._clock()
        for cell, flight in list(self._in_flight.items()):
            if now - flight.sent_at > flight_timeout(self.trial_timeout_s):
                report = AttemptResult(
                    flight.trial.trial_id, flight.attempt, Outcome.ABORTED,
                    detail=f"no result within {flight_timeout(self.trial_timeout_s):.1f} s "
                           f"from cell {cell or '/'}", received=False)
                self.on_result(cell, report)
        rows = self._release_unconfirmed(now)
        self._check_outage(now)
        return rows

    def _retry_or_set_aside(self, trial: PlannedTrial, report: AttemptResult) -> None:
        if report.outcome is Outcome.ABORTED and report.started:
            self._aborts[trial.trial_id] += 1
        if self._aborts[trial.trial_id] > self.max_retries:
            self._set_aside[trial.trial_id] = trial
            self.progress.trials_not_run = len(self._set_aside)
            self.notices.append(Notice(NoticeKind.TRIAL_SET_ASIDE, trial_id=trial.trial_id,
                                       failures=self._aborts[trial.trial_id],
                                       reason=report.detail))
            return
        self._pending.appendleft(trial)

    def _cell_failed(self, cell: str, report: AttemptResult) -> None:
        health = self._health[cell]
        now = self._clock()
        if health.failures == 0:
            health.failing_since = now
        health.failures += 1
        if report.outcome is Outcome.REJECTED and health.failures == 1:
            wait = BUSY_BACKOFF_S
        else:
            wait = min(CELL_BACKOFF_S * 2.0 ** (health.failures - 1), MAX_CELL_BACKOFF_S)
        health.not_before = now + wait
        health.reason = f"{report.outcome.name.lower()}: {report.detail}"
        if health.failures >= 2:
            self.notices.append(Notice(NoticeKind.CELL_FAILING, cell=cell,
                                       failures=health.failures, reason=health.reason,
                                       retry_in_s=wait, retry_at=self._wall_clock() + wait))

    def _cell_ok(self, cell: str) -> None:
        health = self._health[cell]
        if health.failures >= 2:
            self.notices.append(Notice(NoticeKind.CELL_BACK, cell=cell, failures=health.failures,
                                       waited_s=self._clock() - health.failing_since))
        self._health[cell] = CellHealth()

    def _check_outage(self, now: float) -> None:
        if self.max_outage_s <= 0 or self._outage_stop or not (self._pending or self._set_aside):
            return
        if all(h.failures and now - h.failing_since > self.max_outage_s
               for h in self._health.values()):
            self._outage_stop = True
            self.notices.append(Notice(NoticeKind.OUTAGE_STOP,
                                       outage_limit_s=self.max_outage_s))

    def _forget_pending(self, trial_id: int) -> None:
        for index, trial in enumerate(self._pending):
            if trial.trial_id == trial_id:
                del self._pending[index]
                return

    def _log_attempt(self, trial: PlannedTrial, report: AttemptResult, cell: str) -> None:
        self.store.log_attempt(AttemptRow(trial.trial_id, report.attempt, cell or "/",
                                          report.outcome.name, report.started, report.detail,
                                          self._wall_clock(), report.received))

    def _record(self, trial: PlannedTrial, outcome: str, report: AttemptResult,
                cell: str) -> ResultRow:
        row = ResultRow(
            trial_id=trial.trial_id, peg=trial.peg, parameters=trial.parameters,
            outcome=outcome, attempts=max(report.attempt, 1),
            duration_s=report.duration_s, insertion_depth_m=report.insertion_depth_m,
            final_z_m=report.final_z_m, backend=report.backend, cell=cell or "/",
            detail=report.detail, finished_at=self._wall_clock(),
            wrench_samples=report.wrench_samples,
            wrench_samples_expected=report.wrench_samples_expected)
        self.store.append(row)
        self._count(outcome)
        self.progress.trials_done_this_run += 1
        return row

    def _count(self, outcome: str) -> None:
        self.progress.trials_done += 1
        self.progress.by_outcome[outcome] = self.progress.by_outcome.get(outcome, 0) + 1

    def update_elapsed(self) -> CampaignProgress:
        self.progress.elapsed_s = self._clock() - self._started
        return self.progress


def flight_timeout(trial_timeout_s: float) -> float:
    """How long the scheduler waits for a result: the trial's limit plus transport slack."""
    return trial_timeout_s + 5.0
