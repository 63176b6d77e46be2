"""Candidate pools and the learners of an adaptive campaign, built from its options.

``--pool paper|uniform|replay|FILE``, ``--pool-size N``, ``--replay-data PATH``, ``--prior
MODEL``, ``--goal``, ``--seed`` become one
:class:`~pegimp_ros.adaptive.learner.AdaptiveLearner` per peg::

    learner = learner_for_campaign("triangle", goal="successes", seed=0, pool="replay",
                                   replay_data="data/", prior="models/prior")
    learners = build_learners(config)          # every peg of a CampaignConfig

A prior whose model card says it was trained on one of the campaign's pegs (or does not say
which pegs) is refused (:func:`check_prior`): the campaign would start from that peg's own data
and its trial counts would not be those of a new peg. ``allow_prior_on_target`` uses it anyway.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Final

import numpy as np

from pegimp_ros.adaptive.learner import AdaptiveLearner
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import PEGS, ImpedanceError, validate_peg

if TYPE_CHECKING:
    from pegimp_ros.learning.service import FeasibilityModel

#: ``--pool`` value that means "the replay data's sets of the campaign's peg".
POOL_REPLAY = "replay"
#: ``--pool`` value: the authors' 3^8 stratified random design of the peg (seeded).
POOL_PAPER = "paper"
#: ``--pool`` value: ``--pool-size`` sets uniform inside the renderable limits (seeded).
POOL_UNIFORM = "uniform"
#: The ``--pool`` values that name a pool rather than a design file.
NAMED_POOLS: Final = (POOL_PAPER, POOL_UNIFORM, POOL_REPLAY)
#: ``--pool-size`` of ``--pool uniform`` when none is given: as many sets as the paper design.
DEFAULT_UNIFORM_POOL_SIZE: Final = 6561
#: What :func:`prior_on_target` says of a prior whose card does not say which pegs it knows.
UNKNOWN_PEGS: Final = "unknown"


class AdaptiveSetupError(PegimpError, ValueError):
    """Options that do not make a learner (missing replay data, empty pool, bad model)."""


def load_pool(pool: str | os.PathLike[str] | None, peg: str,
              replay_data: str | os.PathLike[str] | None = None, seed: int = 0,
              pool_size: int = 0) -> np.ndarray | None:
    """Candidate sets of ``peg``: the paper design's, a uniform draw, the replay data's recorded
    sets, a design file's, or ``None`` (free proposals).

    ``paper`` and ``uniform`` are the rows ``--design paper`` and ``--design uniform --count
    pool_size`` would run for ``peg`` with this ``seed`` (seeded by (seed, peg), so a resumed
    campaign rebuilds the same pool); ``pool_size`` 0 with ``uniform`` means
    :data:`DEFAULT_UNIFORM_POOL_SIZE`. A design file whose rows name pegs contributes the rows of
    ``peg`` only.

    :raises AdaptiveSetupError: ``replay`` without replay data, a ``pool_size`` with another
        pool than ``uniform``, or no set for ``peg``.
    """
    validate_peg(peg)
    if pool_size < 0:
        raise AdaptiveSetupError(f"--pool-size must be positive, got {pool_size}")
    if pool_size and str(pool) != POOL_UNIFORM:
        raise AdaptiveSetupError("--pool-size N is the size of --pool uniform only")
    if pool is None:
        return None
    if str(pool) in (POOL_PAPER, POOL_UNIFORM):
        from pegimp_ros.campaign.designs import paper_design, uniform_design

        design_seed = [int(seed), PEGS.index(peg)]  # the fixed designs' seeding (campaign.plan)
        if str(pool) == POOL_PAPER:
            return paper_design(design_seed)
        return uniform_design(pool_size or DEFAULT_UNIFORM_POOL_SIZE, design_seed)
    if str(pool) == POOL_REPLAY:
        if replay_data is None:
            raise AdaptiveSetupError("--pool replay needs --replay-data PATH")
        from pegimp_ros.robot.replay.data import ReplayData

        sets = ReplayData.load(replay_data).sets(peg)
        source = f"replay data {replay_data}"
    else:
        from pegimp_ros.campaign.designs import read_design_file

        sets, pegs = read_design_file(pool)
        if pegs is not None:
            sets = sets[np.asarray(pegs) == peg]
        source = f"design file {pool}"
    if len(sets) == 0:
        raise AdaptiveSetupError(f"{source} holds no parameter set for peg {peg}")
    return sets


def prior_on_target(prior: str | os.PathLike[str], pegs: Sequence[str]) -> str:
    """The campaign's ``pegs`` whose own data the prior's card says it was trained on,
    space-separated ('' for none), or :data:`UNKNOWN_PEGS` when the card does not say.

    :raises AdaptiveSetupError: the card cannot be read.
    """
    known = _trained_pegs(prior)
    return UNKNOWN_PEGS if known is None else " ".join(peg for peg in pegs if peg in known)


def _trained_pegs(prior: str | os.PathLike[str]) -> tuple[str, ...] | None:
    from pegimp_ros.learning.artifact import read_card, trained_pegs

    try:
        return trained_pegs(read_card(prior))
    except (OSError, ValueError) as error:
        raise AdaptiveSetupError(f"--prior {prior}: {error}") from error


def check_prior(prior: str | os.PathLike[str], pegs: Sequence[str],
                allow_prior_on_target: bool = False) -> str:
    """Refuse a prior that already knows one of the campaign's ``pegs``; return
    :func:`prior_on_target` (what the campaign records when it is allowed).

    :raises AdaptiveSetupError: the card names one of ``pegs`` or does not say which pegs it
        knows (unless ``allow_prior_on_target``), or it cannot be read.
    """
    known = _trained_pegs(prior)
    if known is None:
        if allow_prior_on_target:
            return UNKNOWN_PEGS
        raise AdaptiveSetupError(
            f"--prior {prior}: its model card does not say which pegs it was trained on, so it "
            f"may have been trained on {', '.join(pegs)}; use a prior made by pegimp train "
            f"--pegs without {'it' if len(pegs) == 1 else 'them'}, or add "
            "--allow-prior-on-target")
    targets = [peg for peg in pegs if peg in known]
    if not targets or allow_prior_on_target:
        return " ".join(targets)
    others = [peg for peg in known if peg not in targets]
    hint = f" (pegimp train --pegs {','.join(others)})" if others else ""
    these, them = ("the peg's", "it") if len(targets) == 1 else ("these pegs'", "them")
    raise AdaptiveSetupError(
        f"--prior {prior}: its model card says it was trained on {', '.join(targets)} (its "
        f"pegs: {', '.join(known)}): the campaign would start from {these} own data and its "
        f"trial counts would not be those of a new peg; use a prior trained without {them}"
        f"{hint}, or add --allow-prior-on-target")


def learner_for_campaign(peg: str, goal: str = "successes", seed: int = 0,
                         pool: str | os.PathLike[str] | None = None,
                         replay_data: str | os.PathLike[str] | None = None,
                         prior: str | os.PathLike[str] | None = None,
                         allow_prior_on_target: bool = False,
                         pool_size: int = 0) -> AdaptiveLearner:
    """The learner of one peg of an adaptive campaign (the prior checked by
    :func:`check_prior`).

    :raises AdaptiveSetupError: for options that do not fit together or an unreadable or
        refused prior.
    """
    model = None if prior is None else load_prior(prior, (peg,), allow_prior_on_target)
    return AdaptiveLearner(peg, goal=goal, seed=seed,
                           pool=load_pool(pool, peg, replay_data, seed, pool_size), prior=model)


def load_prior(prior: str | os.PathLike[str], pegs: Sequence[str],
               allow_prior_on_target: bool = False) -> FeasibilityModel:
    """The prior's model, once :func:`check_prior` accepted it for ``pegs``.

    :raises AdaptiveSetupError: a refused or unreadable prior.
    """
    check_prior(prior, pegs, allow_prior_on_target)
    from pegimp_ros.learning.service import FeasibilityModel

    try:
        return FeasibilityModel.load(prior)
    except (OSError, ValueError) as error:
        raise AdaptiveSetupError(f"--prior {prior}: {error}") from error


def build_learners(config: CampaignConfig,
                   allow_prior_on_target: bool = False) -> dict[str, AdaptiveLearner]:
    """One learner per peg from the campaign's options (pool, prior, goal, seed).

    :raises CampaignConfigError: the pool or the prior cannot be read, or holds no set; the
        prior's card names one of the campaign's pegs (or does not say which pegs it knows)
        and ``allow_prior_on_target`` is false.
    """
    learners = {}
    try:
        model = (load_prior(config.prior, config.pegs, allow_prior_on_target) if config.prior
                 else None)
        for peg in config.pegs:
            learners[peg] = AdaptiveLearner(
                peg, goal=config.goal, seed=config.seed, prior=model,
                pool=load_pool(config.pool or None, peg, config.replay_data or None,
                               config.seed, config.pool_size))
    except (AdaptiveSetupError, ImpedanceError, OSError, ValueError) as error:
        raise CampaignConfigError(str(error)) from error
    return learners
