"""A fake-robot campaign recorded by the recorder process, read back by rosbags.

Every TrialResult and a sample of wrench messages in the bag are compared field by field with
what a subscriber received from the same publishers during the campaign.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from helpers import same_float
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import TrialResult
from pegimp_ros.campaign.cell import LocalCell
from pegimp_ros.campaign.store import RESULTS_FILE
from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.nodes.common import RELIABLE_QOS

pytestmark = pytest.mark.slow


def test_campaign_bag_holds_what_was_published(tmp_path, ros_context):
    import rclpy
    from rosbags.highlevel import AnyReader

    directory = tmp_path / "recorded"
    bag = directory / "bag"
    watcher = rclpy.create_node("recording_watcher", context=ros_context)
    results = Collector(watcher, TrialResult, "/pegimp/trial_result", RELIABLE_QOS)
    wrenches = Collector(watcher, WrenchStamped, "/pegimp/wrench",
                         QoSProfile(depth=10000, reliability=ReliabilityPolicy.BEST_EFFORT))
    # Created last: the bridge's /diagnostics reaches the watcher only after the bridge has
    # processed the watcher's earlier subscriptions (discovery data arrives in order), so by
    # then the bridge's result publisher has matched the watcher and misses no result.
    diagnostics = Collector(watcher, DiagnosticArray, "/diagnostics", 10)
    with Spinner(ros_context, watcher), LocalCell(directory) as cell:
        recorder = cell.add("recorder", "recorder", {"output_dir": str(bag)})
        bridge = cell.add("bridge", "robot_bridge",
                          {"backend": "sim", "time_scale": 0.02, "wrench_rate_hz": 5.0})
        cell.start(recorder)
        cell.start(bridge)
        assert wait_until(lambda: watcher.count_subscribers("/pegimp/trial_result") >= 2, 30.0), \
            recorder.log_tail()
        assert diagnostics.wait_for(lambda arrays: any(
            "robot connection" in status.name for a in arrays for status in a.status), 60.0)
        scheduler = cell.add("scheduler", "trial_scheduler", {
            "campaign_id": "rec", "pegs": ["square", "triangle"], "design": "uniform",
            "count": 5, "output_dir": str(directory), "command_subscribers": 2})
        cell.start(scheduler)
        assert scheduler.wait(120.0) == 0, scheduler.log_tail()
        assert results.wait_count(10)
    assert recorder.returncode == 0, recorder.log_tail()
    watcher.destroy_node()

    with AnyReader([bag]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        recorded_results = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                            reader.messages(connections=[by_topic["/pegimp/trial_result"]])]
        recorded_wrenches = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                             reader.messages(connections=[by_topic["/pegimp/wrench"]])]
    assert len(recorded_results) == len(results.messages) == 10
    for got, sent in zip(recorded_results, results.messages):
        for name in ("campaign_id", "trial_id", "attempt", "peg", "outcome", "detail", "backend",
                     "wrench_samples"):
            assert getattr(got, name) == getattr(sent, name), name
        for name in ("duration_s", "insertion_depth_m", "final_z_m"):
            assert same_float(getattr(got, name), getattr(sent, name)), name
        for name in PARAMETER_NAMES:
            assert getattr(got.parameters, name) == getattr(sent.parameters, name)
        assert got.peak_wrench.force.z == sent.peak_wrench.force.z
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
            sent.header.stamp.sec, sent.header.stamp.nanosec)
    # The bag agrees with the campaign's own record too, row for row in the order written (a
    # list, not a set: a result recorded or written twice shows).
    with (directory / RESULTS_FILE).open(newline="") as handle:
        rows = [(int(row["trial_id"]), row["outcome"]) for row in csv.DictReader(handle)]
    assert rows == [
        (m.trial_id, ("", "SUCCESS", "PARTIAL", "FAILURE", "ABORTED", "REJECTED")[m.outcome])
        for m in recorded_results]
    assert sorted(trial_id for trial_id, _ in rows) == list(range(10))
    # Wrench: best effort, but at ~250 samples/s nothing should be lost on loopback.
    published = sum(m.wrench_samples for m in results.messages)
    assert len(recorded_wrenches) >= 0.99 * published > 0
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in recorded_wrenches]
    assert len(set(stamps)) == len(stamps), "a wrench sample recorded twice"
    received = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in wrenches.messages}
    common = [m for m in recorded_wrenches
              if (m.header.stamp.sec, m.header.stamp.nanosec) in received]
    assert len(common) >= 0.95 * published
    for got in common[:: max(1, len(common) // 100)]:
        sent = received[(got.header.stamp.sec, got.header.stamp.nanosec)]
        assert got.header.frame_id == sent.header.frame_id == "lbr_tcp"
        for part in ("force", "torque"):
            for axis in "xyz":
                assert getattr(getattr(got.wrench, part), axis) == \
                    getattr(getattr(sent.wrench, part), axis)


def _pegimp(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=240,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def _tree(directory: Path) -> dict[str, float]:
    """Every path under ``directory`` with its modification time."""
    return {str(p.relative_to(directory)): p.stat().st_mtime for p in directory.rglob("*")}


def test_a_finished_campaign_resumed_says_so_and_creates_nothing(tmp_path):
    out = tmp_path / "done"
    base = ["campaign", "--peg", "square", "--design", "uniform", "--count", "3", "--out",
            str(out), "--no-progress", "--no-predictor", "--time-scale", "0.01"]
    first = _pegimp(*base)
    assert first.returncode == 0, first.stderr
    summary = next(line for line in first.stdout.splitlines() if line.startswith("campaign "))
    assert summary.startswith("campaign done (design uniform, backend sim): 3 trials recorded")
    before = _tree(out)
    again = _pegimp(*base, "--resume")
    assert again.returncode == 0, again.stderr
    assert again.stdout.splitlines() == [
        f"campaign done is finished: all 3 trials in {out} have an outcome, nothing to run; "
        f"analyse it with `pegimp analyze {out} --out DIR`"]
    assert _tree(out) == before  # no bag_1, no new log or parameter file


def test_a_start_that_fails_leaves_no_empty_bag(tmp_path):
    """A bridge that dies at its start (the command line refuses this one up front; the run
    still must not leave the bag its recorder had opened)."""
    from pegimp_ros.campaign.cell import CellProcessError
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.run import RunSettings, check_can_start, lock_directory, run_campaign
    from pegimp_ros.nodes.campaign_monitor import CampaignMonitorNode

    directory = tmp_path / "failed"
    config = CampaignConfig(campaign_id="failed", pegs=("square",), design="uniform",
                            output_dir=str(directory), count=3)
    check_can_start(config, resume=False, predictor=False, check_adaptive=lambda _: None)
    settings = RunSettings(
        bridges=(("", {"backend": "replay", "replay_data": str(tmp_path / "nowhere")}),),
        scheduler={}, record=True, progress=False)

    def open_monitor(campaign_id: str) -> CampaignMonitorNode:
        # The recorder has opened its bag before the run sees the bridge die.
        assert wait_until(lambda: (directory / "bag" / "metadata.yaml").exists()
                          or any((directory / "bag").glob("*.mcap")), 60.0)
        return CampaignMonitorNode(campaign_id)

    lock = lock_directory(directory)
    try:
        with pytest.raises(CellProcessError, match="robot_bridge exited"):
            run_campaign(config, settings, lock, open_monitor)
    finally:
        lock.release()
    assert sorted(p.name for p in directory.iterdir()) == [".lock", "logs", "params"]
