"""The trial scheduler's parameters and planner for the adaptive design.

The learner runs inside the scheduler process (ROS-free, :mod:`pegimp_ros.adaptive`, called
between two trials); the node only builds the planner and logs how long each proposal took.
"""

from __future__ import annotations

from typing import Final

from rclpy.node import Node

from pegimp_ros.adaptive.planner import AdaptivePlanner
from pegimp_ros.adaptive.pools import UNKNOWN_PEGS
from pegimp_ros.campaign.config import CampaignConfig
from pegimp_ros.campaign.goals import ADAPTIVE_GOALS
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.nodes.common import ParameterSpec

ADAPTIVE_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("target_successes", 0,
                  "adaptive: stop a peg at this many verified successes (0 = no target)",
                  0, 10**7),
    ParameterSpec("budget", 0, "adaptive: at most this many trials per peg (0 = no budget)",
                  0, 10**7),
    ParameterSpec("batch", 0, "adaptive: sets per model update (0 = one per idle cell)",
                  0, 10**4),
    ParameterSpec("pool", "", "adaptive: 'paper' (the peg's paper design, seeded), 'uniform' "
                              "(pool_size sets, seeded), 'replay' (the replay data's sets), a "
                              "design file, or '' (free proposals inside the renderable "
                              "limits)"),
    ParameterSpec("pool_size", 0, "adaptive with pool 'uniform': sets in the pool (0 = 6561)",
                  0, 10**6),
    ParameterSpec("prior", "", "adaptive: feasibility model directory used as the prior"),
    ParameterSpec("goal", "successes", "adaptive: successes or map",
                  choices=ADAPTIVE_GOALS),
    ParameterSpec("replay_data", "", "adaptive with pool 'replay': the replay data"),
    ParameterSpec("allow_prior_on_target", False,
                  "adaptive: use a prior whose model card says it was trained on a peg of the "
                  "campaign (or does not say which pegs); refused otherwise"),
)


def make_planner(node: Node, config: CampaignConfig, store: CampaignStore,
                 allow_prior_on_target: bool = False) -> AdaptivePlanner | None:
    """The planner of an adaptive campaign (``None`` for the fixed designs).

    :raises pegimp_ros.campaign.config.CampaignConfigError: unreadable pool or prior, or a
        prior that knows a peg of the campaign without ``allow_prior_on_target``.
    """
    if config.design != "adaptive":
        return None
    logger = node.get_logger()

    def log_time(seconds: float) -> None:
        logger.debug(f"proposal (model update included) took {seconds:.3f} s")
        if seconds > 1.0:
            logger.warning(f"a proposal took {seconds:.2f} s (model update included)")

    planner = AdaptivePlanner(config, store, on_proposal=log_time,
                              allow_prior_on_target=allow_prior_on_target)
    if planner.prior_on_target == UNKNOWN_PEGS:
        logger.warning(f"the model card of the prior {config.prior} does not say which pegs "
                       "it was trained on (allow_prior_on_target): trial counts may not be "
                       "those of a new peg")
    elif planner.prior_on_target:
        logger.warning(f"the prior {config.prior} was trained on the own data of "
                       f"{planner.prior_on_target} (allow_prior_on_target): trial counts are "
                       "not those of a new peg")
    for peg in config.pegs:
        state = planner.state(peg)
        if state.finished or state.unresolved:
            logger.info(f"{peg}: {len(state.finished)} trials done, {state.successes} "
                        f"successes, {len(state.unresolved)} proposed sets still to run")
    return planner
