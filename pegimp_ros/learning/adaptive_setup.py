"""Building an :class:`~pegimp_ros.learning.adaptive.AdaptiveLearner` from campaign options.

The seam the campaign machinery calls: ``--pool replay|FILE``, ``--replay-data PATH``,
``--prior MODEL``, ``--goal``, ``--seed`` become one learner per peg::

    learner = learner_for_campaign("triangle", goal="successes", seed=0, pool="replay",
                                   replay_data="data/", prior="models/prior")
"""

from __future__ import annotations

import os

import numpy as np

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import validate_peg
from pegimp_ros.learning.adaptive import AdaptiveLearner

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
