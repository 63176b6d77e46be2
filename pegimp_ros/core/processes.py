"""Child processes that do not outlive their parent (Linux ``PR_SET_PDEATHSIG``)."""

from __future__ import annotations

import ctypes
import os
import signal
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
