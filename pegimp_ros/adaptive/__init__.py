"""Adaptive campaigns, ROS-free: learn from each finished trial, propose the next parameter sets.

- :mod:`~pegimp_ros.adaptive.learner`: the learner (:class:`AdaptiveLearner`), a function of
  the finished trials, the seed, the goal and the optional prior.
- :mod:`~pegimp_ros.adaptive.pools`: candidate pools (``--pool replay|FILE``) and the learners
  of a campaign built from its options.
- :mod:`~pegimp_ros.adaptive.planner`: the campaign policy (:class:`AdaptivePlanner`): the plan
  grows from the learner's proposals, with the stop rules per peg.
- :mod:`~pegimp_ros.adaptive.report`: the "Adaptive campaign" section of ``pegimp analyze``.

The goals (``successes``, ``map``) are :data:`pegimp_ros.campaign.goals.ADAPTIVE_GOALS`, the
one list the configuration, the learner, the node and the command line check against (in
``campaign``, a layer below, because the configuration checks the goal). The
scheduler node's share is ``nodes/adaptive_parameters.py``, the command line's
``cli/campaign_adaptive.py``; docs/adaptive.md describes the design and its measurements.
"""
