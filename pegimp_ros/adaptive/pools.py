"""Candidate pools and the learners of an adaptive campaign, built from its options.

``--pool replay|FILE``, ``--replay-data PATH``, ``--prior MODEL``, ``--goal``, ``--seed``
become one :class:`~pegimp_ros.adaptive.learner.AdaptiveLearner` per peg::

    learner = learner_for_campaign("triangle", goal="successes", seed=0, pool="replay",
                                   replay_data="data/", prior="models/prior")
    learners = build_learners(config)          # every peg of a CampaignConfig
"""

from __future__ import annotations

import os

import numpy as np

from pegimp_ros.adaptive.learner import AdaptiveLearner
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import ImpedanceError, validate_peg

#: ``--pool`` value that means "the replay data's sets of the campaign's peg".
POOL_REPLAY = "replay"


class AdaptiveSetupError(PegimpError, ValueError):
    """Options that do not make a learner (missing replay data, empty pool, bad model)."""


def load_pool(pool: str | os.PathLike[str] | None, peg: str,
              replay_data: str | os.PathLike[str] | None = None) -> np.ndarray | None:
    """Candidate sets of ``peg``: the replay data's recorded sets, a design file's, or ``None``.

    A design file whose rows name pegs contributes the rows of ``peg`` only.

    :raises AdaptiveSetupError: ``replay`` without replay data, or no set for ``peg``.
    """
    validate_peg(peg)
    if pool is None:
        return None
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


def learner_for_campaign(peg: str, goal: str = "successes", seed: int = 0,
                         pool: str | os.PathLike[str] | None = None,
                         replay_data: str | os.PathLike[str] | None = None,
                         prior: str | os.PathLike[str] | None = None) -> AdaptiveLearner:
    """The learner of one peg of an adaptive campaign.

    :raises AdaptiveSetupError: for options that do not fit together or an unreadable prior.
    """
    model = None
    if prior is not None:
        from pegimp_ros.learning.service import FeasibilityModel

        try:
            model = FeasibilityModel.load(prior)
        except (OSError, ValueError) as error:
            raise AdaptiveSetupError(f"--prior {prior}: {error}") from error
    return AdaptiveLearner(peg, goal=goal, seed=seed,
                           pool=load_pool(pool, peg, replay_data), prior=model)


def build_learners(config: CampaignConfig) -> dict[str, AdaptiveLearner]:
    """One learner per peg from the campaign's options (pool, prior, goal, seed).

    :raises CampaignConfigError: the pool or the prior cannot be read, or holds no set.
    """
    learners = {}
    for peg in config.pegs:
        try:
            learners[peg] = learner_for_campaign(
                peg, goal=config.goal, seed=config.seed, pool=config.pool or None,
                replay_data=config.replay_data or None, prior=config.prior or None)
        except (AdaptiveSetupError, ImpedanceError, OSError, ValueError) as error:
            raise CampaignConfigError(str(error)) from error
    return learners
