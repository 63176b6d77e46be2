"""``pegimp campaign --resume DIR``: continue a campaign from its directory alone.

The campaign's configuration comes from ``DIR/campaign.yaml`` (its id too, so a copied or
renamed directory resumes), the last run's other options (backend and its options, recording,
predictor, FRI, cells on other PCs) from ``DIR/options.yaml``, which each run writes. An option
given again takes precedence: one of the configuration must agree with ``campaign.yaml`` (the
store refuses another configuration, naming the field), the others are this run's choice.
``--limit``, ``--no-progress``, ``--live`` and ``--live-host`` belong to one run and are never
taken over.
``--allow-prior-on-target`` is one of the other options: it only lets a run start with a prior
that knows a peg of the campaign (the prior and the pegs are configuration), so it is kept in
``options.yaml`` and taken over.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import yaml

from pegimp_ros.cli._arguments import GIVEN_ATTRIBUTE, given_options
from pegimp_ros.cli.main import CommandError

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig

#: The last run's options beyond the configuration, in the campaign directory.
OPTIONS_FILE: Final = "options.yaml"
#: Options of one run only, and what is not an option.
_NOT_KEPT: Final = frozenset({"resume", "out", "limit", "no_progress", "live", "live_host",
                              "handler", "command", GIVEN_ATTRIBUTE})
#: Options that make up the configuration (campaign.yaml has them).
_CONFIG_OPTIONS: Final = frozenset({
    "campaign_id", "peg", "design", "count", "seed", "repeats", "trial_timeout", "max_retries",
    "design_file", "min_probability", "cells", "target_successes", "budget", "batch", "pool",
    "pool_size", "prior", "goal"})
#: Options naming files, kept as absolute paths (a resume may run from another directory).
_PATH_OPTIONS: Final = frozenset({"replay_data", "model", "secret_file"})


def resolve(args: argparse.Namespace) -> None:
    """Settle ``--resume`` and ``--out``; resuming, take over what was not given again.

    Afterwards ``args.out`` is the campaign directory and ``args.resume`` a bool.

    :raises CommandError: a missing or contradicting directory, or no campaign to continue.
    """
    if args.resume is None:
        missing = [flag for flag, value in (("--peg", args.peg), ("--out", args.out))
                   if not value]
        if missing:
            raise CommandError(f"the following arguments are required: {', '.join(missing)} "
                               "(or --resume DIR to continue a campaign)")
        args.resume = False
        return
    directory = args.resume or args.out
    if not directory:
        raise CommandError("--resume needs the campaign directory: --resume DIR")
    if args.resume and args.out and Path(args.resume).resolve() != Path(args.out).resolve():
        raise CommandError(f"--resume {args.resume} and --out {args.out} are two directories; "
                           "give one")
    args.out, args.resume = directory, True
    stored = _stored_config(Path(directory))
    options = _read_options(Path(directory))
    _take_over(args, _config_options(stored, options))
    _take_over(args, {name: value for name, value in options.items()
                      if name not in _CONFIG_OPTIONS and hasattr(args, name)})


def _take_over(args: argparse.Namespace, values: Mapping[str, Any]) -> None:
    for name, value in values.items():
        if name not in given_options(args):
            setattr(args, name, value)


def _stored_config(directory: Path) -> CampaignConfig:
    """The configuration in ``directory``'s campaign.yaml."""
    from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
    from pegimp_ros.records.campaign_dir import CAMPAIGN_FILE

    path = directory / CAMPAIGN_FILE
    if not path.is_file():
        raise CommandError(f"--resume: no campaign in {directory} to continue (no "
                           f"{CAMPAIGN_FILE})")
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
        return CampaignConfig.from_dict(document["config"])
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError,
            CampaignConfigError) as error:
        raise CommandError(f"--resume: cannot read {path}: {error}") from error


def _config_options(config: CampaignConfig, options: Mapping[str, Any]) -> dict[str, Any]:
    """The command-line values that give ``config`` again."""
    values: dict[str, Any] = {
        "campaign_id": config.campaign_id, "peg": list(config.pegs), "design": config.design,
        "count": config.count, "seed": config.seed, "repeats": config.repeats,
        "trial_timeout": config.trial_timeout_s, "max_retries": config.max_retries,
        "design_file": config.design_file, "min_probability": config.min_probability}
    cells = list(config.cells)
    local = cells == [""] or cells == [f"/cell{i}" for i in range(1, len(cells) + 1)]
    if options.get("remote_cells") or not local:
        values.update(cells=1, remote_cells=",".join(cells))
    else:
        values.update(cells=len(cells), remote_cells="")
    if config.design == "adaptive":
        values.update(target_successes=config.target_successes or None,
                      budget=config.budget or None, batch=config.batch or None,
                      pool=config.pool or None, pool_size=config.pool_size or None,
                      prior=config.prior or None, goal=config.goal)
    return values


def _read_options(directory: Path) -> dict[str, Any]:
    path = directory / OPTIONS_FILE
    if not path.is_file():
        print(f"note: {directory} has no {OPTIONS_FILE} (an older campaign): the options "
              "beyond its configuration are the defaults unless given", file=sys.stderr)
        return {}
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise CommandError(f"--resume: cannot read {path}: {error}") from error
    if not isinstance(document, dict):
        raise CommandError(f"--resume: {path} is not a mapping of options")
    return document


def write_options(args: argparse.Namespace, directory: Path) -> None:
    """Keep this run's options beyond the configuration for a later ``--resume DIR``.

    :raises CommandError: the file cannot be written.
    """
    options = {}
    for name, value in sorted(vars(args).items()):
        if name in _NOT_KEPT or name in _CONFIG_OPTIONS:
            continue
        if name in _PATH_OPTIONS and value:
            value = str(Path(str(value)).resolve())
        options[name] = value
    path = directory / OPTIONS_FILE
    temporary = path.with_suffix(".yaml.tmp")
    try:
        temporary.write_text(
            "# the options of the last `pegimp campaign` run here beyond campaign.yaml's "
            "configuration;\n# `pegimp campaign --resume DIR` takes those not given again\n"
            + yaml.safe_dump(options, sort_keys=False), encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        raise CommandError(f"cannot write {path}: {error.strerror or error}") from error
