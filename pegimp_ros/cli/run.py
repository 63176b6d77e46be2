"""``pegimp run NODE [--ros-args ...]``: start a node as ``ros2 run pegimp_ros NODE`` would."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Final

from pegimp_ros.cli.main import CommandError

#: Node executable name -> module with ``main(args)``; the same names as the console scripts.
NODES: Final = {
    "trial_scheduler": "pegimp_ros.nodes.trial_scheduler",
    "robot_bridge": "pegimp_ros.nodes.robot_bridge",
    "recorder": "pegimp_ros.nodes.recorder",
    "predictor": "pegimp_ros.nodes.predictor",
    "fri_monitor": "pegimp_ros.nodes.fri_monitor",
    "live_view": "pegimp_ros.nodes.live_view",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run", help="start a pegimp node (the stand-in for `ros2 run pegimp_ros NODE`)",
        description="Start a pegimp node exactly as `ros2 run pegimp_ros NODE` would; "
                    "everything after NODE (e.g. --ros-args -p backend:=sim) goes to the node. "
                    "`pegimp run NODE --help` lists the node's parameters with their defaults, "
                    "ranges and descriptions without starting it.")
    parser.add_argument("node", choices=sorted(NODES))
    parser.add_argument("node_args", nargs=argparse.REMAINDER,
                        help="arguments for the node, usually --ros-args ...; --help (before "
                             "--ros-args) lists its parameters")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        module = importlib.import_module(NODES[args.node])
    except ModuleNotFoundError as error:
        raise CommandError(f"cannot load node {args.node}: {error}") from error
    # ros2 run passes argv as [executable, *args]; rclpy.init reads --ros-args from it.
    sys.argv = [args.node, *args.node_args]
    result = module.main(sys.argv)
    return int(result or 0)
