"""``pegimp config-path NODE``: where the shipped parameter file of a node is.

For ``--params-file $(pegimp config-path robot_bridge)``, which works from any directory
(the relative ``config/...`` only from the repository's root).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pegimp_ros.cli.main import CommandError
from pegimp_ros.cli.run import NODES

PACKAGE = "pegimp_ros"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "config-path", help="print the path of a node's shipped parameter file",
        description="Print the absolute path of NODE's shipped parameter file "
                    "(ros__parameters YAML): the package's config/ directory in a source "
                    "checkout, else the installed share/pegimp_ros/config/. For example "
                    "`pegimp run robot_bridge --ros-args --params-file "
                    "$(pegimp config-path robot_bridge)`.")
    parser.add_argument("node", choices=sorted(NODES))
    parser.set_defaults(handler=_config_path)


def _installed_share_directory() -> Path | None:
    """The installed ``share/pegimp_ros`` directory, or None outside an ament environment."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):
        return None


def config_path(node: str) -> Path:
    """The shipped parameter file of ``node``: the source tree's, else the installed one.

    :raises CommandError: neither exists.
    """
    name = f"{node}.yaml"
    candidates = [Path(__file__).resolve().parents[2] / "config" / name]
    share = _installed_share_directory()
    if share is not None:
        candidates.append(share / "config" / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise CommandError(f"no shipped parameter file {name} (looked in "
                       f"{', '.join(str(c) for c in candidates)})")


def _config_path(args: argparse.Namespace) -> int:
    print(config_path(args.node))
    return 0
