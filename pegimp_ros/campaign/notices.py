"""Notices of a running campaign for the operator: what happened, as data, rendered in one place.

ROS-free: :class:`~pegimp_ros.campaign.scheduler.CampaignRun` and
:class:`~pegimp_ros.campaign.remote.CellPresence` emit :class:`Notice` values; the
``trial_scheduler`` node chooses the log level by :attr:`Notice.kind` and logs
:meth:`Notice.text`, naming each cell as it likes (e.g. with its robot's address).
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass


class NoticeKind(enum.Enum):
    """What a notice reports."""

    #: A cell's attempts failed twice or more in a row; it waits before its next command.
    CELL_FAILING = "cell_failing"
    #: A cell that had failed twice or more in a row finished an attempt again.
    CELL_BACK = "cell_back"
    #: A trial kept aborting; this run runs it no more.
    TRIAL_SET_ASIDE = "trial_set_aside"
    #: A held result is still waiting for the recorder's confirmation (the recorder runs).
    CONFIRM_SLOW = "confirm_slow"
    #: A held result will not be confirmed; its trial runs again.
    CONFIRM_LOST = "confirm_lost"
    #: A held result whose recorder restarted is in that recorder's (recovered) bag: it counts.
    CONFIRM_FOUND = "confirm_found"
    #: Every cell failed for longer than the outage limit; the run stops.
    OUTAGE_STOP = "outage_stop"
    #: A remote cell's robot bridge was found for the first time.
    BRIDGE_FOUND = "bridge_found"
    #: A remote cell's robot bridge that had gone is back.
    BRIDGE_BACK = "bridge_back"
    #: A remote cell's robot bridge is no longer reachable.
    BRIDGE_GONE = "bridge_gone"


def plain_cell_name(cell: str) -> str:
    """A cell as the log names it by default: its namespace, ``/`` for the root one."""
    return cell or "/"


@dataclass(frozen=True)
class Notice:
    """One event for the operator; only the fields its :attr:`kind` uses are set."""

    kind: NoticeKind
    #: The cell's namespace ('' = the scheduler's own) for the CELL_* and BRIDGE_* kinds.
    cell: str = ""
    #: The trial for TRIAL_SET_ASIDE and the CONFIRM_* kinds.
    trial_id: int = -1
    #: CELL_*: failed attempts of the cell in a row; TRIAL_SET_ASIDE: aborts of the trial.
    failures: int = 0
    #: CELL_FAILING: the last failure; TRIAL_SET_ASIDE: the last abort's detail;
    #: CONFIRM_LOST: why the result counts as lost.
    reason: str = ""
    #: CONFIRM_*: the held result's outcome name.
    outcome: str = ""
    #: CELL_BACK: seconds since the cell began failing; CONFIRM_*: seconds since the result
    #: came in.
    waited_s: float = math.nan
    #: CELL_FAILING: seconds until the cell's next command.
    retry_in_s: float = math.nan
    #: CELL_FAILING: wall-clock time (seconds since the epoch) of the cell's next command.
    retry_at: float = math.nan
    #: OUTAGE_STOP: the outage limit that every cell exceeded, seconds.
    outage_limit_s: float = math.nan

    def text(self, cell_name: Callable[[str], str] = plain_cell_name) -> str:
        """The line for the operator's log; ``cell_name`` names the cell."""
        cell = cell_name(self.cell)
        if self.kind is NoticeKind.CELL_FAILING:
            retry_at = time.strftime("%H:%M:%S", time.localtime(self.retry_at))
            return (f"cell {cell}: {self.failures} failed attempts in a row (last: "
                    f"{self.reason}); next try at {retry_at} (in {self.retry_in_s:.0f} s)")
        if self.kind is NoticeKind.CELL_BACK:
            return (f"cell {cell} is back after {self.failures} failed attempts "
                    f"({self.waited_s:.0f} s)")
        if self.kind is NoticeKind.TRIAL_SET_ASIDE:
            return (f"trial {self.trial_id} aborted {self.failures} times ({self.reason}); "
                    "set aside for this run (--resume tries it again)")
        if self.kind is NoticeKind.CONFIRM_SLOW:
            return (f"trial {self.trial_id}: waiting {self.waited_s:.0f} s for the recorder to "
                    f"confirm its result ({self.outcome}); the recorder is still running")
        if self.kind is NoticeKind.CONFIRM_FOUND:
            return (f"trial {self.trial_id}: its result ({self.outcome}) is in the bag of the "
                    "recorder that restarted (its confirmation was lost); it counts and does "
                    "not run again")
        if self.kind is NoticeKind.CONFIRM_LOST:
            return (f"trial {self.trial_id}: its result ({self.outcome}) was not confirmed in "
                    f"the bag within {self.waited_s:.0f} s ({self.reason}); it runs again")
        if self.kind is NoticeKind.OUTAGE_STOP:
            return (f"every cell has failed for more than {self.outage_limit_s:g} s "
                    "(--max-outage); stopping")
        if self.kind is NoticeKind.BRIDGE_GONE:
            return f"cell {cell}: robot bridge gone (cell PC down or network cut); waiting for it"
        again = "back" if self.kind is NoticeKind.BRIDGE_BACK else "found"
        return f"cell {cell}: robot bridge {again}; it gets trials"
