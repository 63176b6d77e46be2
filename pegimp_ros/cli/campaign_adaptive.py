"""``pegimp campaign --design adaptive``: the options, their checks and the scheduler's share.

The campaign learns from every finished trial and proposes the next sets
(:mod:`pegimp_ros.adaptive`, docs/adaptive.md); ``--target-successes`` and/or ``--budget`` say
when a peg is done.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pegimp_ros.campaign.goals import ADAPTIVE_GOALS
from pegimp_ros.cli._arguments import given_options, node_parameter, not_yours
from pegimp_ros.cli.main import CommandError

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig

#: Options of the adaptive design and their defaults ("not given").
_DEFAULTS: dict[str, Any] = {"target_successes": None, "budget": None, "batch": None,
                             "pool": None, "pool_size": None, "prior": None, "goal": None}
#: ``--pool`` values that name a pool (a design file of such a name: ``./paper``).
_NAMED_POOLS = ("paper", "uniform", "replay")
#: ``--pool-size`` of ``--pool uniform`` when not given: the paper design's 3^8 sets.
_DEFAULT_UNIFORM_POOL_SIZE = 6561


def add_adaptive_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``--design adaptive``."""
    group = parser.add_argument_group(
        "adaptive design", "--design adaptive: learn from each trial, propose the next sets")
    group.add_argument("--target-successes", type=_at_least_one("target_successes"),
                       default=None, metavar="K",
                       help="stop a peg once K trials succeeded on the robot (default: no target)")
    group.add_argument("--budget", type=_at_least_one("budget"), default=None, metavar="N",
                       help="at most N trials per peg (sets the robot side rejects do not "
                            "count; default: no budget); at least one of --target-successes and "
                            "--budget")
    group.add_argument("--batch", type=_at_least_one("batch"), default=None, metavar="B",
                       help="B proposals per model update (default: one set per idle cell)")
    group.add_argument("--pool", default=None, metavar="paper|uniform|replay|FILE",
                       help="candidates: 'paper' (the peg's 3^8 sets of --design paper, "
                            "seeded by --seed), 'uniform' (--pool-size sets uniform inside the "
                            "renderable limits, seeded by --seed), 'replay' (the "
                            "--replay-data sets of the peg; --backend replay) or a design "
                            "file's sets (./paper for a file of that name); default: free "
                            "proposals inside the renderable limits")
    group.add_argument("--pool-size", type=_at_least_one("pool_size"), default=None,
                       metavar="N", help="sets of --pool uniform (only with it; default "
                                         f"{_DEFAULT_UNIFORM_POOL_SIZE}, as many as the "
                                         "paper design)")
    group.add_argument("--prior", default=None, metavar="MODEL",
                       help="feasibility model directory (pegimp train) as the prior; a peg "
                            "it does not know gets its peg-agnostic prediction (default: none)")
    group.add_argument("--allow-prior-on-target", action="store_true",
                       help="use a --prior whose model card says it was trained on a peg of "
                            "this campaign (or does not say which pegs): the campaign then "
                            "starts from that peg's own data, its trial counts are not those "
                            "of a new peg, and the report says so; an option of this run, "
                            "taken over by --resume (default: such a prior is refused)")
    group.add_argument("--goal", default=None, choices=ADAPTIVE_GOALS,
                       help="successes: verified working sets fast (default); map: spend the "
                            "budget on the feasibility map")


def _at_least_one(name: str) -> Callable[[str], int | float]:
    """The check of a count of the adaptive design: 1 or more, within the scheduler's range."""
    return node_parameter("trial_scheduler", name, at_least=1)


def adaptive_config_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The campaign configuration's adaptive fields from the command line.

    :raises CommandError: adaptive options with another design, or no stop rule.
    """
    given = [name for name in _DEFAULTS if getattr(args, name, None) is not None]
    if "allow_prior_on_target" in given_options(args):
        given.append("allow_prior_on_target")
    if args.design != "adaptive":
        if given:
            raise CommandError(not_yours(given[0], ("adaptive",), "design", args.design,
                                         False))
        return {}
    if "allow_prior_on_target" in given and not args.prior:
        raise CommandError("--allow-prior-on-target needs --prior MODEL (it allows a prior "
                           "that knows a peg of the campaign)")
    if args.target_successes is None and args.budget is None:
        raise CommandError("--design adaptive needs --target-successes K and/or --budget N")
    pool = args.pool or ""
    if args.pool_size is not None and pool != "uniform":
        raise CommandError("--pool-size N needs --pool uniform (the size of a uniform pool)")
    pool_size = (args.pool_size or _DEFAULT_UNIFORM_POOL_SIZE) if pool == "uniform" else 0
    if pool and pool not in _NAMED_POOLS:
        if not Path(pool).is_file():
            raise CommandError(f"--pool {pool}: no such design file")
        pool = str(Path(pool).resolve())
    if pool == "replay" and args.backend != "replay":
        raise CommandError("--pool replay needs --backend replay --replay-data PATH")
    prior = ""
    if args.prior:
        if not Path(args.prior).exists():
            raise CommandError(f"--prior {args.prior}: no such model directory")
        prior = str(Path(args.prior).resolve())
    return {"target_successes": args.target_successes or 0, "budget": args.budget or 0,
            "batch": args.batch or 0, "pool": pool, "pool_size": pool_size, "prior": prior,
            "goal": args.goal or "successes",
            "replay_data": (str(Path(args.replay_data).resolve())
                            if pool == "replay" and args.replay_data else "")}


def check_adaptive(config: CampaignConfig, allow_prior_on_target: bool = False) -> None:
    """Build the learners once, so a bad pool or prior is refused before anything starts:
    also a prior whose card says it was trained on one of the campaign's pegs (or does not say
    which pegs), unless ``allow_prior_on_target``.

    :raises pegimp_ros.campaign.config.CampaignConfigError: unreadable pool or prior, or a
        refused prior.
    """
    from pegimp_ros.adaptive.pools import build_learners

    build_learners(config, allow_prior_on_target)


def adaptive_scheduler_parameters(config: CampaignConfig,
                                  allow_prior_on_target: bool = False) -> dict[str, Any]:
    """The trial scheduler's node parameters of the adaptive design ({} for other designs)."""
    if config.design != "adaptive":
        return {}
    return {"target_successes": config.target_successes, "budget": config.budget,
            "batch": config.batch, "pool": config.pool, "pool_size": config.pool_size,
            "prior": config.prior,
            "goal": config.goal, "replay_data": config.replay_data,
            "allow_prior_on_target": bool(allow_prior_on_target)}
