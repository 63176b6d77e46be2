"""``pegimp cell``: the nodes of one robot cell on its own PC, supervised until Ctrl-C.

Runs the cell's ``robot_bridge`` (and, with ``--fri``, its ``fri_monitor``) in the cell's
namespace as child processes (:class:`pegimp_ros.campaign.cell.LocalCell`) under the supervisor
that ``pegimp campaign`` uses too (:mod:`pegimp_ros.campaign.supervisor`, ``CELL_POLICY``): a
node that dies is started again (5 s later when it crash-loops), except a bridge whose robot
refused the shared secret or the protocol version (this command then ends with that one line,
exit code 2); SIGINT or SIGTERM stops every node; no node outlives this command. The campaign
runs on the lab PC with ``pegimp campaign --remote-cells /cell1,...``. The bridge keeps its last
results for late subscribers (transient-local), so that a result finished while the lab was cut
off reaches the lab's scheduler and recorder once the network is back.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pegimp_ros.cli._arguments import (
    add_backend_arguments,
    backend_values,
    check_backend_options,
    check_replay_data,
    check_ros_domain_id,
    check_sunrise_secret,
    flag,
    given_options,
    node_parameter,
    track_given,
)
from pegimp_ros.cli.main import CommandError
from pegimp_ros.core.processes import StopFlag
from pegimp_ros.robot.registry import BACKENDS, backend_help

if TYPE_CHECKING:
    from pegimp_ros.campaign.cell import LocalCell, NodeProcess

#: Seconds between two looks at the nodes.
_POLL_S = 0.2
_NAMESPACE = re.compile(r"^/[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "cell", help="run one robot cell's nodes (bridge, FRI monitor) on the cell PC",
        description="Run the robot bridge of one cell (namespace --namespace) on this PC, "
                    "restart it when it dies, stop it with Ctrl-C or SIGTERM. The lab PC runs "
                    "`pegimp campaign --remote-cells NS,...`; see docs/deployment.md "
                    "'Several PCs'. An option of another backend, or an FRI setting without "
                    "--fri, is refused before anything starts.")
    parser.add_argument("--namespace", required=True,
                        help="the cell's namespace, e.g. /cell1 (required)")
    parser.add_argument("--backend", default="sunrise", choices=tuple(BACKENDS),
                        help=f"{backend_help()} (default sunrise)")
    parser.add_argument("--seed", type=_bridge("seed"), default=0,
                        help="sim seed (sim, replay, physics; default 0)")
    add_backend_arguments(parser)
    parser.add_argument("--trial-timeout", type=_bridge("default_trial_timeout_s"),
                        default=60.0,
                        help="time limit of a trial whose command gives none (default 60)")
    parser.add_argument("--result-history", type=_bridge("result_history", at_least=1),
                        default=10,
                        help="results the bridge keeps for subscribers that come back after a "
                             "network cut (default 10)")
    parser.add_argument("--fri", action="store_true",
                        help="also run the FRI monitor node in the cell's namespace")
    parser.add_argument("--fri-host", default="127.0.0.1",
                        help="address the FRI monitor binds (default 127.0.0.1)")
    parser.add_argument("--fri-port", type=node_parameter("fri_monitor", "port"),
                        default=30200,
                        help="UDP port of the FRI monitor (default 30200)")
    parser.add_argument("--log-dir", default="",
                        help="directory for the nodes' logs and parameter files (default: "
                             "./pegimp_cell_<namespace>)")
    track_given(parser)
    parser.set_defaults(handler=run_cell)


def _bridge(name: str, at_least: float | None = None) -> Callable[[str], int | float]:
    """The check of a value the robot bridge takes as its parameter ``name``."""
    return node_parameter("robot_bridge", name, at_least)


def _check(args: argparse.Namespace) -> None:
    """Refuse, before anything starts, what the cell cannot run or would ignore."""
    check_ros_domain_id()
    if not _NAMESPACE.match(args.namespace):
        raise CommandError(f"--namespace must look like /cell1 (letters, digits, _), got "
                           f"{args.namespace!r}")
    check_backend_options(args)
    for name in ("fri_host", "fri_port"):
        if name in given_options(args) and not args.fri:
            raise CommandError(f"{flag(name)} is an option of --fri; add --fri")
    if args.backend == "replay":
        check_replay_data(args.replay_data)
    if args.backend == "sunrise":
        check_sunrise_secret(args.secret_file)


def _bridge_parameters(args: argparse.Namespace) -> dict[str, Any]:
    options = backend_values(args, args.backend)
    if options.get("replay_data"):
        options["replay_data"] = str(Path(str(options["replay_data"])).resolve())
    return {"backend": args.backend, "seed": args.seed,
            "default_trial_timeout_s": args.trial_timeout, **options,
            "result_history": args.result_history}


def _declare_nodes(cell: LocalCell, args: argparse.Namespace) -> list[NodeProcess]:
    nodes = [cell.add("robot_bridge", "robot_bridge", _bridge_parameters(args),
                      namespace=args.namespace)]
    if args.fri:
        nodes.append(cell.add("fri_monitor", "fri_monitor",
                              {"host": args.fri_host, "port": args.fri_port},
                              namespace=args.namespace))
    return nodes


def run_cell(args: argparse.Namespace) -> int:
    from pegimp_ros.campaign.cell import CellProcessError, LocalCell
    from pegimp_ros.campaign.supervisor import CELL_POLICY, ExitCode, Supervisor

    _check(args)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    directory = Path(args.log_dir or f"pegimp_cell_{args.namespace.strip('/').replace('/', '_')}")
    directory.mkdir(parents=True, exist_ok=True)
    cell = LocalCell(directory.resolve())
    nodes = _declare_nodes(cell, args)
    supervisor = Supervisor(cell, CELL_POLICY, say=lambda text: print(text, flush=True))
    for node in nodes:
        supervisor.watch(node)
    stop = StopFlag()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with supervisor:
            for node in nodes:
                cell.start(node)
            print(f"cell {args.namespace}: {', '.join(n.label for n in nodes)} started "
                  f"(backend {args.backend}"
                  + (f", robot {args.host}:{args.port}" if args.backend == "sunrise" else "")
                  + f"); logs in {directory / 'logs'}; stop with Ctrl-C", flush=True)
            while not stop.wait(_POLL_S):
                supervisor.check()
            supervisor.stop()
    except CellProcessError as error:
        raise CommandError(str(error)) from error
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    print(f"cell {args.namespace}: stopped", flush=True)
    return ExitCode.OK
