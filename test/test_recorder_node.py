"""The recorder on loopback DDS: real publishers, real bags read back by rosbags."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rosbags.highlevel import AnyReader

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable
PEGIMP = [PYTHON, "-c", "import sys; from pegimp_ros.cli.main import main; sys.exit(main())"]


def _spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float,
                what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        executor.spin_once(timeout_sec=0.02)


def _assert_same(published: Any, recorded: Any, path: str = "msg") -> None:
    """Compare an rclpy message with a rosbags-decoded one, field by field."""
    if hasattr(published, "get_fields_and_field_types"):
        for name in published.get_fields_and_field_types():
            _assert_same(getattr(published, name), getattr(recorded, name), f"{path}.{name}")
    elif isinstance(published, (list, tuple)) or type(published).__name__ == "array":
        assert len(published) == len(recorded), path
        for i, (a, b) in enumerate(zip(published, recorded)):
            _assert_same(a, b, f"{path}[{i}]")
    else:
        assert published == recorded, f"{path}: {published!r} != {recorded!r}"


def _read(bag: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return out


@pytest.fixture
def executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    try:
        yield executor
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=2.0)


def _recorder(ros_context, executor, output_dir: Path, **parameters: Any):
    from rclpy.parameter import Parameter

    from pegimp_ros.nodes.recorder import RecorderNode

    overrides = [Parameter("output_dir", value=str(output_dir)),
                 Parameter("discovery_period_s", value=0.1),
                 Parameter("flush_period_s", value=0.2)]
    overrides += [Parameter(k, value=v) for k, v in parameters.items()]
    node = RecorderNode(context=ros_context, parameter_overrides=overrides)
    executor.add_node(node)
    return node


def test_records_every_field_latched_namespaced_and_late_topics(ros_context, executor,
                                                                tmp_path: Path) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from pegimp_msgs.msg import CampaignStatus, TrialResult

    pub = Node("test_publisher", context=ros_context)
    executor.add_node(pub)
    latched = pub.create_publisher(CampaignStatus, "/pegimp/campaign_status", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    status = CampaignStatus(campaign_id="c-7", design="paper", trials_total=12, trials_done=3)
    latched.publish(status)  # before the recorder exists: only transient-local delivers it
    results = pub.create_publisher(TrialResult, "/pegimp/trial_result", 100)
    wrench = pub.create_publisher(WrenchStamped, "/cell1/pegimp/wrench", qos_profile_sensor_data)
    ignored = pub.create_publisher(WrenchStamped, "/other/wrench", 10)

    recorder = _recorder(ros_context, executor, tmp_path / "bag")
    wanted = {"/pegimp/campaign_status", "/pegimp/trial_result", "/cell1/pegimp/wrench"}
    _spin_until(executor, lambda: wanted <= set(recorder.recorded_topics), 10, "subscriptions")
    _spin_until(executor, lambda: results.get_subscription_count() > 0
                and wrench.get_subscription_count() > 0, 10, "matching")

    sent_results, sent_wrenches = [], []
    for i in range(20):
        msg = TrialResult(campaign_id="c-7", trial_id=i, attempt=1, peg="hexagon",
                          outcome=TrialResult.SUCCESS if i % 2 else TrialResult.FAILURE,
                          detail=f"trial {i} ✓", duration_s=1.5 + i, insertion_depth_m=0.01 * i,
                          backend="sim", final_z_m=-0.2 - i * 1e-3, wrench_samples=100 + i)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + i, 17 * i
        msg.header.frame_id = "task"
        msg.parameters.k_x, msg.parameters.zeta_r = 100.0 + i, 0.5
        msg.peak_wrench.force.z = -12.5 * i
        results.publish(msg)
        sent_results.append(msg)
        executor.spin_once(timeout_sec=0.001)
    for i in range(50):
        msg = WrenchStamped()
        msg.header.frame_id = "tool0"
        msg.header.stamp.sec = i
        msg.wrench.force.x, msg.wrench.torque.z = float(i), -0.25 * i
        wrench.publish(msg)
        sent_wrenches.append(msg)
        executor.spin_once(timeout_sec=0.002)
    ignored.publish(WrenchStamped())

    late = pub.create_publisher(WrenchStamped, "/pegimp/late", 10)
    _spin_until(executor, lambda: late.get_subscription_count() > 0, 10, "late topic")
    late_msg = WrenchStamped()
    late_msg.wrench.force.y = 42.0
    late.publish(late_msg)

    def done() -> bool:
        counts = recorder.counts
        return (counts.get("/pegimp/trial_result", 0) >= 20
                and counts.get("/cell1/pegimp/wrench", 0) >= 50
                and counts.get("/pegimp/late", 0) >= 1
                and counts.get("/pegimp/campaign_status", 0) >= 1)

    _spin_until(executor, done, 10, f"messages (have {recorder.counts})")
    executor.remove_node(recorder)
    recorder.destroy_node()  # finishes the bag

    messages = _read(tmp_path / "bag")
    assert "/other/wrench" not in messages
    assert len(messages["/pegimp/trial_result"]) == 20
    for sent, got in zip(sent_results, messages["/pegimp/trial_result"]):
        _assert_same(sent, got)
    assert len(messages["/cell1/pegimp/wrench"]) == 50
    for sent, got in zip(sent_wrenches, messages["/cell1/pegimp/wrench"]):
        _assert_same(sent, got)
    _assert_same(status, messages["/pegimp/campaign_status"][0])
    _assert_same(late_msg, messages["/pegimp/late"][0])

    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / "bag") as reader:  # directory mode: metadata.yaml + channel QoS
        by_topic = {c.topic: c for c in reader.connections}
        assert sum(1 for _ in reader.messages()) == reader.message_count
    qos = by_topic["/pegimp/campaign_status"].ext.offered_qos_profiles[0]
    assert qos.durability.name == "TRANSIENT_LOCAL" and qos.reliability.name == "RELIABLE"
    assert by_topic["/cell1/pegimp/wrench"].ext.offered_qos_profiles[0].reliability.name == (
        "BEST_EFFORT")


def test_recorder_refuses_existing_output_directory(ros_context, tmp_path: Path,
                                                    capfd: pytest.CaptureFixture[str]) -> None:
    from rclpy.parameter import Parameter

    from pegimp_ros.bag import BagExistsError
    from pegimp_ros.nodes.recorder import RecorderNode, main

    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("precious")
    with pytest.raises(BagExistsError, match="never overwritten"):
        RecorderNode(context=ros_context,
                     parameter_overrides=[Parameter("output_dir", value=str(tmp_path / "old"))])
    assert main(["recorder", "--ros-args", "-p", f"output_dir:={tmp_path / 'old'}"]) == 2
    assert "exists already" in capfd.readouterr().err
    assert sorted(p.name for p in (tmp_path / "old").iterdir()) == ["keep.txt"]


def test_play_into_a_second_recorder_gives_the_same_messages(ros_context, executor,
                                                             tmp_path: Path) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag import BagWriter, QosProfile

    original = tmp_path / "original"
    sent: list[tuple[str, bytes]] = []
    with BagWriter(original) as bag:
        bag.add_topic("/pegimp/wrench", "geometry_msgs/msg/WrenchStamped", [QosProfile()])
        bag.add_topic("/pegimp/trial_result", "pegimp_msgs/msg/TrialResult", [QosProfile()])
        t0 = 1_000_000_000_000
        for i in range(60):
            msg = WrenchStamped()
            msg.wrench.force.x = float(i)
            data = serialize_message(msg)
            bag.write("/pegimp/wrench", data, t0 + i * 5_000_000)
            sent.append(("/pegimp/wrench", data))
            if i % 20 == 19:
                result = TrialResult(trial_id=i, peg="square", outcome=TrialResult.PARTIAL)
                data = serialize_message(result)
                bag.write("/pegimp/trial_result", data, t0 + i * 5_000_000 + 1)
                sent.append(("/pegimp/trial_result", data))

    recorder = _recorder(ros_context, executor, tmp_path / "copy")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    player = subprocess.Popen(
        [*PEGIMP, "bag", "play", str(original),
         "--wait-for-subscribers", "15"], env=env, cwd=REPO,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _spin_until(executor, lambda: player.poll() is not None, 30, "the player to finish")
        out, err = player.communicate(timeout=5)
        assert player.returncode == 0, err
        # Count the played topics only: the recorder also records its own /diagnostics.
        _spin_until(executor, lambda: sum(n for topic, n in recorder.counts.items()
                                          if topic.startswith("/pegimp/")) >= len(sent),
                    10, f"played messages (have {recorder.counts})")
    finally:
        if player.poll() is None:
            player.kill()
            player.wait(timeout=5)
    assert "played 63 messages" in out
    executor.remove_node(recorder)
    recorder.destroy_node()

    got: list[tuple[str, bytes]] = []
    with AnyReader([tmp_path / "copy"]) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic.startswith("/pegimp/"):
                got.append((connection.topic, bytes(raw)))
    assert sorted(got) == sorted(sent)
    for topic in ("/pegimp/wrench", "/pegimp/trial_result"):
        assert [d for t, d in got if t == topic] == [d for t, d in sent if t == topic]


def test_sigterm_writes_every_received_message_into_the_bag(ros_context,
                                                            tmp_path: Path) -> None:
    """N known results reach the recorder process, none of them flushed yet (flush period 60 s);
    SIGTERM then finishes the bag with all N, in order, read back by rosbags."""
    import signal
    import threading

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Reader

    from pegimp_msgs.msg import TrialResult

    count = 25
    bag = tmp_path / "terminated"
    node = rclpy.create_node("sigterm_publisher", context=ros_context)
    publisher = node.create_publisher(TrialResult, "/pegimp/trial_result", QoSProfile(
        depth=count, reliability=ReliabilityPolicy.RELIABLE))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    process = subprocess.Popen(
        [*PEGIMP, "run", "recorder", "--ros-args", "-p", f"output_dir:={bag}",
         "-p", "flush_period_s:=60.0", "-p", "status_period_s:=0.1",
         "-p", "discovery_period_s:=0.1"], env=env, cwd=REPO,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log: list[str] = []
    assert process.stderr is not None
    pump = threading.Thread(target=lambda: log.extend(iter(process.stderr.readline, "")),
                            daemon=True)
    pump.start()

    def wait_for(condition: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + 30.0
        while not condition():
            assert process.poll() is None, "".join(log)
            assert time.monotonic() < deadline, f"no {what}: {''.join(log)}"
            time.sleep(0.05)

    try:
        wait_for(lambda: publisher.get_subscription_count() > 0, "recorder subscription")
        for i in range(count):
            publisher.publish(TrialResult(campaign_id="term", trial_id=i, attempt=1,
                                          peg="square", detail=f"result {i} of {count}"))
        # Proof that all N arrived (the recorder logs its counts every 0.1 s).
        wait_for(lambda: f"/pegimp/trial_result: {count}" in "".join(log), f"{count} received")
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=20)
        pump.join(10.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
        node.destroy_node()
    err = "".join(log)
    assert process.returncode == 0, err
    assert "bag written" in err and "Traceback" not in err
    recorded = _read(bag).get("/pegimp/trial_result", [])
    assert [(m.trial_id, m.detail) for m in recorded] == [
        (i, f"result {i} of {count}") for i in range(count)]
    with Reader(bag) as reader:
        assert reader.message_count == sum(1 for _ in reader.messages())


def test_late_publisher_with_incompatible_qos_is_recorded_and_reported(
        ros_context, executor, tmp_path: Path) -> None:
    """A best-effort (or volatile) publisher joining a reliable (latched) topic is recorded."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    pub = Node("qos_publisher", context=ros_context)
    executor.add_node(pub)
    diagnostics: list[Any] = []
    pub.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    reliable = pub.create_publisher(WrenchStamped, "/pegimp/mixed", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    recorder = _recorder(ros_context, executor, tmp_path / "bag")
    _spin_until(executor, lambda: reliable.get_subscription_count() > 0, 10, "first match")
    first = WrenchStamped()
    first.wrench.force.x = 1.0
    reliable.publish(first)
    _spin_until(executor, lambda: recorder.counts.get("/pegimp/mixed", 0) >= 1, 10, "first")
    # Without adapting, the reliable, transient-local subscription never matches this one.
    late = pub.create_publisher(WrenchStamped, "/pegimp/mixed", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE))
    _spin_until(executor, lambda: late.get_subscription_count() > 0, 10, "late publisher")
    for value in (2.0, 3.0, 4.0):
        message = WrenchStamped()
        message.wrench.force.x = value
        late.publish(message)
        executor.spin_once(timeout_sec=0.01)
    _spin_until(executor, lambda: recorder.counts.get("/pegimp/mixed", 0) >= 4, 10,
                f"late messages (have {recorder.counts})")
    assert "best_effort/volatile" in recorder.qos_adapted["/pegimp/mixed"]
    _spin_until(executor, lambda: any(
        s.level == DiagnosticStatus.WARN and "QoS adapted" in s.message
        for a in diagnostics for s in a.status), 10, "diagnostics warning")
    executor.remove_node(recorder)
    recorder.destroy_node()
    forces = [m.wrench.force.x for m in _read(tmp_path / "bag")["/pegimp/mixed"]]
    assert sorted(set(forces)) == [1.0, 2.0, 3.0, 4.0]



def test_a_stop_signal_waits_for_the_write_in_progress(monkeypatch) -> None:
    """SIGINT in the middle of a block the recorder must finish (writing one message into a
    bag chunk: a record cut short corrupts the rest of its chunk) ends the node only after the
    block: the block completes, then the node stops cleanly."""
    import signal

    import rclpy.node

    from pegimp_ros.nodes.common import DDS_PROFILE, interrupts_deferred, run_node

    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(DDS_PROFILE))
    steps: list[str] = []

    class Writer(rclpy.node.Node):
        def __init__(self) -> None:
            super().__init__("deferred_writer")
            self.create_timer(0.05, self.write_once)

        def write_once(self) -> None:
            with interrupts_deferred():
                steps.append("started")
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(100):  # Python code: where a signal handler runs
                    time.sleep(0.001)
                steps.append("finished")

    assert run_node(Writer, ["deferred_writer"]) == 0
    assert steps == ["started", "finished"]
