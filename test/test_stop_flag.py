"""StopFlag: the stop request set from signal handlers (fake-fri, fake-sunrise, pegimp cell).

A ``threading.Event`` set from a handler while the main thread is inside its ``wait()`` blocks
on the event's own lock; a storm of signals then nests handlers until the process dies of a
RecursionError or hangs (seen with ``pegimp fake-fri`` left behind a killed campaign). The
test sends a real signal storm to a real process waiting on the flag."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from pegimp_ros.core.processes import StopFlag

#: The child counts exactly 3000 handled signals: the 3000th handler itself ignores SIGTERM
#: from then on (a handler that was already due returns without counting), so no signal is
#: handled between the loop's end and the switch to SIG_IGN. No bytecode between the check and
#: the count of a handler lets another handler in.
CHILD = r'''
import signal, sys
from pegimp_ros.core.processes import StopFlag
flag = StopFlag(poll_s=0.0001)
count = [0]
late = [0]
def handler(*_):
    if count[0] >= 3000:
        late[0] += 1
        return
    count[0] += 1
    if count[0] == 3000:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)   # the storm may still be arriving
    flag.set()
signal.signal(signal.SIGTERM, handler)
print("ready", flush=True)
while count[0] < 3000:
    flag.wait(0.0001)
print("ended", count[0], flush=True)
print("late", late[0], file=sys.stderr, flush=True)
'''


def test_wait_times_out_unset_and_returns_once_set() -> None:
    flag = StopFlag()
    started = time.monotonic()
    assert flag.wait(0.05) is False and time.monotonic() - started >= 0.05
    flag.set()
    assert flag.is_set() and flag.wait(10.0) is True


def test_a_process_waiting_on_the_flag_survives_a_signal_storm() -> None:
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline() == "ready\n"
        deadline = time.monotonic() + 30.0
        while child.poll() is None and time.monotonic() < deadline:
            try:
                os.kill(child.pid, signal.SIGTERM)
            except ProcessLookupError:
                break
            time.sleep(0.0002)
        out, err = child.communicate(timeout=10.0)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 0 and out.strip() == "ended 3000", (child.returncode, out, err)
