"""The campaign directory: ``campaign.yaml``, ``trials.csv`` (the plan), ``results.csv``,
``attempts.csv``.

``results.csv`` gets one row per trial with an outcome (SUCCESS, PARTIAL, FAILURE, or REJECTED
when the robot side refused the set as invalid), appended, flushed and fsync'ed per trial, so a
crash loses at most the trial in flight. ``attempts.csv`` logs every attempt (aborted ones
included: they are not outcomes). Re-opening a directory resumes it: finished trial ids are read
back, a torn last line is dropped, a duplicated row counts once with its last row (with a
warning), and a directory written by another configuration is refused instead of overwritten.
The file names, the results.csv schema (:class:`ResultRow`) and its reader are
:mod:`pegimp_ros.records`'; this module writes the directory.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Final, TextIO

import numpy as np
import yaml

from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError, check_output_dir
from pegimp_ros.core.files import write_atomically
from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceParameters
from pegimp_ros.records.campaign_dir import (
    ATTEMPTS_FILE,
    CAMPAIGN_FILE,
    RECORDED_OUTCOMES,
    RESULT_COLUMNS,
    RESULTS_FILE,
    TRIALS_FILE,
    ResultRow,
    read_complete_lines,
    read_results,
)
from pegimp_ros.records.errors import RecordsError

PLAN_COLUMNS: Final = ("trial_id", "peg", *PARAMETER_NAMES)
ATTEMPT_COLUMNS: Final = ("trial_id", "attempt", "cell", "outcome", "started", "detail", "at",
                          "result_received")
#: How the scheduler's detail of an attempt that got no result began, in attempts.csv files
#: written before they had the result_received column.
_NO_RESULT_DETAIL: Final = "no result within"
FORMAT_VERSION: Final = 1


@dataclass(frozen=True)
class PlannedTrial:
    """One trial of the plan: its id, peg and parameter set."""

    trial_id: int
    peg: str
    parameters: ImpedanceParameters


@dataclass(frozen=True)
class AttemptRow:
    """One attempt of a trial as written to attempts.csv (every outcome, aborted included)."""

    trial_id: int
    attempt: int
    cell: str
    outcome: str
    started: bool
    detail: str
    at: float
    #: False when no result came from the cell (the attempt timed out in the scheduler).
    result_received: bool = True

    def as_csv_row(self) -> list[str]:
        return [str(self.trial_id), str(self.attempt), self.cell, self.outcome,
                "1" if self.started else "0", self.detail, f"{self.at:.3f}",
                "1" if self.result_received else "0"]


def plan_digest(plan: Iterable[PlannedTrial]) -> str:
    """sha256 over the plan, to tell whether a directory's plan is the one configured."""
    digest = hashlib.sha256()
    for trial in plan:
        digest.update(f"{trial.trial_id},{trial.peg},".encode())
        digest.update(np.asarray(trial.parameters.as_tuple(), dtype="<f8").tobytes())
    return digest.hexdigest()


def _fsync_append(handle: TextIO, text: str) -> None:
    handle.write(text)
    handle.flush()
    os.fsync(handle.fileno())


class CampaignStore:
    """Owns one campaign directory. Use :meth:`open`; close with :meth:`close` or ``with``."""

    _handle: TextIO | None = None
    _attempts_handle: TextIO | None = None

    def __init__(self, directory: Path, config: CampaignConfig, plan: list[PlannedTrial],
                 finished: dict[int, ResultRow]) -> None:
        self.directory = directory
        self.config = config
        self.plan = plan
        self.finished = finished
        #: Highest attempt number logged per trial id (attempt numbers go on across runs).
        self.last_attempt = read_attempts(directory / ATTEMPTS_FILE, repair=True)
        # Both files stay open for appends until close().
        self._handle = open(directory / RESULTS_FILE, "a", encoding="utf-8",  # noqa: SIM115
                            newline="")
        if self._handle.tell() == 0:
            _fsync_append(self._handle, ",".join(RESULT_COLUMNS) + "\n")
        #: Columns of attempts.csv as its header has them (older files lack result_received).
        self._attempt_columns = _header(directory / ATTEMPTS_FILE) or ATTEMPT_COLUMNS
        self._attempts_handle = open(directory / ATTEMPTS_FILE, "a",  # noqa: SIM115
                                     encoding="utf-8", newline="")
        if self._attempts_handle.tell() == 0:
            _fsync_append(self._attempts_handle, ",".join(ATTEMPT_COLUMNS) + "\n")

    # --- opening --------------------------------------------------------------------------------
    @classmethod
    def open(cls, config: CampaignConfig, make_plan: Callable[[], list[PlannedTrial]],
             resume: bool = True) -> CampaignStore:
        """Open (resume) or create the campaign directory of ``config``.

        ``make_plan()`` is called only for a new campaign; a resumed one reads its plan back.

        :raises CampaignConfigError: directory of another config, or existing without ``resume``.
        """
        directory = check_output_dir(config.output_dir)
        campaign_file = directory / CAMPAIGN_FILE
        if campaign_file.exists():
            if not resume:
                raise CampaignConfigError(
                    f"{directory} already holds a campaign; resume it or choose another "
                    "output directory")
            stored = _read_campaign_file(campaign_file)
            _check_same_campaign(stored, config, directory)
            plan = read_plan(directory / TRIALS_FILE, repair=config.design == "adaptive")
            # An adaptive campaign's plan grows as sets are proposed: no digest to compare.
            if config.design != "adaptive" and plan_digest(plan) != stored.get("plan_sha256"):
                raise CampaignConfigError(
                    f"{directory / TRIALS_FILE} does not match {CAMPAIGN_FILE} (edited by hand?)")
            try:
                finished = read_results(directory / RESULTS_FILE, repair=True)
            except RecordsError as error:
                raise CampaignConfigError(str(error)) from error
        else:
            if (directory / RESULTS_FILE).exists():
                raise CampaignConfigError(
                    f"{directory / RESULTS_FILE} exists without {CAMPAIGN_FILE}: it belongs to "
                    "another campaign; refusing to overwrite it")
            plan = make_plan()
            _write_plan(directory / TRIALS_FILE, plan)
            document = {"format_version": FORMAT_VERSION, "config": config.to_dict(),
                        "trials_total": len(plan), "plan_sha256": plan_digest(plan),
                        "created_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
            write_atomically(campaign_file, yaml.safe_dump(document, sort_keys=False))
            finished = {}
        return cls(directory, config, plan, finished)

    # --- writing --------------------------------------------------------------------------------
    def append(self, row: ResultRow) -> None:
        """Record a finished trial (once); flushed to disk before returning."""
        if self._handle is None:
            raise ValueError("campaign store is closed")
        if row.trial_id in self.finished:
            raise ValueError(f"trial {row.trial_id} is already recorded")
        if row.outcome not in RECORDED_OUTCOMES:
            raise ValueError(f"trial {row.trial_id}: {row.outcome} is not a trial outcome")
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(row.as_csv_row())
        _fsync_append(self._handle, buffer.getvalue())
        self.finished[row.trial_id] = row

    def add_trials(self, trials: Iterable[PlannedTrial]) -> None:
        """Append proposed trials to the plan and ``trials.csv`` (flushed before returning).

        For designs whose plan grows while they run (adaptive): a trial is in ``trials.csv``
        before its command is sent, so a resumed run finds it and runs it first.
        """
        new = list(trials)
        for offset, trial in enumerate(new):
            if trial.trial_id != len(self.plan) + offset:
                raise ValueError(f"trial id {trial.trial_id} does not continue the plan "
                                 f"({len(self.plan) + offset} expected)")
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        for trial in new:
            writer.writerow([trial.trial_id, trial.peg,
                             *(repr(v) for v in trial.parameters.as_tuple())])
        with open(self.directory / TRIALS_FILE, "a", encoding="utf-8", newline="") as handle:
            _fsync_append(handle, buffer.getvalue())
        self.plan.extend(new)

    def log_attempt(self, row: AttemptRow) -> None:
        """Append one attempt to attempts.csv (flushed to disk before returning)."""
        if self._attempts_handle is None:
            raise ValueError("campaign store is closed")
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(
            row.as_csv_row()[:len(self._attempt_columns)])
        _fsync_append(self._attempts_handle, buffer.getvalue())
        self.last_attempt[row.trial_id] = max(row.attempt, self.last_attempt.get(row.trial_id, 0))

    def close(self) -> None:
        """Close the results and attempts files; safe to call twice."""
        for name in ("_handle", "_attempts_handle"):
            handle = getattr(self, name)
            setattr(self, name, None)
            if handle is not None:
                handle.close()

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _read_campaign_file(path: Path) -> dict:
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise CampaignConfigError(f"cannot read {path}: {error}") from error
    if not isinstance(document, dict) or "config" not in document:
        raise CampaignConfigError(f"{path} is not a pegimp campaign file")
    return document


def _check_same_campaign(stored: dict, config: CampaignConfig, directory: Path) -> None:
    try:
        previous = CampaignConfig.from_dict(stored["config"]).identity()
    except (TypeError, CampaignConfigError) as error:
        raise CampaignConfigError(f"{directory / CAMPAIGN_FILE}: {error}") from error
    current = config.identity()
    differences = [f"{key}: {previous.get(key)!r} there, {current.get(key)!r} now"
                   for key in sorted(set(previous) | set(current))
                   if previous.get(key) != current.get(key)]
    if differences:
        raise CampaignConfigError(
            f"{directory} belongs to another campaign configuration ({'; '.join(differences)}); "
            "refusing to mix results — choose another output directory")


def _write_plan(path: Path, plan: list[PlannedTrial]) -> None:
    temporary = path.with_suffix(".csv.tmp")
    with open(temporary, "w", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(PLAN_COLUMNS)
        for trial in plan:
            writer.writerow([trial.trial_id, trial.peg,
                             *(repr(v) for v in trial.parameters.as_tuple())])
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)


def read_plan(path: Path, repair: bool = False) -> list[PlannedTrial]:
    """Read ``trials.csv`` back (every set validated again).

    With ``repair`` (a plan that grows while the campaign runs) a torn last line is cut off.
    """
    try:
        reader = csv.DictReader(io.StringIO(read_complete_lines(path, repair)))
        plan = [PlannedTrial(int(row["trial_id"]), row["peg"],
                             ImpedanceParameters.from_mapping(row)) for row in reader]
    except (OSError, KeyError, ValueError) as error:
        raise CampaignConfigError(f"cannot read the plan {path}: {error}") from error
    for index, trial in enumerate(plan):
        if trial.trial_id != index:
            raise CampaignConfigError(f"{path}: row {index + 2} has trial id {trial.trial_id}, "
                                      f"expected {index}")
    return plan


def _header(path: Path) -> tuple[str, ...]:
    """The column names in the first line of a CSV file (empty when it has none)."""
    if not path.exists():
        return ()
    with open(path, encoding="utf-8-sig", newline="") as handle:
        first = handle.readline()
    return tuple(next(csv.reader([first]), [])) if first.endswith("\n") else ()


def read_attempt_rows(path: Path, repair: bool = False) -> list[AttemptRow]:
    """Read every row of ``attempts.csv`` (empty when there is none).

    Files written before the ``result_received`` column have it inferred from the detail.
    """
    if not path.exists():
        return []
    rows = []
    reader = csv.DictReader(io.StringIO(read_complete_lines(path, repair)))
    for line in reader:
        try:
            received = line.get("result_received")
            rows.append(AttemptRow(int(line["trial_id"]), int(line["attempt"]), line["cell"],
                                   line["outcome"], line["started"] == "1", line["detail"],
                                   float(line["at"]),
                                   received == "1" if received is not None
                                   else not line["detail"].startswith(_NO_RESULT_DETAIL)))
        except (KeyError, ValueError, TypeError) as error:
            raise CampaignConfigError(f"{path}: unreadable row {reader.line_num}: {error}") \
                from error
    return rows


def read_attempts(path: Path, repair: bool = False) -> dict[int, int]:
    """The highest attempt number per trial id in ``attempts.csv``."""
    last: dict[int, int] = {}
    for row in read_attempt_rows(path, repair):
        last[row.trial_id] = max(row.attempt, last.get(row.trial_id, 0))
    return last


def check_resumable(config: CampaignConfig) -> None:
    """Check, without changing anything, that ``config`` may resume its directory: the same
    configuration, and a plan, ledger and attempts log that read back.

    :raises CampaignConfigError: the directory holds another configuration's campaign, or a
        file of it cannot be read (naming the file and row).
    """
    directory = Path(config.output_dir)
    campaign_file = directory / CAMPAIGN_FILE
    if campaign_file.exists():
        _check_same_campaign(_read_campaign_file(campaign_file), config, directory)
        read_plan(directory / TRIALS_FILE)
        try:
            read_results(directory / RESULTS_FILE)
        except RecordsError as error:
            raise CampaignConfigError(str(error)) from error
        read_attempt_rows(directory / ATTEMPTS_FILE)
    elif (directory / RESULTS_FILE).exists():
        raise CampaignConfigError(
            f"{directory / RESULTS_FILE} exists without {CAMPAIGN_FILE}: it belongs to another "
            "campaign; refusing to overwrite it")
