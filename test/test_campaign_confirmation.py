"""`pegimp campaign` under load: a trial runs again only when its result is in no bag.

Real processes, loopback DDS, CPU burners on every core, real SIGSTOP/SIGKILL/SIGINT; the bags
are read back with the independent ``rosbags`` library.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from rosutil import wait_until

from pegimp_ros.campaign.store import ATTEMPTS_FILE, RESULTS_FILE, read_attempt_rows, read_results
from pegimp_ros.records.bags import pegimp_typestore

pytestmark = pytest.mark.slow
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
FINAL = {1, 2, 3}  # SUCCESS, PARTIAL, FAILURE


@contextlib.contextmanager
def cpu_burners() -> Iterator[None]:
    """A busy loop on every core for the block's duration (killed at its end)."""
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
               for _ in range(os.cpu_count() or 2)]
    try:
        yield
    finally:
        for burner in burners:
            burner.kill()
        for burner in burners:
            burner.wait()


def campaign(out: Path, count: int, cells: int) -> subprocess.Popen[str]:
    """A full-speed campaign with a dense wrench stream (the recorder's load)."""
    return subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square",
         "--count", str(count), "--cells", str(cells), "--out", str(out), "--no-progress",
         "--no-predictor", "--time-scale", "0", "--wrench-rate-hz", "100"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)


def recorder_pid(out: Path) -> int:
    marker = str(out / "params" / "recorder.yaml")
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                if marker in (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode():
                    return int(entry.name)
    raise AssertionError("no recorder process")


def attempts_made(out: Path) -> int:
    path = out / ATTEMPTS_FILE
    return max(0, len(path.read_text().splitlines()) - 1) if path.exists() else 0


def bag_messages(out: Path) -> dict[str, list[tuple[int, int, int]]]:
    """(trial id, attempt, outcome) of every TrialCommand and TrialResult in the campaign's
    bags, by kind ('trial_command', 'trial_result'), read with rosbags."""
    from rosbags.highlevel import AnyReader

    found: dict[str, list[tuple[int, int, int]]] = collections.defaultdict(list)
    bags = sorted(p for p in out.glob("bag*") if p.is_dir())
    with AnyReader(bags, default_typestore=pegimp_typestore()) as reader:
        connections = [c for c in reader.connections
                       if c.topic.endswith(("/trial_command", "/trial_result"))]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            found[connection.topic.rsplit("/", 1)[1]].append(
                (msg.trial_id, msg.attempt, getattr(msg, "outcome", 0)))
    return found


def finish(process: subprocess.Popen[str], timeout_s: float = 300.0) -> str:
    """The campaign's output once it ended; past ``timeout_s`` it is killed and the test
    fails with the end of its output (what it was waiting for)."""
    try:
        output, _ = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
        raise AssertionError(f"the campaign did not end within {timeout_s:.0f} s; its output "
                             f"ended:\n{output[-3000:]}") from None
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return output


def test_a_starved_recorder_under_load_runs_again_only_what_no_bag_has(tmp_path):
    """Two cells at full speed beside CPU burners; the recorder starved of CPU for 12 s (past
    the 10 s confirmation timeout). Late confirmations are waited for: a trial runs again only
    when its result is in no bag. If the stall left the recorder deaf to a cell (Fast DDS
    shared memory), it is started again and only the results it never got are run again."""
    out = tmp_path / "loaded"
    stopped: list[int] = []
    with cpu_burners():
        process = campaign(out, 200, 2)
        try:
            assert wait_until(lambda: len(read_results(out / RESULTS_FILE)) >= 40, 180.0)
            stopped.append(recorder_pid(out))
            os.kill(stopped[0], signal.SIGSTOP)
            time.sleep(12.0)
            os.kill(stopped.pop(), signal.SIGCONT)
            output = finish(process)
        finally:
            for pid in stopped:
                os.kill(pid, signal.SIGCONT)
            if process.poll() is None:
                process.kill()
                process.wait()
    assert process.returncode == 0, output[-3000:]
    ids = [int(line.split(",")[0]) for line in (out / RESULTS_FILE).read_text().splitlines()[1:]]
    assert sorted(ids) == list(range(200))  # each trial once in results.csv
    attempts = read_attempt_rows(out / ATTEMPTS_FILE)
    first_final: dict[int, int] = {}
    for row in sorted(attempts, key=lambda a: (a.trial_id, a.attempt)):
        if row.outcome in ("SUCCESS", "PARTIAL", "FAILURE"):
            first_final.setdefault(row.trial_id, row.attempt)
    results = bag_messages(out)["trial_result"]
    recorded = {(t, a) for t, a, o in results if o in FINAL}
    rerun = {a.trial_id for a in attempts if a.attempt > first_final.get(a.trial_id, 1 << 30)}
    for trial_id, attempt in first_final.items():
        assert (trial_id in rerun) == ((trial_id, attempt) not in recorded), trial_id
    in_bag = collections.Counter(t for t, _, o in results if o in FINAL)
    assert sorted(in_bag) == list(range(200)) and max(in_bag.values()) == 1  # once in a bag
    restarted = "no longer hears them" in output
    print(f"recorder started again: {restarted}; trials run again: {len(rerun)}")
    if restarted:
        assert (out / "bag_1").is_dir() and f"re-runs: {len(rerun)}" in output
    else:  # the recorder heard everything: every late confirmation was waited for
        assert not rerun and "re-runs: 0" in output
        assert "it runs again" not in (out / "logs" / "trial_scheduler.log").read_text()


def test_a_recorder_killed_with_unflushed_results_reruns_exactly_those(tmp_path):
    """The recorder is frozen, results pile up in its queue, then it is killed: the campaign
    starts another into bag_1 and runs again the trials whose results no bag holds, and only
    those."""
    out = tmp_path / "killed"
    frozen: list[int] = []
    process = campaign(out, 60, 2)
    try:
        assert wait_until(lambda: len(read_results(out / RESULTS_FILE)) >= 10, 120.0)
        frozen.append(recorder_pid(out))
        os.kill(frozen[0], signal.SIGSTOP)
        before = attempts_made(out)
        assert wait_until(lambda: attempts_made(out) >= before + 6, 60.0)
        os.kill(frozen[0], signal.SIGKILL)
        os.kill(frozen.pop(), signal.SIGCONT)
        output = finish(process)
    finally:
        for pid in frozen:
            os.kill(pid, signal.SIGKILL)
            os.kill(pid, signal.SIGCONT)
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, output[-3000:]
    assert (out / "bag_1").is_dir()
    rows = read_results(out / RESULTS_FILE)
    assert sorted(rows) == list(range(60))
    attempts = read_attempt_rows(out / ATTEMPTS_FILE)
    first_final = {}
    for row in sorted(attempts, key=lambda a: (a.trial_id, a.attempt)):
        if row.outcome in ("SUCCESS", "PARTIAL", "FAILURE"):
            first_final.setdefault(row.trial_id, row.attempt)
    rerun = {a.trial_id for a in attempts if a.attempt > first_final.get(a.trial_id, 1 << 30)}
    results = bag_messages(out)["trial_result"]
    recorded = {(t, a) for t, a, o in results if o in FINAL}
    assert rerun, "the killed recorder lost no result: nothing shows the re-run rule"
    for trial_id, attempt in first_final.items():
        # Run again exactly when the first final result is in no bag.
        assert (trial_id in rerun) == ((trial_id, attempt) not in recorded), trial_id
    assert all(any(t == trial_id for t, _ in recorded) for trial_id in rows)
    assert (f"re-runs: {len(rerun)} trial" in output
            and "the recorder restarted 1 time without it" in output), output[-2000:]


def test_an_interrupted_loaded_campaign_has_every_command_in_its_bag(tmp_path):
    """Ctrl-C while three cells run at full speed beside CPU burners: the bag holds one
    TrialCommand per attempt the run made (attempts.csv) and a TrialResult for each that got
    one."""
    out = tmp_path / "interrupted"
    with cpu_burners():
        process = campaign(out, 300, 3)
        try:
            assert wait_until(lambda: attempts_made(out) >= 100, 180.0)
            process.send_signal(signal.SIGINT)
            output = finish(process, 60.0)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    assert process.returncode == 130, output[-3000:]
    rows = read_attempt_rows(out / ATTEMPTS_FILE)
    attempts = sorted((a.trial_id, a.attempt) for a in rows)
    answered = sorted((a.trial_id, a.attempt) for a in rows if a.result_received)
    found = bag_messages(out)
    commands = sorted((t, a) for t, a, _ in found["trial_command"])
    results = sorted((t, a) for t, a, _ in found["trial_result"])
    print(f"{len(attempts)} attempts ({len(answered)} with a result); bag: {len(commands)} "
          f"commands, {len(results)} results")
    assert len(commands) == len(attempts) and len(results) == len(answered)
    assert commands == attempts and results == answered
    assert "the bag does not match" not in output
