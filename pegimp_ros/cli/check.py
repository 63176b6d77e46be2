"""``pegimp check``: the cell checked before a campaign, one line per check.

The checks are :mod:`pegimp_ros.campaign.preflight` (``pegimp campaign`` runs the cheap ones
before it starts anything); this module parses the options, finds remote cells on the ROS
graph and prints. Exit code 0 when nothing failed, 1 when a check failed, 2 for bad options.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pegimp_ros.cli import campaign_remote
from pegimp_ros.cli._arguments import (
    add_backend_arguments,
    check_backend_options,
    int_at_least,
    node_parameter,
    positive_float,
    track_given,
)
from pegimp_ros.robot.registry import BACKENDS, backend_help

if TYPE_CHECKING:
    from pegimp_ros.campaign.preflight import Check


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check", help="check the cell before a campaign: secret, robot, FRI, ROS, disk, models",
        description="Check the cell before a campaign and print one line per check: ok, warn, "
                    "FAIL (with what to do) or skip (with why). The robot checks (sunrise "
                    "backend) connect once: TCP, handshake, the application's state and 20 "
                    "heartbeats; --fri answers the robot's FRI datagrams on --fri-port until "
                    "its session is monitoring_ready with quality good. Nothing moves: no trial "
                    "is sent. Exit code 1 when a check failed, 2 for bad options "
                    "(docs/check.md).")
    parser.add_argument("--backend", default="sunrise", choices=tuple(BACKENDS),
                        help=f"{backend_help()}; the simulated ones skip the robot checks "
                             "(default sunrise)")
    add_backend_arguments(parser, defaults={"time_scale": 0.0, "wrench_rate_hz": 10.0})
    parser.add_argument("--timeout-s", type=positive_float, default=2.0,
                        help="limit of the TCP connect and of each answer of the robot "
                             "(default 2)")
    parser.add_argument("--pings", type=int_at_least(1), default=20,
                        help="heartbeat round trips measured (default 20)")
    fri = parser.add_argument_group("FRI monitoring")
    fri.add_argument("--fri", action="store_true",
                     help="check FRI too: the UDP port, the robot's FRI client address, the "
                          "session and its version (default off)")
    fri.add_argument("--fri-port", type=node_parameter("fri_monitor", "port", at_least=1),
                     default=30200, help="this PC's FRI UDP port (default 30200)")
    fri.add_argument("--fri-wait-s", type=positive_float, default=10.0,
                     help="wait at most this long for monitoring_ready with quality good "
                          "(default 10)")
    campaign = parser.add_argument_group("the campaign")
    campaign.add_argument("--out", default=None, metavar="DIR",
                          help="campaign directory to check: writable, no other campaign's, "
                               "disk space for the bag (default: not checked)")
    campaign.add_argument("--count", type=int_at_least(1), default=6561,
                          help="trials the campaign will run, for the bag's size (default "
                               "6561, one peg of the paper design)")
    campaign.add_argument("--resume", action="store_true",
                          help="--out is the campaign to continue (its campaign.yaml is "
                               "expected; default: a new campaign)")
    campaign.add_argument("--model", default=None,
                          help="predictor model to load, as campaign --model (default: the "
                               "shipped model)")
    campaign.add_argument("--prior", default=None,
                          help="prior model to load, as campaign --prior (default: none)")
    campaign.add_argument("--no-predictor", action="store_true",
                          help="the campaign runs without the predictor: skip its model")
    remote = parser.add_argument_group("cells on other PCs")
    remote.add_argument("--remote-cells", default="", metavar="NS,NS",
                        help="namespaces of cells whose bridges run on other PCs: each must be "
                             "discovered (default: none)")
    remote.add_argument("--discovery-wait-s", type=positive_float, default=5.0,
                        help="wait at most this long for the remote cells (default 5)")
    track_given(parser)
    parser.set_defaults(handler=_run, cells=1)


def _run(args: argparse.Namespace) -> int:
    check_backend_options(args)
    from pegimp_ros.campaign import preflight as pf

    cells = campaign_remote.remote_cells(args)
    lines: list[Check] = []

    def report(checks: Sequence[Check]) -> None:
        for check in checks:
            print(check.line(), flush=True)
        lines.extend(checks)

    simulated = args.backend != "sunrise"
    link = None
    if simulated:
        report([pf.Check(pf.SKIP, "robot", f"--backend {args.backend}: the simulated robot runs "
                         "in the bridge, nothing to reach")])
    elif cells:
        report([pf.Check(pf.SKIP, "robot", "--remote-cells: the cell PCs reach the robots; run "
                         "`pegimp check` on each of them")])
    else:
        checks, secret, source = pf.secret_checks(args.secret_file)
        report(checks)
        if secret is None:
            report([pf.Check(pf.SKIP, "robot", "no secret: no handshake possible")])
        else:
            checks, link = pf.robot_checks(args.host, args.port, secret, source,
                                           timeout_s=args.timeout_s, pings=args.pings)
            report(checks)
    fri = link.welcome.fri if link is not None else None
    fri_period = (fri.period_ms if fri is not None and fri.period_ms else 5) if args.fri else 0
    try:
        if args.fri:
            if simulated:
                report([pf.fri_port_check(args.fri_port),
                        pf.Check(pf.SKIP, "FRI session", f"--backend {args.backend}: the "
                                 "campaign runs a fake FRI controller per cell")])
            elif not cells:
                report(pf.fri_checks(link, args.fri_port, args.fri_wait_s))
    finally:
        if link is not None:
            link.close()
    report(pf.ros_checks(os.environ, cells,
                         lambda names: _discover(names, args.discovery_wait_s),
                         args.discovery_wait_s))
    report(_campaign_checks(args, fri_period))
    failures = sum(c.failed for c in lines)
    warnings = sum(c.status == pf.WARN for c in lines)
    print(f"{len(lines)} checks: {failures} failed, {warnings} warnings"
          + ("" if failures else "; the cell is ready"), flush=True)
    return 1 if failures else 0


def _campaign_checks(args: argparse.Namespace, fri_period_ms: int) -> list[Check]:
    """The output directory, the disk for the bag and the models."""
    from pegimp_ros.campaign import preflight

    checks: list[Check] = []
    if args.out is None:
        checks.append(preflight.Check(preflight.SKIP, "output", "no --out: directory and disk "
                                      "not checked"))
    else:
        checks += preflight.output_checks(args.out, resume=args.resume)
        rate = (preflight.SUNRISE_WRENCH_RATE_HZ if args.backend == "sunrise"
                else float(args.wrench_rate_hz))
        checks.append(preflight.disk_check(args.out, args.count, rate, fri_period_ms))
    if args.no_predictor:
        checks.append(preflight.Check(preflight.SKIP, "model", "--no-predictor"))
    else:
        checks.append(preflight.model_check("model", args.model or ""))
    if args.prior:
        checks.append(preflight.model_check("prior", args.prior))
    return checks


def _discover(cells: Sequence[str], wait_s: float) -> dict[str, bool]:
    """Which cells have a ``robot_bridge`` on the ROS graph, waiting at most ``wait_s``."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("pegimp_check", context=context)
    found: dict[str, bool] = {}
    try:
        deadline = time.monotonic() + wait_s
        while True:
            names = set(node.get_node_names_and_namespaces())
            found = {cell: ("robot_bridge", cell) in names for cell in cells}
            if all(found.values()) or time.monotonic() >= deadline:
                return found
            time.sleep(0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
