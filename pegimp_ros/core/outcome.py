"""Trial outcomes: the one definition of the outcome codes, the depth rule and message type names.

The codes equal the constants of ``pegimp_msgs/msg/TrialResult``; ``results.csv``, bags, the
authors' files and every analysis use these names and values.
"""

from __future__ import annotations

import enum
from typing import Final


class Outcome(enum.IntEnum):
    """How one attempt of a trial ended; values equal the ``pegimp_msgs/TrialResult`` constants."""

    SUCCESS = 1
    PARTIAL = 2
    FAILURE = 3
    ABORTED = 4
    REJECTED = 5

    @classmethod
    def parse(cls, text: str) -> Outcome:
        """An outcome from its name (any case) or its code as text.

        :raises ValueError: naming the accepted names.
        """
        value = text.strip()
        if value.upper() in cls.__members__:
            return cls[value.upper()]
        if value.isdigit() and int(value) in cls._value2member_map_:
            return cls(int(value))
        raise ValueError(f"outcome {text!r} is not one of {', '.join(cls.__members__)}")


#: Outcomes that end a trial: it is not run again.
FINAL_OUTCOMES: Final = frozenset({Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE})
#: Outcomes a statistic or a model sees; ABORTED and REJECTED trials are only counted.
STATISTICS_OUTCOMES: Final = (Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)

#: The authors' depth rule, on the final TCP z in the cell's task frame (m): success below
#: -200 mm, partial success below -180 mm.
Z_SUCCESS_M: Final = -0.200
Z_PARTIAL_M: Final = -0.180


def outcome_from_final_z(final_z_m: float) -> Outcome:
    """The authors' depth rule: SUCCESS below -200 mm, PARTIAL below -180 mm, else FAILURE."""
    if final_z_m < Z_SUCCESS_M:
        return Outcome.SUCCESS
    if final_z_m < Z_PARTIAL_M:
        return Outcome.PARTIAL
    return Outcome.FAILURE


#: rosbag2 type names of the project's messages.
TRIAL_RESULT_TYPE: Final = "pegimp_msgs/msg/TrialResult"
TRIAL_COMMAND_TYPE: Final = "pegimp_msgs/msg/TrialCommand"
CAMPAIGN_STATUS_TYPE: Final = "pegimp_msgs/msg/CampaignStatus"
RECORDER_STATUS_TYPE: Final = "pegimp_msgs/msg/RecorderStatus"
