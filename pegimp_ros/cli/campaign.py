"""``pegimp campaign``: the launch-free cell — scheduler, bridges, recorder, predictor.

Starts the nodes as child processes (namespaced ``/cell1 ...`` when ``--cells`` > 1), shows a
progress bar from ``campaign_status``, stops everything cleanly at the end or on Ctrl-C and
prints a summary. Results land in ``OUT/results.csv`` (every attempt in ``OUT/attempts.csv``),
the bag in ``OUT/bag/`` (``OUT/bag_1/`` ... after ``--resume`` or a recorder restart;
``pegimp analyze OUT`` reads the whole campaign). One writer per campaign directory: a second
``pegimp campaign`` on the same ``--out`` is refused while the first (or one of its nodes)
runs. The nodes end when this command dies, however it dies. This module is the command line;
the run is :mod:`pegimp_ros.campaign.run`, its supervisor :mod:`pegimp_ros.campaign.supervisor`.
Exit codes (:class:`~pegimp_ros.campaign.supervisor.ExitCode`): 0 OK complete (or stopped at
``--limit``), 1 FAILED an error, 2 USAGE refused, 3 TRIALS_LEFT trials left without an outcome
(continue with ``--resume``), 130 INTERRUPTED.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pegimp_ros.cli import (
    campaign_checks,
    campaign_fri,
    campaign_live,
    campaign_provenance,
    campaign_remote,
    campaign_resume,
)
from pegimp_ros.cli._arguments import (
    add_backend_arguments,
    backend_values,
    int_at_least,
    node_parameter,
    track_given,
)
from pegimp_ros.cli.campaign_adaptive import (
    adaptive_config_fields,
    adaptive_scheduler_parameters,
    add_adaptive_options,
    check_adaptive,
)
from pegimp_ros.cli.main import CommandError
from pegimp_ros.robot.registry import BACKENDS, backend_help

__all__ = ["register", "run_campaign"]

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.run import RunSettings


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "campaign", help="run a campaign on a local cell (fake or real robot)",
        description="Run an impedance campaign: starts the trial scheduler, one robot bridge "
                    "per cell, the recorder and the predictor, and stops them at the end. "
                    "Before anything starts, every value is checked against the range of the "
                    "node or backend that takes it, an option of another backend or design is "
                    "refused, and the model, replay data, design file and Sunrise secret are "
                    "loaded once (docs/campaigns.md).")
    _add_design_options(parser)
    _add_robot_options(parser)
    _add_trial_options(parser)
    _add_output_options(parser)
    add_adaptive_options(parser)
    campaign_remote.add_options(parser)
    campaign_fri.add_options(parser)
    campaign_live.add_options(parser)
    track_given(parser)
    parser.set_defaults(handler=run_campaign)


def _add_design_options(parser: argparse.ArgumentParser) -> None:
    """What runs: pegs, design, sets, repeats, limit and seed."""
    parser.add_argument("--peg", action="append",
                        help="peg to run (repeat for several): triangle square hexagon cylinder "
                             "(required unless --resume DIR; default: none)")
    parser.add_argument("--design", default="paper",
                        help="paper | uniform | file | suggested | adaptive (default paper)")
    parser.add_argument("--count", type=_scheduler("count"), default=0,
                        help="sets per peg: needed by the uniform and suggested designs; for the "
                             "paper design a seeded random subset of its 6561 rows (default 0: "
                             "all 6561, about 40 h a peg on a real robot)")
    parser.add_argument("--design-file", default="",
                        help="CSV/YAML/txt file for --design file (default: none)")
    parser.add_argument("--min-probability", type=_scheduler("min_probability"), default=0.5,
                        help="suggested design: minimum predicted success (default 0.5)")
    parser.add_argument("--repeats", type=_scheduler("repeats"), default=1,
                        help="runs of each set (default 1)")
    parser.add_argument("--limit", type=_scheduler("limit"), default=0,
                        help="stop after this many trials; --resume continues (default 0: "
                             "no limit)")
    parser.add_argument("--seed", type=_scheduler("seed"), default=0,
                        help="design and simulation seed (default 0)")


def _scheduler(name: str) -> Callable[[str], int | float]:
    """The check of a value the trial scheduler takes as its parameter ``name``."""
    return node_parameter("trial_scheduler", name)


def _add_robot_options(parser: argparse.ArgumentParser) -> None:
    """Which robots: cells, backend and the backends' settings."""
    parser.add_argument("--cells", type=int_at_least(1), default=1,
                        help="robots working in parallel, one bridge each (default 1)")
    parser.add_argument("--backend", default="sim", choices=tuple(BACKENDS),
                        help=f"{backend_help()} (default sim)")
    add_backend_arguments(
        parser, defaults={"time_scale": 0.0, "wrench_rate_hz": 10.0},
        notes={"port": "cell k uses port + k - 1",
               "time_scale": "1 = real time, ~22 s a trial"})


def _add_trial_options(parser: argparse.ArgumentParser) -> None:
    """How long trials and outages may last, and how often a trial is retried."""
    parser.add_argument("--trial-timeout", type=_scheduler("trial_timeout_s"), default=60.0,
                        help="seconds a trial may take before it is aborted and retried "
                             "(default 60)")
    parser.add_argument("--max-retries", type=_scheduler("max_retries"), default=2,
                        help="retries of a trial that aborted on the robot (default 2); after "
                             "that it is left for --resume")
    parser.add_argument("--max-outage", type=_scheduler("max_outage_s"), default=0.0,
                        metavar="SECONDS",
                        help="end the campaign when every cell's robot has been unreachable or "
                             "failing for this long (default 0: wait for it to come back)")


def _add_output_options(parser: argparse.ArgumentParser) -> None:
    """Where results go, resuming, and the optional nodes (recorder, predictor) and display."""
    parser.add_argument("--campaign-id", default="",
                        help="name of the campaign (default: the name of --out; resumed: the "
                             "one in campaign.yaml)")
    parser.add_argument("--out",
                        help="campaign directory: results.csv, attempts.csv, bag/ (bag_1/ ... "
                             "after --resume), logs/, params/ (required unless --resume DIR; "
                             "default: none)")
    parser.add_argument("--resume", nargs="?", const="", default=None, metavar="DIR",
                        help="continue the campaign in DIR (or --out): its configuration and "
                             "id from DIR/campaign.yaml, the last run's other options from "
                             "DIR/options.yaml; an option given again must agree with the "
                             "configuration (default: a new campaign)")
    parser.add_argument("--no-record", action="store_true",
                        help="do not record a bag (default: record)")
    parser.add_argument("--no-predictor", action="store_true",
                        help="do not start the predictor (the suggested design needs it; "
                             "default: start it)")
    parser.add_argument("--model", default="",
                        help="predictor model directory or authors' .pth, loaded once before "
                             "anything starts (default: the shipped model)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar on stderr (default: a bar on a terminal, a line "
                             "every few seconds otherwise)")


def _config_from_args(args: argparse.Namespace) -> CampaignConfig:
    from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError

    out = Path(args.out)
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
        raise CommandError(str(error)) from error


def run_campaign(args: argparse.Namespace) -> int:
    from pegimp_ros.campaign.cell import CellProcessError
    from pegimp_ros.campaign.config import CampaignConfigError
    from pegimp_ros.campaign.lock import CampaignLockedError
    from pegimp_ros.campaign.run import check_can_start, finished_trials, lock_directory
    from pegimp_ros.campaign.run import run_campaign as run
    from pegimp_ros.campaign.supervisor import ExitCode
    from pegimp_ros.records.errors import RecordsError

    campaign_resume.resolve(args)
    config = _config_from_args(args)
    campaign_checks.check_before_start(args, len(config.cells))
    campaign_live.check_options(args)
    try:
        check_can_start(config, resume=args.resume, predictor=not args.no_predictor,
                        check_adaptive=lambda adaptive: check_adaptive(
                            adaptive, bool(args.allow_prior_on_target)))
        finished = finished_trials(config) if args.resume else 0
        if finished:
            print(f"campaign {config.campaign_id} is finished: all {finished} trials in "
                  f"{config.output_dir} have an outcome, nothing to run; analyse it with "
                  f"`pegimp analyze {config.output_dir} --out DIR`")
            return ExitCode.OK
        if not campaign_checks.cell_checks_pass(args, config):
            return ExitCode.USAGE
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        lock = lock_directory(Path(config.output_dir))
    except (CampaignConfigError, CampaignLockedError) as error:
        raise CommandError(str(error)) from error
    settings: RunSettings | None = None
    code: int = ExitCode.FAILED
    try:
        campaign_resume.write_options(args, Path(config.output_dir))
        settings = _run_settings(args, config)
        if settings.run_log is not None:
            settings.run_log.begin()
        code = run(config, settings, lock,
                   campaign_provenance.monitor_opener(settings.run_log, config.cells))
        return code
    except (CellProcessError, RecordsError, CommandError) as error:
        code = ExitCode.USAGE
        raise CommandError(str(error)) from error
    finally:
        if settings is not None and settings.run_log is not None:
            settings.run_log.finish(code, campaign_provenance.end_at_limit(config, code))
        lock.release()


def _skip_missing_nodes(args: argparse.Namespace, config: CampaignConfig) -> None:
    """Turn off recording or the predictor when their node is not installed (with a note);
    the suggested design cannot do without the predictor."""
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


def _run_settings(args: argparse.Namespace, config: CampaignConfig) -> RunSettings:
    """The run's nodes as the options make them up: bridges, recorder, predictor, FRI."""
    from pegimp_ros.campaign.run import RunSettings

    _skip_missing_nodes(args, config)
    local = () if campaign_remote.remote_cells(args) else config.cells
    options = backend_values(args, args.backend)
    if options.get("replay_data"):
        options["replay_data"] = str(Path(str(options["replay_data"])).resolve())
    bridges = tuple(
        (namespace,
         {"backend": args.backend, "seed": args.seed,
          "default_trial_timeout_s": args.trial_timeout, **options,
          **({"port": args.port + index - 1} if "port" in options else {})})
        for index, namespace in enumerate(local, start=1))
    return RunSettings(
        bridges=bridges, scheduler=_scheduler_parameters(args, config),
        record=not args.no_record,
        predictor=None if args.no_predictor else ({"model_path": args.model} if args.model
                                                  else {}),
        progress=not args.no_progress,
        extra_subscribers=campaign_fri.extra_subscribers(args),
        add_fri=lambda cell: campaign_fri.add_processes(cell, args, config),
        report_fri=lambda bag_dirs: campaign_fri.print_recorded(bag_dirs, config.cells),
        robot=_robot_text(args, config), run_log=campaign_provenance.run_log(args, config),
        live=campaign_live.parameters(args))


def _robot_text(args: argparse.Namespace, config: CampaignConfig) -> str:
    """What plays the robot, as the summary names it: ``backend sunrise at HOST:PORT``
    (a port range for several cells), or the remote cells."""
    remote = campaign_remote.remote_cells(args)
    if remote:
        return f"backend {args.backend} on the cell PCs {', '.join(remote)}"
    if args.backend != "sunrise":
        return f"backend {args.backend}"
    last = args.port + len(config.cells) - 1
    return f"backend sunrise at {args.host}:{args.port}" + (f"-{last}" if last > args.port
                                                             else "")


def _scheduler_parameters(args: argparse.Namespace, config: CampaignConfig) -> dict[str, Any]:
    """The trial scheduler's parameters that come from options beyond the campaign's own."""
    return {
        "max_outage_s": float(args.max_outage),
        "cell_addresses": [f"{args.host}:{args.port + i}" if args.backend == "sunrise" else
                           f"{args.backend} {c or '/'}" for i, c in enumerate(config.cells)],
        **adaptive_scheduler_parameters(config, bool(args.allow_prior_on_target)),
        **campaign_remote.scheduler_parameters(args)}
