"""Child processes that do not outlive their parent (Linux ``PR_SET_PDEATHSIG``)."""

from __future__ import annotations

import ctypes
import os
import signal
import time
from typing import Final

_PR_SET_PDEATHSIG: Final = 1


def die_with_parent(parent_pid: int) -> None:
    """In a child process: SIGTERM when the parent dies (and now, if it already has).

    Call it first thing in the child (``preexec_fn``, a pool initializer); ``parent_pid`` is
    the parent's PID as the parent saw it, to close the race with a parent that died before.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: callers keep their own second line of defence
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)


class StopFlag:
    """A stop request that a signal handler may set, and the main thread may wait on.

    ``threading.Event.set()`` in a handler can deadlock: the handler runs in the main thread,
    which may hold the event's lock inside its own ``wait()`` (seen: ``pegimp fake-fri`` left
    running after its campaign was killed). Here ``set`` only writes an attribute and ``wait``
    polls it with ``time.sleep``, which a signal interrupts.
    """

    def __init__(self, poll_s: float = 0.02) -> None:
        self._requested = False
        self._poll_s = poll_s

    def set(self) -> None:
        self._requested = True

    def is_set(self) -> bool:
        return self._requested

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the request; True once it is set."""
        end = time.monotonic() + max(0.0, timeout_s)
        while not self._requested:
            left = end - time.monotonic()
            if left <= 0.0:
                break
            time.sleep(min(self._poll_s, left))
        return self._requested
