"""``pegimp campaign --fri``: options, processes and summary of the FRI monitoring of a campaign
(the wiring lives in :mod:`pegimp_ros.campaign.fri`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from pegimp_ros.cli._arguments import flag, given_options, node_parameter
from pegimp_ros.cli.main import CommandError, plural

if TYPE_CHECKING:
    from pegimp_ros.campaign.cell import LocalCell, NodeProcess
    from pegimp_ros.campaign.config import CampaignConfig


def add_options(parser: argparse.ArgumentParser) -> None:
    """--fri and its settings."""
    group = parser.add_argument_group("FRI monitoring")
    group.add_argument("--fri", action="store_true",
                       help="start an fri_monitor per cell (UDP port --fri-port + cell - 1) "
                            "and record joint states, torques and FRI state; with a simulated "
                            "backend a fake FRI controller per cell moves with the trials "
                            "(default off)")
    group.add_argument("--fri-port", type=node_parameter("fri_monitor", "port", at_least=1),
                       default=30200,
                       help="FRI UDP port of cell 1 (default 30200)")
    group.add_argument("--fri-version", choices=("1.x", "2.5", "2.7"), default="2.7",
                       help="fake controller's FRI version (simulated backends; default 2.7)")
    group.add_argument("--fri-send-period-ms", type=int, choices=(1, 2, 5, 10), default=5,
                       help="fake controller's send period (simulated backends; default 5)")


#: The options of ``--fri``.
_FRI_OPTIONS = ("fri_port", "fri_version", "fri_send_period_ms")


def check_options(args: argparse.Namespace) -> None:
    """Refuse an FRI setting without ``--fri`` (it would be ignored).

    :raises CommandError: naming the setting.
    """
    given = given_options(args)
    for name in _FRI_OPTIONS:
        if name in given and not args.fri:
            raise CommandError(f"{flag(name)} is an option of --fri; add --fri")


def check_ports(args: argparse.Namespace, cells: int) -> None:
    """With ``--fri``: the cells' UDP ports exist and are free, before anything starts.

    :raises CommandError: naming the port.
    """
    if not args.fri:
        return
    last = args.fri_port + cells - 1
    if last > 65535:
        raise CommandError(f"--fri-port {args.fri_port}: cells need UDP ports "
                           f"{args.fri_port}..{last}")
    _check_ports_free(args.fri_port, last)


def add_processes(cell: LocalCell, args: argparse.Namespace,
                  config: CampaignConfig) -> list[NodeProcess]:
    """The FRI processes of the run (none without --fri); declared, not started."""
    if not getattr(args, "fri", False):
        return []
    from pegimp_ros.campaign.fri import SIMULATED_BACKENDS, FriOptions, add_fri_processes

    options = FriOptions(base_port=args.fri_port, version=args.fri_version,
                         send_period_ms=args.fri_send_period_ms,
                         fake_robot=args.backend in SIMULATED_BACKENDS,
                         wait_for_recorder=not getattr(args, "no_record", False))
    follow = (("--sim-seed", str(args.seed), "--time-scale", str(args.time_scale),
               "--sim-wrench-rate-hz", str(args.wrench_rate_hz))
              if args.backend == "sim" else ())
    return add_fri_processes(cell, config.cells, options, follow)


def _check_ports_free(first: int, last: int) -> None:
    """Refuse, before anything starts, UDP ports another program (or campaign) holds."""
    import socket

    for port in range(first, last + 1):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError as error:
                raise CommandError(f"--fri-port: UDP port {port} is in use ("
                                   f"{error.strerror or error}); another FRI client or "
                                   "campaign holds it, choose another --fri-port") from error


def extra_subscribers(args: argparse.Namespace) -> int:
    """TrialCommand and TrialResult subscribers per cell that --fri adds: the fake controller
    following the sim's trials (the scheduler waits for every one, so that the recorder is not
    counted before it listens)."""
    return 1 if getattr(args, "fri", False) and args.backend == "sim" else 0


def print_recorded(bag_dirs: list[Path], cells: tuple[str, ...]) -> None:
    """One line per cell: how many messages of each FRI topic the run's bags hold."""
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.reader import BagReader
    from pegimp_ros.campaign.fri import FRI_TOPICS

    counts: dict[str, int] = {}
    for bag in bag_dirs:
        try:
            with BagReader(bag) as reader:
                for name, topic in reader.topics.items():
                    counts[name] = counts.get(name, 0) + topic.message_count
        except BagError as error:
            print(f"FRI: cannot read {bag}: {error}")
            return
    for namespace in cells:
        parts = [f"{plural(counts.get(f'{namespace}/{t}', 0), 'message')} on "
                 f"{namespace}/{t}" for t in FRI_TOPICS]
        print(f"FRI recorded{' ' + namespace if namespace else ''}: " + ", ".join(parts))
