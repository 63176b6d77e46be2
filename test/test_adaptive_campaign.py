"""``pegimp campaign --design adaptive`` through the real graph on the authors' data.

Real ``pegimp campaign`` processes (scheduler, replay bridges, recorder) on loopback DDS over
the published data (PEGIMP_DATA_DIR); the bag is read back by rosbags. Small budgets keep each
campaign to a few seconds of replayed trials.
"""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosutil import wait_until

from pegimp_ros.campaign.store import (
    RESULTS_FILE,
    TRIALS_FILE,
    ResultRow,
    read_plan,
    read_results,
)
from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.core.paper_data import paper_file, read_paper_file

pytestmark = pytest.mark.slow
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout, env=ENV)


def adaptive(data: Path, out: Path, *extra: str) -> list[str]:
    return ["campaign", "--design", "adaptive", "--backend", "replay", "--replay-data",
            str(data), "--no-predictor", "--no-progress", "--out", str(out), *extra]


def results(out: Path) -> list[ResultRow]:
    return sorted(read_results(out / RESULTS_FILE).values(), key=lambda r: r.trial_id)


def labelled(rows: list[ResultRow]) -> list[ResultRow]:
    return [r for r in rows if r.outcome in ("SUCCESS", "PARTIAL", "FAILURE")]


def proposals(out: Path) -> list[tuple]:
    return [(t.trial_id, t.peg, t.parameters.as_tuple()) for t in read_plan(out / TRIALS_FILE)]


def bag_results(out: Path) -> list[tuple[int, int, int]]:
    """(trial id, attempt, outcome) of every TrialResult in the campaign's bags (rosbags)."""
    from rosbags.highlevel import AnyReader

    found = []
    for bag in sorted(out.glob("bag*")):
        with AnyReader([bag]) as reader:
            connections = [c for c in reader.connections if c.topic.endswith("trial_result")]
            for connection, _, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                found.append((msg.trial_id, msg.attempt, msg.outcome))
    return found


def assert_exactly_once(out: Path) -> list[ResultRow]:
    """Every proposed trial at most once in results.csv and, with its outcome, in the bag."""
    rows = results(out)
    ids = [r.trial_id for r in rows]
    assert len(ids) == len(set(ids))
    plan = {t[0]: t for t in proposals(out)}
    assert set(ids) <= set(plan) and sorted(plan) == list(range(len(plan)))
    for row in rows:
        assert (row.peg, row.parameters.as_tuple()) == plan[row.trial_id][1:]
    in_bag = collections.Counter(trial_id for trial_id, _, _ in bag_results(out))
    assert set(in_bag) >= set(ids), f"results missing from the bag: {set(ids) - set(in_bag)}"
    assert all(in_bag[trial_id] == 1 for trial_id in ids), in_bag
    return rows


def test_budget_is_never_exceeded_and_every_trial_is_recorded_once(paper_data_dir, tmp_path):
    out = tmp_path / "budget"
    done = run_cli(*adaptive(paper_data_dir, out, "--peg", "square", "--pool", "replay",
                             "--budget", "12", "--batch", "3", "--cells", "2", "--seed", "4"))
    assert done.returncode == 0, done.stdout + done.stderr
    rows = assert_exactly_once(out)
    assert len(labelled(rows)) == 12 and len(proposals(out)) == 12
    assert "bag check: every trial of this run is in the bag" in done.stdout
    # Every proposal is one of the peg's recorded sets, and the replayed outcome is the recorded.
    data = read_paper_file(paper_file(paper_data_dir, "square"), "square")
    recorded = collections.defaultdict(list)
    for row, s, p in zip(data.x.tolist(), data.success, data.partial):
        recorded[tuple(row)].append("SUCCESS" if s else "PARTIAL" if p else "FAILURE")
    assert all(r.parameters.as_tuple() in recorded for r in rows)
    assert all(recorded[r.parameters.as_tuple()][0] == r.outcome for r in rows
               if len(recorded[r.parameters.as_tuple()]) == 1)
    assert {r.cell for r in rows} == {"/cell1", "/cell2"}
    log = (out / "logs" / "trial_scheduler.log").read_text()
    assert "budget of 12 trials used" in log


def test_target_stops_at_k_verified_successes(paper_data_dir, tmp_path):
    out = tmp_path / "target"
    done = run_cli(*adaptive(paper_data_dir, out, "--peg", "square", "--pool", "replay",
                             "--target-successes", "2", "--budget", "150", "--seed", "1"))
    assert done.returncode == 0, done.stdout + done.stderr
    rows = assert_exactly_once(out)
    outcomes = [r.outcome for r in rows]
    # One cell, one set per model update: the campaign stops at the trial of the second success.
    assert outcomes.count("SUCCESS") == 2 and outcomes[-1] == "SUCCESS"
    assert len(rows) < 150 and len(proposals(out)) == len(rows)
    assert "2 verified successes reached the target 2" in \
        (out / "logs" / "trial_scheduler.log").read_text()
    # Resumed with the target already reached: nothing more is proposed or run.
    again = run_cli(*adaptive(paper_data_dir, out, "--peg", "square", "--pool", "replay",
                              "--target-successes", "2", "--budget", "150", "--seed", "1",
                              "--resume"))
    assert again.returncode == 0, again.stdout + again.stderr
    assert results(out) == rows and len(proposals(out)) == len(rows)


def test_sigkill_then_resume_proposes_what_an_uninterrupted_run_does(paper_data_dir, tmp_path):
    options = ["--peg", "hexagon", "--pool", "replay", "--budget", "24", "--seed", "7",
               "--time-scale", "0.01"]
    reference = tmp_path / "reference"
    done = run_cli(*adaptive(paper_data_dir, reference, *options))
    assert done.returncode == 0, done.stdout + done.stderr
    out = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-m", "pegimp_ros.cli.main",
                                *adaptive(paper_data_dir, out, *options)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        assert wait_until(lambda: (out / RESULTS_FILE).exists() and len(results(out)) >= 9,
                          180.0)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    killed_with = len(results(out))
    assert 9 <= killed_with < 24, "the kill came after the campaign had finished"
    time.sleep(3.0)  # the nodes end once the CLI is gone
    resumed = run_cli(*adaptive(paper_data_dir, out, *options, "--resume"))
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert_exactly_once(out)
    assert proposals(out) == proposals(reference)
    assert [(r.trial_id, r.outcome) for r in results(out)] == \
        [(r.trial_id, r.outcome) for r in results(reference)]


def test_rejected_sets_do_not_count_toward_the_budget(paper_data_dir, tmp_path):
    x = read_paper_file(paper_file(paper_data_dir, "square"), "square").x
    recorded = x[np.random.default_rng(3).choice(len(x), 6, replace=False)]
    unrecorded = recorded[:4].copy()
    unrecorded[:, 0] = unrecorded[:, 0] + 7.0  # k_x off the recorded grid: not in the data
    assert not any((x == row).all(axis=1).any() for row in unrecorded)
    pool = tmp_path / "pool.csv"
    names = ",".join(PARAMETER_NAMES)
    pool.write_text(names + "\n" + "".join(",".join(f"{v:g}" for v in row) + "\n"
                                           for row in np.vstack([recorded, unrecorded])))
    out = tmp_path / "rejected"
    done = run_cli(*adaptive(paper_data_dir, out, "--peg", "square", "--pool", str(pool),
                             "--budget", "8", "--seed", "2"))
    assert done.returncode == 0, done.stdout + done.stderr
    rows = assert_exactly_once(out)
    rejected = [r for r in rows if r.outcome == "REJECTED"]
    assert len(rejected) == 4 and all("not in the replay data" in r.detail for r in rejected)
    # Counted as trials, the rejections would have ended the campaign at the budget of 8 rows;
    # they do not count, so every pool set was proposed and the six recorded ones ran.
    assert len(labelled(rows)) == 6 and len(rows) == 10 and len(proposals(out)) == 10
    assert "every set of the pool was tried or rejected" in \
        (out / "logs" / "trial_scheduler.log").read_text()


def test_argument_errors_are_one_line_and_leave_nothing(paper_data_dir, tmp_path):
    out = tmp_path / "never"
    cases = [
        (adaptive(paper_data_dir, out, "--peg", "square", "--pool", "replay"),
         "needs --target-successes K and/or --budget N"),
        (adaptive(paper_data_dir, out, "--peg", "square", "--budget", "0"),
         "argument --budget: must be within [1, "),
        (["campaign", "--peg", "square", "--budget", "5", "--no-predictor", "--out", str(out)],
         "--budget is an option of the adaptive design; add --design adaptive"),
        (["campaign", "--peg", "square", "--design", "adaptive", "--pool", "replay",
          "--budget", "5", "--out", str(out)], "--pool replay needs --backend replay"),
        (adaptive(paper_data_dir, out, "--peg", "square", "--budget", "5", "--prior",
                  str(tmp_path / "no_model")), "no such model directory"),
        (adaptive(paper_data_dir, out, "--peg", "square", "--budget", "5", "--prior",
                  str(tmp_path)), "card.yaml missing"),
        (adaptive(paper_data_dir, out, "--peg", "square", "--budget", "5", "--pool",
                  str(tmp_path / "nothing.csv")), "no such design file"),
    ]
    for args, message in cases:
        got = run_cli(*args, timeout=60.0)
        assert got.returncode == 2, (args, got.stdout, got.stderr)
        assert message in got.stderr and len(got.stderr.strip().splitlines()) == 1, got.stderr
    assert not out.exists()
