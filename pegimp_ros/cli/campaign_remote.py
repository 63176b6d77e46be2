"""``pegimp campaign --remote-cells /cell1,/cell2``: the lab PC's half of a multi-PC campaign.

The named cells' bridges run on their own PCs (``pegimp cell --namespace /cell1 ...``); this
PC runs the scheduler, the recorder and the predictor only. The scheduler waits for each
remote bridge, lists the absent ones in ``campaign_status``, dispatches to each as it
appears, takes results a bridge kept across a network cut and warns about cell clocks that
are off by more than ``--clock-skew-warn``.
"""

from __future__ import annotations

import argparse
import re
from typing import Any

from pegimp_ros.campaign.remote import DEFAULT_SKEW_WARN_S
from pegimp_ros.cli._arguments import flag, given_options, node_parameter
from pegimp_ros.cli.main import CommandError

_NAMESPACE = re.compile(r"^/[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def add_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("cells on other PCs")
    group.add_argument("--remote-cells", default="", metavar="NS,NS",
                       help="comma-separated namespaces of cells whose bridges run on other "
                            "PCs (`pegimp cell --namespace NS`); this PC starts no bridge "
                            "(default: none, the cells run here)")
    group.add_argument("--clock-skew-warn",
                       type=node_parameter("trial_scheduler", "clock_skew_warn_s"),
                       default=DEFAULT_SKEW_WARN_S, metavar="SECONDS",
                       help="warn when a remote cell's clock is off by more than this "
                            f"(default {DEFAULT_SKEW_WARN_S:g}; 0: never)")


def remote_cells(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``--remote-cells`` namespaces (empty: the cells run on this PC)."""
    text = getattr(args, "remote_cells", "") or ""
    if not text:
        return ()
    cells = tuple(part.strip() for part in text.split(",") if part.strip())
    bad = [c for c in cells if not _NAMESPACE.match(c)]
    if bad or not cells:
        raise CommandError(f"--remote-cells: not a namespace list like /cell1,/cell2: {text!r}")
    if len(set(cells)) != len(cells):
        raise CommandError(f"--remote-cells: a namespace is named twice: {text!r}")
    if args.cells != 1:
        raise CommandError("--remote-cells names the cells; drop --cells")
    return cells


def check_options(args: argparse.Namespace, bridge_options: frozenset[str]) -> None:
    """Refuse what would be ignored: ``--clock-skew-warn`` without ``--remote-cells``, and a
    bridge's setting (one of ``bridge_options``) when the bridges run on other PCs.

    :raises CommandError: naming the option.
    """
    given = given_options(args)
    if not remote_cells(args):
        if "clock_skew_warn" in given:
            raise CommandError("--clock-skew-warn is an option of --remote-cells; add "
                               "--remote-cells NS,NS")
        return
    bridge_given = sorted(given & bridge_options)
    if bridge_given:
        raise CommandError(f"{flag(bridge_given[0])} sets a bridge, and with --remote-cells "
                           "the bridges run on the cell PCs: give it to `pegimp cell` there")


def scheduler_parameters(args: argparse.Namespace) -> dict[str, Any]:
    """Extra scheduler parameters for remote cells (none for cells on this PC)."""
    cells = remote_cells(args)
    if not cells:
        return {}
    return {"remote_cells": True, "clock_skew_warn_s": float(args.clock_skew_warn),
            "cell_addresses": ["" for _ in cells]}
