"""What ``pegimp campaign`` checks before anything starts: options that cannot run together
(one of another backend or design), the ROS domain, ports, the secret, replay data and the
predictor's model. Each refusal is one line naming the option (:class:`CommandError`, exit 2).
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Final

from pegimp_ros.cli import campaign_fri, campaign_remote
from pegimp_ros.cli._arguments import (
    check_backend_options,
    check_replay_data,
    check_ros_domain_id,
    check_sunrise_secret,
    given_options,
    not_yours,
)
from pegimp_ros.cli.main import CommandError
from pegimp_ros.robot.registry import all_backend_options, backend_class

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig

__all__ = ["check_before_start", "cell_checks_pass"]

#: Backend options that are the campaign's own too: ``--seed`` seeds the design (and the
#: simulated robots on this PC), so it is never an option of another backend or of the cell PCs.
_CAMPAIGN_OWN: Final = frozenset({"seed"})

#: Options of some designs only, with the designs that take them.
_DESIGN_OPTIONS: Final[dict[str, tuple[str, ...]]] = {
    "count": ("paper", "uniform", "suggested"), "design_file": ("file",),
    "min_probability": ("suggested",)}


def check_before_start(args: argparse.Namespace, cells: int) -> None:
    """Every check of the options that needs no node: before a directory, bag or node exists.

    :raises CommandError: in one line, naming the option.
    """
    _check_options(args)
    campaign_fri.check_ports(args, cells)
    _check_model(args)


def _check_options(args: argparse.Namespace) -> None:
    """Refuse, before anything exists, options that cannot run together: the ROS domain, an
    option of another backend or design, and replay data that does not load.

    :raises CommandError: in one line, naming the option.
    """
    check_ros_domain_id()
    campaign_remote.check_options(
        args, frozenset(o.name for o, _ in all_backend_options()) - _CAMPAIGN_OWN)
    check_backend_options(args, own=_CAMPAIGN_OWN)
    given = given_options(args)
    for name, designs in _DESIGN_OPTIONS.items():
        if name in given and args.design not in designs:
            raise CommandError(not_yours(name, designs, "design", args.design,
                                         "design" in given))
    campaign_fri.check_options(args)
    if args.model and args.no_predictor:
        raise CommandError("--model is the predictor's model; drop --no-predictor")
    if args.backend == "replay":
        check_replay_data(args.replay_data)
    if args.backend == "sunrise" and not campaign_remote.remote_cells(args):
        check_sunrise_secret(args.secret_file)
        _check_robot_ports(args)


def _check_robot_ports(args: argparse.Namespace) -> None:
    """Cell k's robot port, ``--port`` + k - 1, within the sunrise backend's range."""
    high = next(o.max_value for o in backend_class("sunrise").options if o.name == "port")
    last = args.port + args.cells - 1
    if high is not None and last > high:
        raise CommandError(f"--port {args.port}: {args.cells} cells need TCP ports "
                           f"{args.port}..{last}, the last above {high:g}")


def _check_model(args: argparse.Namespace) -> None:
    """``--model`` loads, with the predictor's own loader (torch: a few seconds).

    :raises CommandError: a model that is missing or does not load.
    """
    if not args.model:
        return
    from pegimp_ros.learning.service import FeasibilityModel

    try:
        FeasibilityModel.load(args.model)
    except (OSError, ValueError) as error:
        raise CommandError(f"--model {args.model}: {error}") from error


def cell_checks_pass(args: argparse.Namespace, config: CampaignConfig) -> bool:
    """The checks of ``pegimp check`` a campaign start can afford (well under a second): the
    secret file's mode, each robot's handshake (no heartbeat loop; an unreachable or halted
    robot is a warning, the campaign waits for it), pegimp_msgs, the disk for the bag.
    Warnings and failures are printed as ``pegimp check`` prints them; False when one
    failed."""
    from pegimp_ros.campaign import preflight as pf
    from pegimp_ros.robot.sunrise.protocol import resolve_secret

    checks = []
    if args.backend == "sunrise" and not campaign_remote.remote_cells(args):
        secret, source = resolve_secret(args.secret_file or None)  # checked before
        checks += [c for c in pf.secret_checks(args.secret_file)[0] if c.name == "secret file"]
        ports = [args.port + index for index in range(len(config.cells))]
        fri_ports = [args.fri_port + index for index in range(len(ports))] if args.fri else []
        checks += pf.campaign_robot_checks(args.host, ports, secret, source,
                                           timeout_s=min(1.0, args.connect_timeout_s),
                                           fri_ports=fri_ports)
    checks.append(pf.pegimp_msgs_check())
    if not args.no_record:
        rate = (pf.SUNRISE_WRENCH_RATE_HZ if args.backend == "sunrise"
                else float(args.wrench_rate_hz))
        checks.append(pf.disk_check(config.output_dir, pf.planned_trials(config), rate,
                                    args.fri_send_period_ms if args.fri else 0))
    for check in checks:
        if check.status in (pf.WARN, pf.FAIL):
            print(check.line(), file=sys.stderr, flush=True)
    return not pf.failed(checks)
