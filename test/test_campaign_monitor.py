"""The campaign command's monitor node on loopback DDS: the recorder's counts from a real
recorder node's RecorderStatus (checked against the bag, read back by rosbags), who listens,
and the campaign's progress."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
from rosbags.highlevel import AnyReader
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import CampaignStatus, RecorderStatus, TrialCommand, TrialResult
from pegimp_ros.campaign.run import ProgressView
from pegimp_ros.nodes.campaign_monitor import CampaignMonitorNode
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    LATCHED_QOS,
    RECORDER_STATUS_TOPIC,
    RELIABLE_QOS,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
)


@pytest.fixture
def monitor():
    node = CampaignMonitorNode("watched")
    try:
        yield node
    finally:
        node.close()


def spin_until(monitor: CampaignMonitorNode, condition: Callable[[], bool],
               timeout_s: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        monitor.spin(0.05)
    return True


def test_monitor_counts_what_the_recorder_has_on_disk(tmp_path, ros_context):
    import rclpy
    from rclpy.parameter import Parameter

    from pegimp_ros.nodes.recorder import RecorderNode

    bag = tmp_path / "bag"
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("output_dir", value=str(bag)), Parameter("discovery_period_s", value=0.1),
        Parameter("flush_period_s", value=0.2)])
    bridge = rclpy.create_node("fake_bridge", context=ros_context)
    results = bridge.create_publisher(TrialResult, "/" + TRIAL_RESULT_TOPIC, RELIABLE_QOS)
    statuses = Collector(bridge, RecorderStatus, "/" + RECORDER_STATUS_TOPIC, LATCHED_QOS)
    try:
        with Spinner(ros_context, recorder, bridge):
            assert wait_until(lambda: results.get_subscription_count() >= 1, 30.0)
            for trial_id in range(3):
                results.publish(TrialResult(campaign_id="watched", trial_id=trial_id, attempt=1))
            # A monitor that starts later still gets the latched status, and a new one per flush.
            later = CampaignMonitorNode("watched")
            try:
                assert spin_until(later, lambda: later.recorded_results(bag) == 3)
                assert later.recorded_results(tmp_path / "other_bag") == 0
            finally:
                later.close()
            recorder.close()
            assert statuses.wait_for(lambda m: any(s.closed for s in m), 10.0)
    finally:
        recorder.destroy_node()
        bridge.destroy_node()
    final = next(s for s in statuses.messages if s.closed)
    with AnyReader([bag]) as reader:
        in_bag = {c.topic: c.msgcount for c in reader.connections}
    assert final.output_dir == str(bag)
    assert final.trial_results == in_bag["/" + TRIAL_RESULT_TOPIC] == 3
    assert {t: n for t, n in zip(final.topics, final.topic_counts) if n} == {
        t: n for t, n in in_bag.items() if n}
    assert final.flushed_messages == sum(in_bag.values())
    counts = [s.trial_results for s in statuses.messages]
    assert counts == sorted(counts)  # what is on disk only grows


def test_monitor_knows_who_listens_and_the_progress(ros_context, monitor):
    import rclpy

    peer = rclpy.create_node("campaign_peer", context=ros_context)
    try:
        with Spinner(ros_context, peer):
            assert not spin_until(monitor, lambda: monitor.listening([""], results_too=False),
                                  0.5)
            peer.create_subscription(TrialCommand, "/cell1/" + TRIAL_COMMAND_TOPIC,
                                     lambda _: None, RELIABLE_QOS)
            assert spin_until(monitor, lambda: monitor.listening(["/cell1"], results_too=False))
            assert not monitor.listening(["/cell1"], results_too=True)  # no recorder yet
            assert not monitor.listening(["/cell1", "/cell2"], results_too=False)
            peer.create_subscription(TrialResult, "/cell1/" + TRIAL_RESULT_TOPIC,
                                     lambda _: None, RELIABLE_QOS)
            assert spin_until(monitor, lambda: monitor.listening(["/cell1"], results_too=True))

            status = peer.create_publisher(CampaignStatus, "/" + CAMPAIGN_STATUS_TOPIC,
                                           LATCHED_QOS)
            status.publish(CampaignStatus(campaign_id="another", trials_total=99))
            status.publish(CampaignStatus(
                campaign_id="watched", trials_total=10, trials_done=4, success_rate=0.5,
                waiting_cells=["/cell2"], waiting_reasons=["cell2: robot unreachable"]))
            assert spin_until(monitor, lambda: monitor.progress() is not None)
            assert monitor.progress() == ProgressView(10, 4, 0.5, ("cell2: robot unreachable",))
    finally:
        peer.destroy_node()
