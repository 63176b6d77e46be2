"""What a ``pegimp campaign`` run prints at its end, and its exit code (ROS-free).

The summary counts the outcomes (per cell when several) and the trials this run ran more than
once (with why), names results.csv, this run's bags and logs, checks that this run's bags hold
every result of this run, and reports nodes that did not stop within 2 s of SIGINT. After a stop
(Ctrl-C) the results that were in flight are in the bag but not in results.csv: that is said as
what it is (they run again on ``--resume``), not as a bag error. The exit code:
:attr:`ExitCode.INTERRUPTED` when stopped by a signal, :attr:`ExitCode.TRIALS_LEFT` when the
scheduler left trials without an outcome (with each cell's last failure: the outage's cause),
:attr:`ExitCode.FAILED` when a node failed, the bag check failed or a node stopped slowly, else
:attr:`ExitCode.OK`.
"""

from __future__ import annotations

import collections
import signal
import sys
from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from pathlib import Path
from typing import TYPE_CHECKING, Final

from pegimp_ros.campaign.bag_check import BagDifferences, campaign_bags, compare_bag, has_data
from pegimp_ros.campaign.store import (
    ATTEMPTS_FILE,
    RESULTS_FILE,
    TRIALS_FILE,
    AttemptRow,
    ResultRow,
    read_attempt_rows,
    read_plan,
    read_results,
)
from pegimp_ros.campaign.supervisor import ExitCode
from pegimp_ros.core.outcome import FINAL_OUTCOMES, Outcome
from pegimp_ros.core.text import plural

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig

#: Exit codes of a node that ended normally or because it was told to stop (SIGINT).
_STOPPED: Final = frozenset({ExitCode.OK, -signal.SIGINT, ExitCode.INTERRUPTED})
SCHEDULER_LABEL: Final = "trial_scheduler"


def print_stop_times(times: Mapping[str, float]) -> None:
    """The slowest node's time from SIGINT to its end."""
    if times:
        slowest = max(times, key=lambda label: times[label])
        print(f"nodes stopped: slowest {slowest} {times[slowest]:.2f} s after SIGINT")


def summarise(config: CampaignConfig, directory: Path, bag_dirs: list[Path],
              codes: Mapping[str, int | None], interrupted: bool,
              before: AbstractSet[int] = frozenset(),
              slow: Mapping[str, float] | None = None, robot: str = "",
              started_at: float | None = None) -> ExitCode:
    """Print what the run left (counts, files, checks) and return the command's exit code.

    ``codes`` are the nodes' exit codes by label, ``before`` the trial ids that had results
    before this run, ``slow`` the nodes that took longer than the stop goal (seconds),
    ``robot`` what played the robot (``backend sunrise at 172.31.1.147:30001``), named with
    the design in the first line.
    ``started_at`` when this run started (wall clock; with it, the re-run line).
    """
    rows = read_results(directory / RESULTS_FILE)
    _print_counts(config, directory, rows, bag_dirs, this_run_only=bool(before), robot=robot)
    if started_at is not None:
        attempts = [row for row in read_attempt_rows(directory / ATTEMPTS_FILE)
                    if row.at >= started_at]
        print(rerun_line(attempts, recorder_restarts=max(0, len(bag_dirs) - 1)))
    status = ExitCode.OK
    incomplete = sum(1 for row in rows.values() if row.wrench_samples_expected >= 0
                     and not row.samples_complete)
    if incomplete:
        print(f"warning: {incomplete} trials have incomplete wrench data (see the "
              "wrench_samples columns)", file=sys.stderr)
    if not _bag_matches_results(config, directory, rows, bag_dirs, before, interrupted):
        status = ExitCode.FAILED
    if slow:
        print("error: nodes that did not end within 2 s of SIGINT: "
              + ", ".join(f"{label} ({seconds:.1f} s)" for label, seconds in slow.items()),
              file=sys.stderr)
        status = ExitCode.FAILED
    return exit_code(directory, rows, codes, interrupted, status)


def design_text(config: CampaignConfig) -> str:
    """The design as the summary names it: ``design paper``, ``design file F.csv``."""
    if config.design == "file":
        return f"design file {config.design_file}"
    return f"design {config.design}"


def _print_counts(config: CampaignConfig, directory: Path, rows: dict[int, ResultRow],
                  bag_dirs: list[Path], this_run_only: bool, robot: str = "") -> None:
    """What ran (design, backend) with the outcome counts (per cell when several), and where
    results, bags and logs are."""
    counts = collections.Counter(row.outcome for row in rows.values())
    per_cell = collections.Counter(row.cell for row in rows.values())
    done = len(rows)
    success = counts.get(Outcome.SUCCESS.name, 0)
    what = ", ".join(part for part in (design_text(config), robot) if part)
    print(f"campaign {config.campaign_id} ({what}): {done} trials recorded"
          + (f", {success} succeeded ({100 * success / done:.2f}%)" if done else "")
          + "".join(f", {plural(counts[o.name], o.name.lower())}"
                    for o in (Outcome.PARTIAL, Outcome.FAILURE, Outcome.ABORTED, Outcome.REJECTED)
                    if counts.get(o.name)))
    if len(per_cell) > 1:
        print("per cell: " + ", ".join(f"{c}: {n}" for c, n in sorted(per_cell.items())))
    print(f"results: {directory / RESULTS_FILE}")
    if bag_dirs:
        print(f"bag:     {', '.join(str(b) for b in bag_dirs)}"
              + (" (this run)" if this_run_only else ""))
    print(f"logs:    {directory / 'logs'}")
    all_bags = campaign_bags(directory)
    print(f"all data: {directory} (results.csv"
          + (f" and {plural(len(all_bags), 'bag')}: {', '.join(b.name for b in all_bags)}"
             if all_bags else "") + f"); analyse it with `pegimp analyze {directory} --out DIR`")


_FINAL_NAMES: Final = frozenset(outcome.name for outcome in FINAL_OUTCOMES)
#: Why a trial ran again, by what its earlier attempts on the robot ended with.
_LOST_RESULT: Final = "its result did not reach the bag"
_NO_RESULT: Final = "no result in time"
_ABORTED: Final = "aborted on the robot"


def rerun_line(attempts: list[AttemptRow], recorder_restarts: int = 0) -> str:
    """``re-runs: ...``: how many trials of ``attempts`` (one run's) ran on the robot more than
    once, and why: an earlier attempt had an outcome that did not reach the bag (the recorder
    restarted without it), got no result in time, or aborted."""
    ran: dict[int, list[AttemptRow]] = collections.defaultdict(list)
    for row in attempts:
        if row.started:
            ran[row.trial_id].append(row)
    reasons: collections.Counter[str] = collections.Counter()
    for rows in ran.values():
        if len(rows) < 2:
            continue
        earlier = sorted(rows, key=lambda row: row.attempt)[:-1]
        if any(row.outcome in _FINAL_NAMES for row in earlier):
            reasons[_LOST_RESULT] += 1
        elif any(not row.result_received for row in earlier):
            reasons[_NO_RESULT] += 1
        else:
            reasons[_ABORTED] += 1
    total = sum(reasons.values())
    if not total:
        return "re-runs: 0 (every trial of this run ran once)"
    why = []
    for reason, count in reasons.most_common():
        if reason == _LOST_RESULT and recorder_restarts:
            reason += (f" (the recorder restarted {plural(recorder_restarts, 'time')} without "
                       "it)")
        why.append(f"{count}: {reason}")
    return f"re-runs: {plural(total, 'trial')} ran more than once ({'; '.join(why)})"


def _bag_matches_results(config: CampaignConfig, directory: Path, rows: dict[int, ResultRow],
                         bag_dirs: list[Path], before: AbstractSet[int],
                         interrupted: bool) -> bool:
    """Check that this run's bags hold every result of this run; False (with the differences
    on stderr) when they do not. True when no bag of this run has data. After a stop
    (``interrupted``) outcomes in the bag without a row in results.csv were in flight: said so,
    no error."""
    recorded = [b for b in bag_dirs if has_data(b)]
    if not recorded:
        return True
    differences = BagDifferences()
    try:
        differences = compare_bag(recorded, directory, set(before), config.campaign_id)
        problems = differences.problems(in_flight_expected=interrupted)
    except Exception as error:  # noqa: BLE001 - a broken bag is reported, not raised
        problems = [f"cannot read the bag: {type(error).__name__}: {error}"]
    if problems:
        print(f"error: the bag does not match results.csv: {'; '.join(problems)}",
              file=sys.stderr)
        return False
    print(f"bag check: every trial of this run is in the bag "
          f"({len(set(rows) - set(before))} results)")
    in_flight = len(differences.unrecorded)
    if interrupted and in_flight:
        print(f"stopped: {in_flight} trials whose results were in flight run again on resume"
              if in_flight > 1 else
              "stopped: 1 trial whose result was in flight runs again on resume")
    return True


def exit_code(directory: Path, rows: dict[int, ResultRow], codes: Mapping[str, int | None],
              interrupted: bool, status: ExitCode) -> ExitCode:
    """INTERRUPTED, TRIALS_LEFT, FAILED (a node failed) in that order; else ``status``."""
    scheduler_code = codes.get(SCHEDULER_LABEL)
    if interrupted:
        print("interrupted: continue with --resume")
        return ExitCode.INTERRUPTED
    if scheduler_code == ExitCode.TRIALS_LEFT:
        left = sum(1 for trial in read_plan(directory / TRIALS_FILE)
                   if trial.trial_id not in rows)
        for cell, detail in last_failures(directory).items():
            print(f"cell {cell}, last failed attempt: {detail}", file=sys.stderr)
        print(f"error: {left} trials not run; continue with --resume", file=sys.stderr)
        return ExitCode.TRIALS_LEFT
    if scheduler_code not in (ExitCode.OK, None):
        print(f"trial_scheduler exited with code {scheduler_code}; see "
              f"{directory / 'logs' / 'trial_scheduler.log'}", file=sys.stderr)
        return ExitCode.FAILED
    failed = {label: code for label, code in codes.items()
              if code is not None and code not in _STOPPED}
    if failed:
        print(f"error: processes ended with codes {failed}", file=sys.stderr)
        return ExitCode.FAILED
    return status


def last_failures(directory: Path) -> dict[str, str]:
    """Why each cell's last attempt failed (its detail, e.g. ``robot unreachable: ...``,
    ``robot halted: ...``), for the cells whose last attempt in attempts.csv was ABORTED."""
    last = {row.cell: row for row in read_attempt_rows(directory / ATTEMPTS_FILE)}
    return {cell: row.detail for cell, row in sorted(last.items())
            if row.outcome == Outcome.ABORTED.name}
