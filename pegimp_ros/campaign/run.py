"""One ``pegimp campaign`` run on the launch-free cell (ROS-free): the checks before anything
starts, the run's nodes, following the scheduler to its end under the
:class:`~pegimp_ros.campaign.supervisor.Supervisor`, the wait for the recorder, the stop and
the summary (:mod:`pegimp_ros.campaign.summary`). The ROS side is a :class:`CampaignMonitor`
(:class:`pegimp_ros.nodes.campaign_monitor.CampaignMonitorNode`).

The recorder, predictor, bridges and FRI processes start first; once every bridge listens for
commands (and the recorder for results) the scheduler starts. A bridge or FRI process that dies
is started again (the scheduler retries the bridge's trial); a recorder that dies has its bag
recovered and records into the next bag directory; the predictor is needed by the suggested
design only (elsewhere its death is a warning). When the scheduler has ended, the bridges stay
up (to resend) until the recorder has every result of this run on disk, for up to 20 s; then
every node is stopped, the recorder last. A run that got no result (its start failed) removes
the bags it opened that hold nothing but ``/diagnostics``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol

from pegimp_ros.campaign.bag_check import has_data, next_bag_dir
from pegimp_ros.campaign.cell import CellProcessError, LocalCell, NodeProcess
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError, check_output_dir
from pegimp_ros.campaign.lock import LOCK_FD_ENV, CampaignLock, holder_pid
from pegimp_ros.campaign.provenance import RunLog
from pegimp_ros.campaign.recorder_watch import RecorderWatch
from pegimp_ros.campaign.store import (
    ATTEMPTS_FILE,
    CAMPAIGN_FILE,
    RESULTS_FILE,
    TRIALS_FILE,
    check_resumable,
    read_attempt_rows,
    read_plan,
    read_results,
)
from pegimp_ros.campaign.summary import SCHEDULER_LABEL, print_stop_times, summarise
from pegimp_ros.campaign.supervisor import CAMPAIGN_POLICY, ExitCode, OnExit, Supervisor
from pegimp_ros.core.processes import StopFlag

if TYPE_CHECKING:
    from tqdm import tqdm

#: How long the started nodes may take until they listen, and the recorder may take (after
#: the scheduler ended) to have every result of the run on disk.
READY_TIMEOUT_S: Final = 60.0
RECORDER_WAIT_S: Final = 20.0
#: The live view's label and node name, and how long the scheduler waits for it to subscribe
#: (then it starts without; the view is not needed).
LIVE_LABEL: Final = "live_view"
LIVE_READY_S: Final = 15.0
#: The nodes' status messages: a bag with nothing else recorded no trial.
_DIAGNOSTICS_TYPE: Final = "diagnostic_msgs/msg/DiagnosticArray"
_POLL_S: Final = 0.2


@dataclass(frozen=True)
class ProgressView:
    """What the progress bar shows of the scheduler's latest campaign status."""

    trials_total: int
    trials_done: int
    success_rate: float
    #: Why cells wait for their robot (empty: no cell waits).
    waiting: tuple[str, ...] = ()


class CampaignMonitor(Protocol):
    """The run's view of the ROS graph, from a node in this process."""

    def spin(self, seconds: float) -> None:
        """Take in messages for up to ``seconds``."""

    def progress(self) -> ProgressView | None:
        """The campaign's latest status (None: none yet)."""

    def listening(self, cells: Sequence[str], results_too: bool) -> bool:
        """True when each cell's bridge listens for commands (and, with ``results_too``,
        something, the recorder, for each cell's results)."""

    def recorded_results(self, bag_dir: Path) -> int:
        """TrialResults on disk in ``bag_dir``, as its recorder last said."""

    def recorder_statuses(self, bag_dir: Path) -> tuple[int, Mapping[str, int]]:
        """How many statuses the recorder of ``bag_dir`` has published so far, and its last
        count of TrialResults on disk per cell namespace ('' = the root)."""

    def subscribes(self, node_name: str, topic: str) -> bool:
        """True when node ``node_name`` (root namespace) has a subscription to ``topic``."""

    def close(self) -> None:
        """Destroy the node; safe to call twice."""


@dataclass(frozen=True)
class RunSettings:
    """How the run's cell is made up (from the command line)."""

    #: Namespace and parameters of each robot_bridge of this PC (empty: they run on others).
    bridges: tuple[tuple[str, Mapping[str, Any]], ...]
    #: Scheduler parameters beyond the campaign's own (outage, cell addresses, design extras).
    scheduler: Mapping[str, Any]
    record: bool = True
    #: The predictor's parameters; None: no predictor.
    predictor: Mapping[str, Any] | None = None
    progress: bool = True
    #: TrialCommand and TrialResult subscribers per cell besides the scheduler and recorder.
    extra_subscribers: int = 0
    #: Declares the FRI processes of the run (``--fri``), and reports what they recorded.
    add_fri: Callable[[LocalCell], list[NodeProcess]] | None = None
    report_fri: Callable[[list[Path]], None] | None = None
    #: What plays the robot, for the summary's first line (``backend sim``).
    robot: str = ""
    #: The record of this run in campaign.yaml; its entry goes into the bags' custom_data.
    run_log: RunLog | None = None
    #: The live view's parameters (``--live``); None: no live view.
    live: Mapping[str, Any] | None = None


@dataclass
class RunNodes:
    """The node processes of one campaign run (recorder and predictor may be off)."""

    recorder: NodeProcess | None
    predictor: NodeProcess | None
    bridges: list[NodeProcess]
    scheduler: NodeProcess
    #: Bags of this run: the recorder's first, then one per recorder restart.
    bag_dirs: list[Path]
    #: FRI monitors and fake FRI controllers (--fri); restarted like the bridges.
    fri: list[NodeProcess]
    #: The live view (--live): not needed, its death is a warning.
    live: NodeProcess | None = None

    def started_first(self) -> list[NodeProcess]:
        """The nodes that start before the scheduler: recorder, predictor, bridges, FRI, the
        live view."""
        return ([p for p in (self.recorder, self.predictor) if p is not None] + self.bridges
                + self.fri + ([self.live] if self.live is not None else []))


def check_can_start(config: CampaignConfig, resume: bool, predictor: bool,
                    check_adaptive: Callable[[CampaignConfig], None]) -> None:
    """Refuse, before anything (directory, bag, logs) exists, a campaign that cannot run.

    :raises CampaignConfigError: with the reason, in one line.
    """
    from pegimp_ros.campaign.plan import build_plan

    directory = Path(config.output_dir)
    if (directory / CAMPAIGN_FILE).exists():
        if not resume:
            raise CampaignConfigError(f"{directory} already holds a campaign: add --resume to "
                                      "continue it, or choose another --out")
        check_resumable(config)
    elif resume:
        raise CampaignConfigError(f"--resume: no campaign in {directory} to continue")
    if config.design == "file" and not Path(config.design_file).is_file():
        raise CampaignConfigError(
            f"design file {config.design_file} "
            + ("is not a file" if Path(config.design_file).exists() else "not found"))
    if config.design == "suggested" and not predictor:
        raise CampaignConfigError("the suggested design needs the predictor; drop "
                                  "--no-predictor")
    if config.design == "adaptive":
        check_adaptive(config)
    elif config.design != "suggested":
        # The whole plan, as the scheduler will build it. The suggested one needs the predictor.
        build_plan(config)
    check_output_dir(directory)


def finished_trials(config: CampaignConfig) -> int:
    """How many trials the campaign in ``config``'s directory has when every one of them has
    an outcome: its resume has nothing to run. 0 when trials are left (or the files cannot
    tell: the scheduler reports or repairs them), and for the adaptive design, whose plan
    grows as it runs and whose stop rules a resume may raise."""
    from pegimp_ros.records import RecordsError

    directory = Path(config.output_dir)
    if config.design == "adaptive" or not (directory / CAMPAIGN_FILE).exists():
        return 0
    try:
        plan = read_plan(directory / TRIALS_FILE)
        done = read_results(directory / RESULTS_FILE)
    except (CampaignConfigError, RecordsError):
        return 0
    return len(plan) if plan and all(trial.trial_id in done for trial in plan) else 0


def lock_directory(directory: Path) -> CampaignLock:
    """Take the campaign directory's lock.

    :raises CampaignLockedError: a live process holds it (the message names it).
    """
    pid = holder_pid(directory)
    # A holder that is gone leaves only its nodes, which end within seconds: wait for them.
    alive = pid is not None and _pid_alive(pid)
    return CampaignLock.acquire(directory, wait_s=0.0 if alive else 15.0, use_inherited=False)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def scheduler_parameters(config: CampaignConfig, recording: bool,
                         extra_subscribers: int = 0) -> dict[str, Any]:
    """The trial scheduler's node parameters of the campaign and its recording."""
    return {
        "campaign_id": config.campaign_id, "pegs": list(config.pegs), "design": config.design,
        "seed": config.seed, "count": config.count, "repeats": config.repeats,
        "trial_timeout_s": config.trial_timeout_s, "max_retries": config.max_retries,
        "output_dir": config.output_dir, "cells": list(config.cells),
        "design_file": config.design_file, "min_probability": config.min_probability,
        "limit": config.limit, "service_timeout_s": 60.0,
        "command_subscribers": (2 if recording else 1) + extra_subscribers,
        "result_subscribers": (2 if recording else 1) + extra_subscribers,
        "confirm_recording": recording}


def declare_nodes(cell: LocalCell, settings: RunSettings, config: CampaignConfig,
                  lock: CampaignLock) -> RunNodes:
    """Declare the run's nodes with their parameters (none is started yet)."""
    bag_dir = next_bag_dir(cell.directory) if settings.record else None
    recorder = None
    if bag_dir is not None:
        custom = ({} if settings.run_log is None else
                  {"custom_data": json.dumps(settings.run_log.custom_data())})
        recorder = cell.add("recorder", "recorder", {"output_dir": str(bag_dir), **custom})
    predictor = None
    if settings.predictor is not None:
        predictor = cell.add("predictor", "predictor", settings.predictor)
    bridges = [cell.add(f"robot_bridge{'' if not namespace else '_' + namespace.strip('/')}",
                        "robot_bridge", parameters, namespace=namespace)
               for namespace, parameters in settings.bridges]
    # The scheduler writes the ledger under this command's lock (it inherits the descriptor).
    parameters = {**scheduler_parameters(config, recorder is not None,
                                         settings.extra_subscribers), **settings.scheduler,
                  **({"viewers": 1} if settings.live is not None else {})}
    scheduler = cell.add(SCHEDULER_LABEL, "trial_scheduler", parameters, pass_fds=(lock.fd,),
                         extra_env={LOCK_FD_ENV: str(lock.fd)})
    fri = settings.add_fri(cell) if settings.add_fri is not None else []
    live = None
    if settings.live is not None:
        live = cell.add(LIVE_LABEL, "live_view", {
            **settings.live, "cells": list(config.cells), "campaign_dir": config.output_dir})
    return RunNodes(recorder, predictor, bridges, scheduler,
                    [] if bag_dir is None else [bag_dir], fri, live)


def run_campaign(config: CampaignConfig, settings: RunSettings, lock: CampaignLock,
                 open_monitor: Callable[[str], CampaignMonitor]) -> ExitCode:
    """Run the checked campaign of ``config`` (its directory locked) to its end.

    ``open_monitor(campaign_id)`` makes the ROS side once the first nodes run. SIGINT or
    SIGTERM stop the run (:attr:`ExitCode.INTERRUPTED`); the nodes are stopped in every case.

    :raises CellProcessError: a node did not start, did not get ready, or crash-loops.
    """
    directory = Path(config.output_dir)
    before = set(read_results(directory / RESULTS_FILE))
    cell = LocalCell(directory)
    nodes = declare_nodes(cell, settings, config, lock)
    supervisor = _supervisor(cell, nodes, config)
    interrupted = StopFlag()
    previous = {signum: signal.signal(signum, lambda *_: interrupted.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    monitor: CampaignMonitor | None = None
    run_started = time.time()
    try:
        with supervisor:
            for process in nodes.started_first():
                cell.start(process)
            monitor = open_monitor(config.campaign_id)
            _run_scheduler(supervisor, nodes, config, monitor, interrupted, settings.progress)
            if not nodes.scheduler.running and not interrupted.is_set():
                _wait_for_recorder(nodes, monitor, directory, run_started, interrupted)
            codes = supervisor.stop()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if monitor is not None:
            monitor.close()
        if not _results_since(directory, before):
            nodes.bag_dirs[:] = drop_unwritten_bags(nodes.bag_dirs)
        if settings.run_log is not None:
            settings.run_log.bag_dirs = list(nodes.bag_dirs)
    print_stop_times(cell.stop_times())
    if nodes.fri and nodes.bag_dirs and settings.report_fri is not None:
        settings.report_fri(nodes.bag_dirs)
    return summarise(config, directory, nodes.bag_dirs, codes, interrupted.is_set(), before,
                     cell.slow_stops(), robot=settings.robot, started_at=run_started)


def _results_since(directory: Path, before: set[int]) -> bool:
    """True when results.csv has a trial that ``before`` has not (or cannot be read)."""
    from pegimp_ros.records import RecordsError

    try:
        return not set(read_results(directory / RESULTS_FILE)) <= before
    except RecordsError:
        return True


def drop_unwritten_bags(bag_dirs: Sequence[Path]) -> list[Path]:
    """Remove the bags of a run without results that recorded nothing but the nodes'
    ``/diagnostics`` (its start failed, or it ended before the first trial), so that no empty
    ``bag_N`` is left; returns the bags that remain."""
    kept = []
    for bag in bag_dirs:
        if not bag.is_dir():
            continue
        if _never_written(bag):
            shutil.rmtree(bag, ignore_errors=True)
        else:
            kept.append(bag)
    return kept


def _never_written(bag: Path) -> bool:
    """True for a bag directory of the recorder's files only, holding no message but
    diagnostics."""
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.reader import BagReader

    if any(not (entry.name == "metadata.yaml" or entry.suffix == ".mcap") or entry.is_dir()
           for entry in bag.iterdir()):
        return False
    if not has_data(bag):
        return True
    try:
        with BagReader(bag) as reader:
            return all(topic.message_count == 0 for topic in reader.topics.values()
                       if topic.type != _DIAGNOSTICS_TYPE)
    except BagError:
        return False  # an unfinished file may hold messages: `pegimp bag recover` finds them


def _warn(text: str) -> None:
    print(text, file=sys.stderr)


def _supervisor(cell: LocalCell, nodes: RunNodes, config: CampaignConfig) -> Supervisor:
    """The run's supervisor: what happens when each node (but the scheduler) ends."""
    supervisor = Supervisor(cell, CAMPAIGN_POLICY, say=_warn)
    if nodes.predictor is not None:
        # Needed by the suggested design only; elsewhere a service for other nodes.
        supervisor.watch(nodes.predictor, OnExit.FATAL if config.design == "suggested"
                         else OnExit.TOLERATE)
    for bridge in nodes.bridges:
        supervisor.watch(bridge, note="; its trial is retried")
    for process in nodes.fri:
        supervisor.watch(process)
    if nodes.live is not None:
        supervisor.watch(nodes.live, OnExit.TOLERATE)
    if nodes.recorder is not None:
        supervisor.watch(nodes.recorder, stop_last=True, before_restart=lambda recorder:
                         _record_into_next_bag(recorder, cell.directory, nodes.bag_dirs))
    return supervisor


def _record_into_next_bag(recorder: NodeProcess, directory: Path, bag_dirs: list[Path]) -> str:
    """A dead recorder: recover its bag and point it at the next bag directory (appended to
    ``bag_dirs``); returns the warning's text about it."""
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.recover import recover_bag

    old = Path(recorder.parameters["output_dir"])
    note = ""
    try:
        if has_data(old):
            report = recover_bag(old)
            note = f"; its bag {old} recovered ({report.messages} messages)"
    except BagError as error:
        note = f"; its bag {old} could not be recovered: {error}"
    new = next_bag_dir(directory)
    recorder.parameters = {**recorder.parameters, "output_dir": str(new)}
    bag_dirs.append(new)
    return f"{note}; recording into {new}"


def _run_scheduler(supervisor: Supervisor, nodes: RunNodes, config: CampaignConfig,
                   monitor: CampaignMonitor, interrupted: StopFlag, progress: bool) -> None:
    """Wait until the started nodes listen, then run the scheduler to its end."""
    cell = supervisor.cell
    required = ([nodes.predictor] if nodes.predictor is not None
                and config.design == "suggested" else [])
    recorder = [] if nodes.recorder is None else [nodes.recorder]
    if nodes.bridges:  # remote cells: the scheduler waits for each bridge itself
        _wait_ready(supervisor, monitor, config.cells, required + nodes.bridges + recorder,
                    bool(recorder), interrupted)
    if nodes.live is not None:
        _wait_live(nodes.live, monitor, config.cells, interrupted)
    if not interrupted.is_set():
        cell.start(nodes.scheduler)
        heard = _RecorderHearing(nodes, Path(config.output_dir), config.cells)
        _follow(supervisor, monitor, nodes.scheduler, interrupted,
                _progress_bar(config.campaign_id) if progress else None, heard)


class _RecorderHearing:
    """Starts the recorder again once it no longer hears a cell (:mod:`recorder_watch`)."""

    def __init__(self, nodes: RunNodes, directory: Path, cells: Sequence[str]) -> None:
        self._nodes = nodes
        self._attempts = directory / ATTEMPTS_FILE
        self._cells = [cell.rstrip("/") for cell in cells]
        self._watch = RecorderWatch()
        self._bag: Path | None = None
        self._statuses = 0
        self._next_check = 0.0

    def check(self, monitor: CampaignMonitor) -> None:
        recorder = self._nodes.recorder
        if recorder is None or not recorder.running or not self._nodes.bag_dirs:
            return
        now = time.time()
        bag = self._nodes.bag_dirs[-1]
        if bag != self._bag:
            self._bag, self._statuses = bag, 0
            self._watch.recorder_started(now)
        statuses, counts = monitor.recorder_statuses(bag)
        if statuses != self._statuses:
            self._statuses = statuses
            self._watch.on_status({cell: counts.get(cell, 0) for cell in self._cells}, now)
        if now < self._next_check:
            return
        self._next_check = now + 2.0
        received: dict[str, list[float]] = {cell: [] for cell in self._cells}
        for row in read_attempt_rows(self._attempts):
            cell = row.cell.rstrip("/")
            if row.result_received and cell in received:
                received[cell].append(row.at)
        unheard = self._watch.unheard(received, now)
        if unheard:
            _warn(f"warning: the recorder has written no result of {', '.join(unheard)} for "
                  f"{self._watch.after_s:.0f} s while they came in (it runs, but no longer "
                  "hears them: Fast DDS shared memory after a stall); it is started again")
            recorder.stop()


def _wait_ready(supervisor: Supervisor, monitor: CampaignMonitor, cells: Sequence[str],
                processes: list[NodeProcess], recording: bool, interrupted: StopFlag,
                timeout_s: float = READY_TIMEOUT_S) -> None:
    """Wait until each bridge listens for commands and the recorder listens for results."""
    cell = supervisor.cell
    deadline = time.monotonic() + timeout_s
    while not interrupted.is_set():
        supervisor.check_alive(*processes)
        if monitor.listening(cells, results_too=recording):
            return
        if time.monotonic() > deadline:
            names = ", ".join(p.label for p in processes)
            raise CellProcessError(f"the cell's nodes ({names}) were not ready after "
                                   f"{timeout_s:.0f} s; logs in {cell.directory / 'logs'}")
        monitor.spin(0.1)


def _wait_live(live: NodeProcess, monitor: CampaignMonitor, cells: Sequence[str],
               interrupted: StopFlag, timeout_s: float = LIVE_READY_S) -> None:
    """Wait (at most ``timeout_s``) until the live view subscribes to each cell's results, so
    that it sees the campaign from its first trial; it is not needed, so go on without it."""
    topics = [f"{cell}/pegimp/trial_result" if cell else "/pegimp/trial_result"
              for cell in cells]
    deadline = time.monotonic() + timeout_s
    while not interrupted.is_set() and live.running:
        if all(monitor.subscribes(LIVE_LABEL, topic) for topic in topics):
            return
        if time.monotonic() > deadline:
            break
        monitor.spin(0.1)
    _warn(f"warning: the live view is not ready (see {live.log_file}); the campaign starts "
          "without waiting for it")


def _progress_bar(campaign_id: str) -> tqdm:
    from pegimp_ros.core.progress import progress_bar

    return progress_bar(total=None, unit="trial", desc=campaign_id, file=sys.stderr,
                        dynamic_ncols=True)


def _follow(supervisor: Supervisor, monitor: CampaignMonitor, scheduler: NodeProcess,
            interrupted: StopFlag, bar: tqdm | None, heard: _RecorderHearing) -> None:
    """Supervise the nodes and show progress until the scheduler exits (or a signal)."""
    try:
        while not interrupted.is_set() and scheduler.running:
            monitor.spin(_POLL_S)
            heard.check(monitor)
            supervisor.check()
            view = monitor.progress()
            if bar is not None and view is not None:
                bar.total = view.trials_total
                bar.n = view.trials_done
                waiting = f", waiting: {', '.join(view.waiting)}" if view.waiting else ""
                bar.set_postfix_str(f"success {100 * view.success_rate:.1f}%{waiting}",
                                    refresh=False)
                bar.refresh()
        if scheduler.returncode not in (None, ExitCode.OK, ExitCode.TRIALS_LEFT):
            raise CellProcessError(f"trial_scheduler exited with code {scheduler.returncode}; "
                                   f"its log ends with:\n{scheduler.log_tail()}")
    finally:
        if bar is not None:
            bar.close()


def _wait_for_recorder(nodes: RunNodes, monitor: CampaignMonitor, directory: Path,
                       run_started: float, interrupted: StopFlag) -> None:
    """After the scheduler ended: keep the bridges up (to resend) until the recorder has every
    result of this run on disk, for up to :data:`RECORDER_WAIT_S`."""
    if nodes.recorder is None or not nodes.bag_dirs or not nodes.recorder.running:
        return
    expected = results_received_since(directory, run_started)
    waited = time.monotonic()
    deadline = waited + RECORDER_WAIT_S
    bag_dir = nodes.bag_dirs[-1]
    while time.monotonic() < deadline and not interrupted.is_set():
        if monitor.recorded_results(bag_dir) >= expected:
            print(f"recorder has all {expected} results of this run "
                  f"({time.monotonic() - waited:.1f} s after the scheduler ended)")
            return
        monitor.spin(0.1)
    print(f"warning: the recorder did not confirm all {expected} results of "
          f"this run within {RECORDER_WAIT_S:.0f} s", file=sys.stderr)


def results_received_since(directory: Path, since: float) -> int:
    """TrialResults the scheduler received since ``since`` (wall clock; its attempts log)."""
    return sum(1 for row in read_attempt_rows(directory / ATTEMPTS_FILE)
               if row.at >= since and row.result_received)
