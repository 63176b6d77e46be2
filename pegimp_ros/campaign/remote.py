"""Cells on other PCs: which bridges are there, and whether a cell's clock agrees with ours.

ROS-free: the ``trial_scheduler`` node tells :class:`CellPresence` which cells it can reach
on every tick and feeds :class:`ClockSkew` the stamps of messages from each cell with the time
it received them; they return what the operator's log reports (:class:`CellPresence` as
:class:`~pegimp_ros.campaign.notices.Notice` values, :class:`ClockSkew` as lines).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Final

from pegimp_ros.campaign.notices import Notice, NoticeKind

#: Default for the clock-skew warning: a cell's clock this far from the lab's is reported.
DEFAULT_SKEW_WARN_S: Final = 0.5
#: Receive-minus-stamp samples kept per cell; the smallest is the estimate (delays only add).
SKEW_WINDOW: Final = 20
#: Samples needed before a cell's clock is judged.
SKEW_MIN_SAMPLES: Final = 3


class CellPresence:
    """Whether each cell's bridge is reachable now; notices when one appears or goes."""

    def __init__(self, cells: tuple[str, ...]) -> None:
        self.cells = cells
        self._present: dict[str, bool] = {cell: False for cell in cells}
        self._seen_once: set[str] = set()

    def update(self, ready: set[str] | frozenset[str], now: float) -> list[Notice]:
        """The cells ready now; returns a notice for every change since the last call."""
        notices = []
        for cell in self.cells:
            here = cell in ready
            if here == self._present[cell]:
                continue
            self._present[cell] = here
            if here:
                again = cell in self._seen_once
                self._seen_once.add(cell)
                notices.append(Notice(NoticeKind.BRIDGE_BACK if again else NoticeKind.BRIDGE_FOUND,
                                      cell=cell))
            else:
                notices.append(Notice(NoticeKind.BRIDGE_GONE, cell=cell))
        return notices

    def absent(self) -> list[str]:
        """Cells whose bridge is not reachable now."""
        return [cell for cell in self.cells if not self._present[cell]]

    def reason(self, cell: str) -> str:
        return ("robot bridge gone: waiting for it" if cell in self._seen_once
                else "waiting for its robot bridge")


@dataclass
class _CellClock:
    lags: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=SKEW_WINDOW))
    warned: bool = False


class ClockSkew:
    """Estimates each cell's clock offset from message stamps versus receive times.

    ``receive - stamp`` is the transport delay minus the cell clock's lead; delays are never
    negative, so the smallest value of a window estimates the offset (queued messages after a
    network cut only add delay). A cell ahead by more than ``warn_s`` shows at once as a
    negative lag; one behind shows when even its fastest messages arrive late.
    """

    def __init__(self, warn_s: float = DEFAULT_SKEW_WARN_S) -> None:
        self.warn_s = warn_s
        self._cells: dict[str, _CellClock] = {}

    def offset(self, cell: str) -> float:
        """The cell clock's lead over ours, seconds (NaN before enough samples)."""
        clock = self._cells.get(cell)
        if clock is None or len(clock.lags) < SKEW_MIN_SAMPLES:
            return math.nan
        return -min(clock.lags)

    def add(self, cell: str, stamp_s: float, received_s: float) -> str:
        """One message from ``cell``; returns a warning (or an all-clear) line, or ''."""
        if self.warn_s <= 0.0 or stamp_s <= 0.0:
            return ""
        clock = self._cells.setdefault(cell, _CellClock())
        clock.lags.append(received_s - stamp_s)
        offset = self.offset(cell)
        if math.isnan(offset):
            return ""
        name = cell or "/"
        if abs(offset) > self.warn_s and not clock.warned:
            clock.warned = True
            side = "ahead of" if offset > 0 else "behind"
            return (f"cell {name}: its clock is about {abs(offset):.2f} s {side} this PC's "
                    f"(more than {self.warn_s:g} s): bag timestamps of the two PCs do not line "
                    "up; synchronise the clocks (chrony or PTP)")
        if abs(offset) <= self.warn_s / 2 and clock.warned:
            clock.warned = False
            return f"cell {name}: its clock agrees with this PC's again ({offset:+.2f} s)"
        return ""
