"""A recorder that runs but no longer hears a cell: seen from the results it does not write.

ROS-free. With Fast DDS's shared-memory transport (which ROS 2 uses between processes of one PC,
also with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), a process that stalls while its queue
is full (stopped, starved of CPU, swapped out) can have its port given up by the senders: once
it runs again it still flushes its bag and publishes its status, but the messages of those
senders never reach it again. The campaign then sees results come in that the bag never gets.

:class:`RecorderWatch` is fed the results the scheduler received per cell (attempts log times)
and the recorder's own count of each cell's TrialResults on disk (its RecorderStatus). A cell
is *unheard* when at least :data:`UNHEARD_RESULTS` of its results came in more than
``after_s`` ago, after the bag's count of that cell last grew, while the recorder's status
kept coming (a stalled recorder publishes none and is waited for). Only a cell the recorder
has written a result of in this bag counts: a recorder just started may have missed the
results sent before it matched, and the scheduler may send nothing more until they are dealt
with (that is the scheduler's to settle, not a deaf recorder). The run then starts the
recorder again, into the next bag; the scheduler runs again only the trials whose results are
in no bag.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Final

#: Results of a cell not in the bag, each older than ``after_s``, that make the cell unheard
#: (one alone may be a result the recorder missed while it matched the bridge).
UNHEARD_RESULTS: Final = 2
#: Default wait: well above the recorder's flush period and a confirmation's normal delay.
UNHEARD_AFTER_S: Final = 20.0


@dataclass
class RecorderWatch:
    """Tells the cells whose results the running recorder no longer gets.

    Call :meth:`recorder_started` whenever a recorder (re)starts, :meth:`on_status` with the
    recorder's per-cell counts each time its status arrives, and :meth:`unheard` with the
    scheduler's received-result times per cell.
    """

    after_s: float = UNHEARD_AFTER_S
    _since: float = 0.0
    _status_at: float | None = None
    _counts: dict[str, int] = field(default_factory=dict)
    _grew_at: dict[str, float] = field(default_factory=dict)

    def recorder_started(self, now: float) -> None:
        """A new recorder (new bag) from ``now`` (wall clock, as the attempts log)."""
        self._since = now
        self._status_at = None
        self._counts.clear()
        self._grew_at.clear()

    def on_status(self, counts: Mapping[str, int], now: float) -> None:
        """The recorder's status arrived: TrialResults on disk per cell in its bag."""
        self._status_at = now
        for cell, count in counts.items():
            if count != self._counts.get(cell, 0):
                self._counts[cell] = count
                self._grew_at[cell] = now

    def unheard(self, received: Mapping[str, Iterable[float]], now: float) -> list[str]:
        """Cells of ``received`` (times results came in) the recorder does not hear."""
        if self._status_at is None or now - self._status_at > self.after_s / 2:
            return []  # no status lately: a stalled recorder is waited for
        cells = []
        for cell, times in received.items():
            if cell not in self._grew_at:
                continue  # nothing of it written yet in this bag
            start = max(self._since, self._grew_at[cell])
            missing = [t for t in times if t > start and now - t > self.after_s]
            if len(missing) >= UNHEARD_RESULTS:
                cells.append(cell)
        return sorted(cells)


__all__ = ["UNHEARD_AFTER_S", "UNHEARD_RESULTS", "RecorderWatch"]
