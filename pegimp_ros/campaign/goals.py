"""The adaptive design's goals: the one list the configuration, the learner, the scheduler
node's parameter and the command line's choices take.

- ``successes``: verified working sets fast, spread over the feasible region;
- ``map``: spend the budget on learning the feasibility map.

A module of its own and free of heavy imports, so the command line can offer the choices
without importing numpy.
"""

from __future__ import annotations

from typing import Final

ADAPTIVE_GOALS: Final[tuple[str, ...]] = ("successes", "map")
