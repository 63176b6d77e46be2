"""``pegimp campaign``: the launch-free cell — scheduler, bridges, recorder, predictor.

Starts the nodes as child processes (namespaced ``/cell1 ...`` when ``--cells`` > 1), shows a
progress bar from ``campaign_status``, stops everything cleanly at the end or on Ctrl-C and
prints a summary. Results land in ``OUT/results.csv`` (every attempt in ``OUT/attempts.csv``),
the bag in ``OUT/bag/`` (``OUT/bag_1/`` ... after ``--resume`` or a recorder restart;
``pegimp analyze OUT`` reads the whole campaign). One writer per campaign directory: a second
``pegimp campaign`` on the same ``--out`` is refused while the first (or one of its nodes)
runs. The nodes end when this
command dies, however it dies. Exit codes: 0 complete (or stopped at ``--limit``), 1 error,
3 trials left without an outcome (continue with ``--resume``), 130 interrupted.
"""

from __future__ import annotations

import argparse
import collections
import os
import signal
import sys
import threading
import time
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pegimp_ros.campaign.bag_check import bag_results, bag_vs_results, campaign_bags
from pegimp_ros.campaign.bag_check import has_data as _has_data
from pegimp_ros.campaign.bag_check import next_bag_dir as _next_bag_dir
from pegimp_ros.cli import campaign_fri, campaign_remote
from pegimp_ros.cli.campaign_adaptive import (
    adaptive_config_fields,
    adaptive_scheduler_parameters,
    add_adaptive_options,
    check_adaptive,
)
from pegimp_ros.cli.main import CommandError, plural
from pegimp_ros.robot.registry import BACKENDS, backend_help

__all__ = ["bag_results", "bag_vs_results", "register", "run_campaign"]

if TYPE_CHECKING:
    from pegimp_ros.campaign.cell import CellProcessError, LocalCell, NodeProcess
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.lock import CampaignLock
    from pegimp_ros.campaign.store import ResultRow


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "campaign", help="run a campaign on a local cell (fake or real robot)",
        description="Run an impedance campaign: starts the trial scheduler, one robot bridge "
                    "per cell, the recorder and the predictor, and stops them at the end.")
    _add_design_options(parser)
    _add_robot_options(parser)
    _add_trial_options(parser)
    _add_output_options(parser)
    add_adaptive_options(parser)
    campaign_remote.add_options(parser)
    campaign_fri.add_options(parser)
    parser.set_defaults(handler=run_campaign)


def _add_design_options(parser: argparse.ArgumentParser) -> None:
    """What runs: pegs, design, sets, repeats, limit and seed."""
    parser.add_argument("--peg", action="append", required=True,
                        help="peg to run (repeat for several): triangle square hexagon cylinder "
                             "(required)")
    parser.add_argument("--design", default="paper",
                        help="paper | uniform | file | suggested | adaptive (default paper)")
    parser.add_argument("--count", type=int, default=0,
                        help="sets per peg: needed by the uniform and suggested designs; for the "
                             "paper design a seeded random subset of its 6561 rows (default 0: "
                             "all 6561, about 40 h a peg on a real robot)")
    parser.add_argument("--design-file", default="",
                        help="CSV/YAML/txt file for --design file (default: none)")
    parser.add_argument("--min-probability", type=float, default=0.5,
                        help="suggested design: minimum predicted success (default 0.5)")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each set (default 1)")
    parser.add_argument("--limit", type=int, default=0,
                        help="stop after this many trials; --resume continues (default 0: "
                             "no limit)")
    parser.add_argument("--seed", type=int, default=0,
                        help="design and simulation seed (default 0)")


def _add_robot_options(parser: argparse.ArgumentParser) -> None:
    """Which robots: cells, backend and the backends' settings."""
    parser.add_argument("--cells", type=int, default=1,
                        help="robots working in parallel, one bridge each (default 1)")
    parser.add_argument("--backend", default="sim", choices=tuple(BACKENDS),
                        help=f"{backend_help()} (default sim)")
    parser.add_argument("--replay-data", default="", metavar="PATH",
                        help="replay: a directory of the authors' parameters_<peg>.txt, one "
                             "such file, a bag or a campaign directory (required with "
                             "--backend replay; default: none)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="Sunrise controller address (sunrise; default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=30001,
                        help="Sunrise port of cell 1; cell k uses port + k - 1 (sunrise; default "
                             "30001)")
    parser.add_argument("--time-scale", type=float, default=0.0,
                        help="sim: 1 = real time (~22 s a trial), 0 = as fast as possible "
                             "(default 0)")
    parser.add_argument("--wrench-rate-hz", type=float, default=10.0,
                        help="sim: wrench samples per second of trial time (default 10)")


def _add_trial_options(parser: argparse.ArgumentParser) -> None:
    """How long trials and outages may last, and how often a trial is retried."""
    parser.add_argument("--trial-timeout", type=float, default=60.0,
                        help="seconds a trial may take before it is aborted and retried "
                             "(default 60)")
    parser.add_argument("--max-retries", type=int, default=2,
                        help="retries of a trial that aborted on the robot (default 2); after "
                             "that it is left for --resume")
    parser.add_argument("--max-outage", type=float, default=0.0, metavar="SECONDS",
                        help="end the campaign when every cell's robot has been unreachable or "
                             "failing for this long (default 0: wait for it to come back)")


def _add_output_options(parser: argparse.ArgumentParser) -> None:
    """Where results go, resuming, and the optional nodes (recorder, predictor) and display."""
    parser.add_argument("--campaign-id", default="",
                        help="name of the campaign (default: the name of --out)")
    parser.add_argument("--out", required=True,
                        help="campaign directory: results.csv, attempts.csv, bag/ (bag_1/ ... "
                             "after --resume), logs/, params/ (required)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the campaign in --out (same configuration)")
    parser.add_argument("--no-record", action="store_true",
                        help="do not record a bag (default: record)")
    parser.add_argument("--no-predictor", action="store_true",
                        help="do not start the predictor (the suggested design needs it; "
                             "default: start it)")
    parser.add_argument("--model", default="",
                        help="predictor model directory or authors' .pth (default: the shipped "
                             "model)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar on stderr (default: a bar on a terminal, a line "
                             "every few seconds otherwise)")


def _config_from_args(args: argparse.Namespace) -> CampaignConfig:
    from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError

    out = Path(args.out)
    if args.cells < 1:
        raise CommandError(f"--cells must be at least 1, got {args.cells}")
    cells = ("",) if args.cells == 1 else tuple(f"/cell{i}" for i in range(1, args.cells + 1))
    cells = campaign_remote.remote_cells(args) or cells
    try:
        return CampaignConfig(
            campaign_id=args.campaign_id or out.resolve().name, pegs=tuple(args.peg),
            design=args.design, output_dir=str(out.resolve()), seed=args.seed, count=args.count,
            repeats=args.repeats, trial_timeout_s=args.trial_timeout,
            max_retries=args.max_retries, cells=cells,
            design_file=str(Path(args.design_file).resolve()) if args.design_file else "",
            min_probability=args.min_probability, limit=args.limit,
            **adaptive_config_fields(args))
    except CampaignConfigError as error:
        raise CommandError(str(error)) from None


def run_campaign(args: argparse.Namespace) -> int:
    from pegimp_ros.campaign.config import CampaignConfigError, check_output_dir
    from pegimp_ros.campaign.plan import build_plan
    from pegimp_ros.campaign.store import CAMPAIGN_FILE, check_resumable

    config = _config_from_args(args)
    directory = Path(config.output_dir)
    if args.backend == "replay":
        if not args.replay_data:
            raise CommandError("--backend replay needs --replay-data PATH")
        if not Path(args.replay_data).exists():
            raise CommandError(f"--replay-data {args.replay_data}: no such file or directory")
    elif args.replay_data:
        raise CommandError("--replay-data is only for --backend replay")
    if not (args.max_outage >= 0.0):
        raise CommandError(f"--max-outage must be >= 0 seconds, got {args.max_outage}")
    try:
        if (directory / CAMPAIGN_FILE).exists():
            if not args.resume:
                raise CommandError(f"{directory} already holds a campaign: add --resume to "
                                   "continue it, or choose another --out")
            check_resumable(config)
        elif args.resume:
            raise CommandError(f"--resume: no campaign in {directory} to continue")
        if config.design == "file" and not Path(config.design_file).is_file():
            raise CommandError(f"design file {config.design_file} not found")
        if config.design == "suggested" and args.no_predictor:
            raise CommandError("the suggested design needs the predictor; drop --no-predictor")
        if config.design == "adaptive":
            check_adaptive(config)
        elif config.design != "suggested":
            # The whole plan, as the scheduler will build it: a bad design is refused before
            # anything (directory, bag, logs) exists. The suggested design needs the predictor.
            build_plan(config)
        check_output_dir(directory)
    except CampaignConfigError as error:
        raise CommandError(str(error)) from None
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    lock = _lock_directory(directory)
    try:
        return _run_locked(args, config, directory, lock)
    finally:
        lock.release()


def _lock_directory(directory: Path) -> CampaignLock:
    """Take the campaign directory's lock; a live holder is refused with a one-line error."""
    from pegimp_ros.campaign.lock import CampaignLock, CampaignLockedError, holder_pid

    pid = holder_pid(directory)
    # A holder that is gone leaves only its nodes, which end within seconds: wait for them.
    alive = pid is not None and _pid_alive(pid)
    try:
        return CampaignLock.acquire(directory, wait_s=0.0 if alive else 15.0,
                                    use_inherited=False)
    except CampaignLockedError as error:
        raise CommandError(str(error)) from None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class _CellNodes:
    """The node processes of one campaign run (recorder and predictor may be off)."""

    recorder: NodeProcess | None
    predictor: NodeProcess | None
    bridges: list[NodeProcess]
    scheduler: NodeProcess
    #: Bags of this run: the recorder's first, then one per recorder restart.
    bag_dirs: list[Path]
    #: FRI monitors and fake FRI controllers (--fri); restarted like the bridges.
    fri: list[NodeProcess]

    def started_first(self) -> list[NodeProcess]:
        """The nodes that start before the scheduler: recorder, predictor, bridges, FRI."""
        return ([p for p in (self.recorder, self.predictor) if p is not None] + self.bridges
                + self.fri)


def _run_locked(args: argparse.Namespace, config: CampaignConfig, directory: Path,
                lock: CampaignLock) -> int:
    from pegimp_ros.campaign.cell import CellProcessError, LocalCell
    from pegimp_ros.campaign.store import RESULTS_FILE, read_results

    before = set(read_results(directory / RESULTS_FILE))
    _skip_missing_nodes(args, config)
    cell = LocalCell(directory)
    nodes = _add_nodes(cell, args, config, lock)
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    previous_term = signal.signal(signal.SIGTERM, lambda *_: interrupted.set())
    monitor = None
    run_started = time.time()
    try:
        with cell:
            for process in nodes.started_first():
                cell.start(process)
            monitor = _Monitor(config, recording=nodes.recorder is not None)
            _run_scheduler(cell, nodes, config, monitor, interrupted,
                           progress=not args.no_progress)
            if not nodes.scheduler.running and not interrupted.is_set():
                _wait_for_recorder(nodes, monitor, directory, run_started, interrupted)
            recorder = nodes.recorder
            codes = cell.stop(last=(recorder,) if recorder is not None else ())
    except CellProcessError as error:
        raise CommandError(str(error)) from None
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
        if monitor is not None:
            monitor.close()
    times = cell.stop_times()
    if times:
        slowest = max(times, key=lambda label: times[label])
        print(f"nodes stopped: slowest {slowest} {times[slowest]:.2f} s after SIGINT")
    if nodes.fri and nodes.bag_dirs:
        campaign_fri.print_recorded(nodes.bag_dirs, config.cells)
    return _summarise(config, directory, nodes.bag_dirs, codes, interrupted.is_set(), before,
                      cell.slow_stops())


def _skip_missing_nodes(args: argparse.Namespace, config: CampaignConfig) -> None:
    """Turn off recording or the predictor when their node is not installed (with a note);
    the suggested design cannot do without the predictor."""
    import importlib.util

    def available(node: str) -> bool:
        return importlib.util.find_spec(f"pegimp_ros.nodes.{node}") is not None

    if not args.no_record and not available("recorder"):
        print("note: the recorder node is not installed; no bag is recorded", file=sys.stderr)
        args.no_record = True
    if not args.no_predictor and not available("predictor"):
        if config.design == "suggested":
            raise CommandError("the suggested design needs the predictor node, which is not "
                               "installed")
        args.no_predictor = True


def _add_nodes(cell: LocalCell, args: argparse.Namespace, config: CampaignConfig,
               lock: CampaignLock) -> _CellNodes:
    """Declare the run's nodes with their parameters (none is started yet)."""
    from pegimp_ros.campaign.lock import LOCK_FD_ENV

    bag_dir = None if args.no_record else _next_bag_dir(cell.directory)
    recorder = None
    if bag_dir is not None:
        recorder = cell.add("recorder", "recorder", {"output_dir": str(bag_dir)})
    predictor = None
    if not args.no_predictor:
        parameters = {"model_path": args.model} if args.model else {}
        predictor = cell.add("predictor", "predictor", parameters)
    bridges = []
    local = () if campaign_remote.remote_cells(args) else config.cells
    for index, namespace in enumerate(local, start=1):
        bridges.append(cell.add(
            f"robot_bridge{'' if not namespace else '_' + namespace.strip('/')}", "robot_bridge",
            {"backend": args.backend, "seed": args.seed, "time_scale": args.time_scale,
             "wrench_rate_hz": args.wrench_rate_hz, "host": args.host,
             "port": args.port + index - 1, "default_trial_timeout_s": args.trial_timeout,
             "replay_data": str(Path(args.replay_data).resolve()) if args.replay_data else ""},
            namespace=namespace))
    # The scheduler writes the ledger under this command's lock (it inherits the descriptor).
    scheduler = cell.add("trial_scheduler", "trial_scheduler",
                         _scheduler_parameters(args, config, recording=recorder is not None),
                         pass_fds=(lock.fd,), extra_env={LOCK_FD_ENV: str(lock.fd)})
    fri = campaign_fri.add_processes(cell, args, config)
    return _CellNodes(recorder, predictor, bridges, scheduler,
                      [] if bag_dir is None else [bag_dir], fri)


def _scheduler_parameters(args: argparse.Namespace, config: CampaignConfig,
                          recording: bool) -> dict[str, Any]:
    """The trial scheduler's node parameters: the campaign and how its cell is wired."""
    return {
        "campaign_id": config.campaign_id, "pegs": list(config.pegs), "design": config.design,
        "seed": config.seed, "count": config.count, "repeats": config.repeats,
        "trial_timeout_s": config.trial_timeout_s, "max_retries": config.max_retries,
        "output_dir": config.output_dir, "cells": list(config.cells),
        "design_file": config.design_file, "min_probability": config.min_probability,
        "limit": config.limit, "service_timeout_s": 60.0,
        "command_subscribers": (2 if recording else 1) + campaign_fri.extra_subscribers(args),
        "result_subscribers": (2 if recording else 1) + campaign_fri.extra_subscribers(args),
        "confirm_recording": recording,
        "max_outage_s": float(args.max_outage),
        "cell_addresses": [f"{args.host}:{args.port + i}" if args.backend == "sunrise" else
                           f"{args.backend} {c or '/'}" for i, c in enumerate(config.cells)],
        **adaptive_scheduler_parameters(config),
        **campaign_remote.scheduler_parameters(args)}


def _run_scheduler(cell: LocalCell, nodes: _CellNodes, config: CampaignConfig,
                   monitor: _Monitor, interrupted: threading.Event, progress: bool) -> None:
    """Wait until the started nodes listen, then run the scheduler to its end."""
    # The predictor is needed only by the suggested design; elsewhere it is a service for
    # other nodes, and its failure is reported without stopping the campaign.
    predictor = [] if nodes.predictor is None else [nodes.predictor]
    required, optional = (predictor, []) if config.design == "suggested" else ([], predictor)
    recorder = nodes.recorder
    if nodes.bridges:  # remote cells: the scheduler waits for each bridge itself
        monitor.wait_ready(cell, required + nodes.bridges + ([recorder] if recorder else []),
                           interrupted, timeout_s=60.0)
    if not interrupted.is_set():
        cell.start(nodes.scheduler)
        monitor.follow(cell, nodes.scheduler, required, nodes.bridges + nodes.fri, optional,
                       interrupted,
                       progress=progress, recorder=recorder, bag_dirs=nodes.bag_dirs)


def _wait_for_recorder(nodes: _CellNodes, monitor: _Monitor, directory: Path,
                       run_started: float, interrupted: threading.Event) -> None:
    """After the scheduler ended: keep the bridges up (to resend) until the recorder has every
    result of this run, for up to 20 s."""
    if nodes.recorder is None or not nodes.bag_dirs or not nodes.recorder.running:
        return
    expected = _results_received_since(directory, run_started)
    waited = time.monotonic()
    if monitor.wait_recorded(expected, nodes.bag_dirs[-1], 20.0, interrupted):
        print(f"recorder has all {expected} results of this run "
              f"({time.monotonic() - waited:.1f} s after the scheduler ended)")
    else:
        print(f"warning: the recorder did not confirm all {expected} results of "
              "this run within 20 s", file=sys.stderr)


def _results_received_since(directory: Path, since: float) -> int:
    """TrialResults the scheduler received since ``since`` (its attempts log; no timeouts)."""
    from pegimp_ros.campaign.store import ATTEMPTS_FILE, read_attempt_rows

    return sum(1 for row in read_attempt_rows(directory / ATTEMPTS_FILE)
               if row.at >= since and not row.detail.startswith("no result within"))


def _summarise(config: CampaignConfig, directory: Path, bag_dirs: list[Path],
               codes: dict[str, int | None], interrupted: bool,
               before: AbstractSet[int] = frozenset(),
               slow: dict[str, float] | None = None) -> int:
    """Print what the run left (counts, files, checks) and return the command's exit code."""
    from pegimp_ros.campaign.store import RESULTS_FILE, read_results

    rows = read_results(directory / RESULTS_FILE)
    _print_counts(config, directory, rows, bag_dirs, this_run_only=bool(before))
    status = 0
    incomplete = sum(1 for row in rows.values() if row.wrench_samples_expected >= 0
                     and not row.samples_complete)
    if incomplete:
        print(f"warning: {incomplete} trials have incomplete wrench data (see the "
              "wrench_samples columns)", file=sys.stderr)
    if not _bag_matches_results(config, directory, rows, bag_dirs, before):
        status = 1
    if slow:
        print("error: nodes that did not end within 2 s of SIGINT: "
              + ", ".join(f"{label} ({seconds:.1f} s)" for label, seconds in slow.items()),
              file=sys.stderr)
        status = 1
    return _exit_code(directory, rows, codes, interrupted, status)


def _print_counts(config: CampaignConfig, directory: Path, rows: dict[int, ResultRow],
                  bag_dirs: list[Path], this_run_only: bool) -> None:
    """Outcome counts (per cell when several) and where results, bags and logs are."""
    from pegimp_ros.campaign.store import RESULTS_FILE

    counts = collections.Counter(row.outcome for row in rows.values())
    per_cell = collections.Counter(row.cell for row in rows.values())
    done = len(rows)
    success = counts.get("SUCCESS", 0)
    print(f"campaign {config.campaign_id}: {done} trials recorded"
          + (f", {success} succeeded ({100 * success / done:.2f}%)" if done else "")
          + "".join(f", {plural(counts[o], o.lower())}" for o in ("PARTIAL", "FAILURE",
                                                                   "ABORTED", "REJECTED")
                    if counts.get(o)))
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


def _bag_matches_results(config: CampaignConfig, directory: Path, rows: dict[int, ResultRow],
                         bag_dirs: list[Path], before: AbstractSet[int]) -> bool:
    """Check that this run's bags hold every result of this run; False (with the differences
    on stderr) when they do not. True when no bag of this run has data."""
    recorded = [b for b in bag_dirs if _has_data(b)]
    if not recorded:
        return True
    try:
        problems = bag_vs_results(recorded, directory, set(before), config.campaign_id)
    except Exception as error:  # noqa: BLE001 - a broken bag is reported, not raised
        problems = [f"cannot read the bag: {type(error).__name__}: {error}"]
    if problems:
        print(f"error: the bag does not match results.csv: {'; '.join(problems)}",
              file=sys.stderr)
        return False
    print(f"bag check: every trial of this run is in the bag "
          f"({len(set(rows) - set(before))} results)")
    return True


def _exit_code(directory: Path, rows: dict[int, ResultRow], codes: dict[str, int | None],
               interrupted: bool, status: int) -> int:
    """130 interrupted, 3 trials left, 1 a node failed; else ``status`` (with its reason)."""
    scheduler_code = codes.get("trial_scheduler")
    if interrupted:
        print("interrupted: continue with --resume")
        return 130
    if scheduler_code == 3:
        left = _trials_left(directory, rows)
        print(f"error: {left} trials not run; continue with --resume", file=sys.stderr)
        return 3
    if scheduler_code not in (0, None):
        print(f"trial_scheduler exited with code {scheduler_code}; see "
              f"{directory / 'logs' / 'trial_scheduler.log'}", file=sys.stderr)
        return 1
    failed = {label: code for label, code in codes.items() if code not in (0, None, -2, 130)}
    if failed:
        print(f"error: processes ended with codes {failed}", file=sys.stderr)
        return 1
    return status


def _trials_left(directory: Path, rows: dict[int, ResultRow]) -> int:
    from pegimp_ros.campaign.store import TRIALS_FILE, read_plan

    return sum(1 for trial in read_plan(directory / TRIALS_FILE) if trial.trial_id not in rows)


#: A node that dies this many times in a row, each within _CRASH_LOOP_S of its start, is not
#: restarted again (a crash loop); one that ran longer before dying is always restarted.
_BRIDGE_RESTARTS = 3
_CRASH_LOOP_S = 10.0


class _Monitor:
    """A small node of the CLI process: readiness checks and the progress bar."""

    def __init__(self, config: CampaignConfig, recording: bool) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from pegimp_msgs.msg import CampaignStatus
        from pegimp_ros.nodes.common import CAMPAIGN_STATUS_TOPIC, LATCHED_QOS

        self.config = config
        self._context = Context()
        # Ctrl-C is handled by the campaign command, which stops the nodes in order.
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("pegimp_campaign_monitor", context=self._context)
        self.status: Any = None
        self._subscription = self.node.create_subscription(
            CampaignStatus, CAMPAIGN_STATUS_TOPIC, self._on_status, LATCHED_QOS)
        from diagnostic_msgs.msg import DiagnosticArray

        #: Results per result topic that the recorder has on disk (from its /diagnostics).
        self.recorded_results: dict[str, int] = {}
        self._diagnostics = self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        self.executor = SingleThreadedExecutor(context=self._context)
        self.executor.add_node(self.node)
        self._recording = recording
        self._closed = False

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.endswith("recorder: bag"):
                counts = {kv.key: kv.value for kv in status.values}
                bag = counts.get("output_dir", "")
                self.recorded_results = {
                    f"{bag}|{key}": int(value) for key, value in counts.items()
                    if key.endswith("/pegimp/trial_result") and value.isdigit()}

    def wait_recorded(self, results: int, bag_dir: Path, timeout_s: float,
                      interrupted: threading.Event) -> bool:
        """Wait until the recorder of ``bag_dir`` has ``results`` TrialResults on disk."""
        deadline = time.monotonic() + timeout_s
        prefix = f"{bag_dir}|"
        while time.monotonic() < deadline and not interrupted.is_set():
            have = sum(n for key, n in self.recorded_results.items() if key.startswith(prefix))
            if have >= results:
                return True
            self._spin(0.1)
        return False

    def _on_status(self, msg: Any) -> None:
        if msg.campaign_id == self.config.campaign_id:
            self.status = msg

    def _spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def _topic(self, cell: str, name: str) -> str:
        return f"{cell}/{name}" if cell else f"/{name}"

    def wait_ready(self, cell: LocalCell, processes: list[NodeProcess],
                   interrupted: threading.Event, timeout_s: float) -> None:
        """Wait until each bridge listens for commands and the recorder listens for results."""
        deadline = time.monotonic() + timeout_s
        while not interrupted.is_set():
            cell.check_alive(*processes)
            ready = all(self.node.count_subscribers(self._topic(c, "pegimp/trial_command")) > 0
                        for c in self.config.cells)
            if ready and self._recording:
                ready = all(
                    self.node.count_subscribers(self._topic(c, "pegimp/trial_result")) > 0
                    for c in self.config.cells)
            if ready:
                return
            if time.monotonic() > deadline:
                raise_names = ", ".join(p.label for p in processes)
                from pegimp_ros.campaign.cell import CellProcessError

                raise CellProcessError(f"the cell's nodes ({raise_names}) were not ready after "
                                       f"{timeout_s:.0f} s; logs in {cell.directory / 'logs'}")
            self._spin(0.1)

    def follow(self, cell: LocalCell, scheduler: NodeProcess, required: list[NodeProcess],
               bridges: list[NodeProcess], optional: list[NodeProcess],
               interrupted: threading.Event, progress: bool,
               recorder: NodeProcess | None = None,
               bag_dirs: list[Path] | None = None) -> None:
        """Show progress until the scheduler exits (or Ctrl-C); restart bridges that die.

        A dead bridge is started again (unless it crash-loops: ``_BRIDGE_RESTARTS`` deaths in
        a row, each within ``_CRASH_LOOP_S`` of its start); the scheduler retries its trial. A
        dead recorder's bag is recovered and a new recorder records into the next bag
        directory (appended to ``bag_dirs``); the scheduler sends nothing until it listens.
        """
        warned: set[str] = set()
        quick_deaths: dict[str, int] = {}
        bar = None
        if progress:
            from pegimp_ros.core.progress import progress_bar

            bar = progress_bar(total=None, unit="trial", desc=self.config.campaign_id,
                               file=sys.stderr, dynamic_ncols=True)
        try:
            while not interrupted.is_set() and scheduler.running:
                self._spin(0.2)
                cell.check_alive(*required)
                for process in bridges + ([recorder] if recorder is not None else []):
                    if process.returncode is None:
                        continue
                    quick = time.monotonic() - process.started_at < _CRASH_LOOP_S
                    count = quick_deaths.get(process.label, 0) + 1 if quick else 0
                    if count >= _BRIDGE_RESTARTS:
                        cell.check_alive(process)
                    quick_deaths[process.label] = count
                    if process is recorder:
                        self._restart_recorder(cell, recorder, bag_dirs)
                        continue
                    retried = "" if process.node != "robot_bridge" else "; its trial is retried"
                    print(f"warning: {process.label} exited with code {process.returncode}; "
                          f"restarting it{retried}", file=sys.stderr)
                    cell.restart(process)
                for process in optional:
                    if process.returncode is not None and process.label not in warned:
                        warned.add(process.label)
                        print(f"warning: {process.label} exited with code {process.returncode} "
                              f"(see {process.log_file}); the campaign goes on without it",
                              file=sys.stderr)
                if bar is not None and self.status is not None:
                    status = self.status
                    bar.total = status.trials_total
                    bar.n = status.trials_done
                    waiting = (f", waiting: {', '.join(status.waiting_reasons)}"
                               if status.waiting_cells else "")
                    bar.set_postfix_str(f"success {100 * status.success_rate:.1f}%{waiting}",
                                        refresh=False)
                    bar.refresh()
            if scheduler.returncode not in (None, 0, 3):
                raise _scheduler_failed(scheduler)
        finally:
            if bar is not None:
                bar.close()

    @staticmethod
    def _restart_recorder(cell: LocalCell, recorder: NodeProcess,
                          bag_dirs: list[Path] | None) -> None:
        from pegimp_ros.bag.errors import BagError
        from pegimp_ros.bag.recover import recover_bag

        old = Path(recorder.parameters["output_dir"])
        note = ""
        try:
            if _has_data(old):
                report = recover_bag(old)
                note = f"; its bag {old} recovered ({report.messages} messages)"
        except BagError as error:
            note = f"; its bag {old} could not be recovered: {error}"
        new = _next_bag_dir(cell.directory)
        recorder.parameters = {**recorder.parameters, "output_dir": str(new)}
        if bag_dirs is not None:
            bag_dirs.append(new)
        print(f"warning: recorder exited with code {recorder.returncode}{note}; recording "
              f"into {new}", file=sys.stderr)
        cell.restart(recorder)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self._context.try_shutdown()


def _scheduler_failed(scheduler: NodeProcess) -> CellProcessError:
    from pegimp_ros.campaign.cell import CellProcessError

    return CellProcessError(f"trial_scheduler exited with code {scheduler.returncode}; its log "
                            f"ends with:\n{scheduler.log_tail()}")
