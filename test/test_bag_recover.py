"""A SIGKILLed recorder, then ``pegimp bag recover``; bad inputs give one-line errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader, ReaderError

from pegimp_ros.cli.main import main as pegimp

REPO = Path(__file__).resolve().parent.parent


def test_sigkilled_recorder_is_recovered(ros_context, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    bag = tmp_path / "killed"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    recorder = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.nodes.recorder", "--ros-args",
         "-p", f"output_dir:={bag}", "-p", "flush_period_s:=0.3",
         "-p", "discovery_period_s:=0.1"],
        env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    node = Node("kill_test", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    publisher = node.create_publisher(WrenchStamped, "/pegimp/wrench", 100)
    sent: list[tuple[int, int]] = []  # (publish wall time ns, index)
    reports: list[tuple[int, int]] = []  # (flush stamp ns, wrench count flushed)

    def publish() -> None:
        msg = WrenchStamped()
        msg.wrench.force.x = float(len(sent))
        msg.header.stamp.sec = len(sent)
        sent.append((time.time_ns(), len(sent)))
        publisher.publish(msg)

    def on_diagnostics(array: DiagnosticArray) -> None:
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if "/pegimp/wrench" in values:
                stamp = array.header.stamp.sec * 10**9 + array.header.stamp.nanosec
                reports.append((stamp, int(values["/pegimp/wrench"])))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    try:
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0:  # the recorder discovered the topic
            assert time.monotonic() < deadline, "recorder never subscribed"
            assert recorder.poll() is None, "recorder died"
            executor.spin_once(timeout_sec=0.01)
        node.create_timer(0.002, publish)  # ~500 Hz, still running at the kill
        while not reports or reports[-1][1] < 500:
            assert time.monotonic() < deadline, "recorder never reported 500 flushed messages"
            assert recorder.poll() is None, recorder.stderr.read().decode() if recorder.stderr \
                else "recorder died"
            executor.spin_once(timeout_sec=0.01)
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
        _, flushed = reports[-1]
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=2)

    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(ReaderError, match="magic"):
        Reader(bag / "killed_0.mcap").open()  # rosbags refuses the torn file

    assert pegimp(["bag", "recover", str(bag)]) == 0
    assert (bag / "killed_0.mcap.orig").is_file()
    with AnyReader([bag]) as reader:
        connection = next(c for c in reader.connections if c.topic == "/pegimp/wrench")
        recovered = [reader.deserialize(raw, connection.msgtype)
                     for _, _, raw in reader.messages(connections=[connection])]
    # Everything the recorder reported as flushed before the kill is in the recovered bag
    # (what was still in DDS transit or unflushed may be lost, and nothing more).
    assert len(recovered) >= flushed, (len(recovered), flushed)
    print(f"recovered {len(recovered)} messages; the last flush report before the kill counted "
          f"{flushed}; {len(sent)} were published")
    # Each message is one that was sent (its index in force.x and the stamp), in order.
    indices = [int(m.wrench.force.x) for m in recovered]
    assert all(m.header.stamp.sec == i for m, i in zip(recovered, indices))
    assert indices == sorted(set(indices)) and indices[-1] < len(sent)
    with Reader(bag) as reader:  # metadata.yaml written by recovery
        assert reader.message_count == sum(1 for _ in reader.messages())


def test_recover_truncated_file_written_by_bag_writer(tmp_path: Path) -> None:
    from pegimp_ros.bag import BagWriter

    with BagWriter(tmp_path / "whole", compression="none", chunk_size=4096) as bag:
        bag.add_topic("/pegimp/wrench", "geometry_msgs/msg/WrenchStamped")
        for i in range(2000):
            bag.write("/pegimp/wrench", b"\x00\x01\x00\x00" + i.to_bytes(8, "little"), i + 1)
    data = (tmp_path / "whole" / "whole_0.mcap").read_bytes()
    torn = tmp_path / "torn"
    torn.mkdir()
    (torn / "torn_0.mcap").write_bytes(data[: len(data) // 2])
    assert pegimp(["bag", "info", str(torn)]) == 2
    assert pegimp(["bag", "recover", str(torn)]) == 0
    with Reader(torn) as reader:
        values = [int.from_bytes(bytes(raw)[4:], "little") for _, _, raw in reader.messages()]
    assert len(values) > 800 and values == list(range(len(values)))
    assert pegimp(["bag", "recover", str(torn)]) == 0  # complete now: nothing to rebuild


def test_bad_inputs_give_one_line_errors(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from pegimp_ros.bag import BagWriter

    (tmp_path / "empty").mkdir()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk_0.mcap").write_bytes(b"this is not mcap at all")
    with BagWriter(tmp_path / "good") as bag:
        bag.add_topic("/pegimp/wrench", "geometry_msgs/msg/WrenchStamped")
    cases = [
        (["bag", "info", str(tmp_path / "missing")], "does not exist"),
        (["bag", "info", str(tmp_path / "empty")], "no .mcap file"),
        (["bag", "info", str(tmp_path / "junk")], "not an MCAP file"),
        (["bag", "recover", str(tmp_path / "junk")], "not an MCAP file"),
        (["bag", "play", str(tmp_path / "good"), "--topics", "/nope"], "not in the bag"),
        (["bag", "play", str(tmp_path / "good"), "--rate", "0"], "--rate must be positive"),
        (["bag", "import-paper", str(tmp_path / "empty"), "--out", str(tmp_path / "out")],
         "no parameters_<peg>.txt"),
        (["bag", "import-paper", str(tmp_path / "empty"), "--out", str(tmp_path / "good")],
         "no parameters_<peg>.txt"),
    ]
    for argv, text in cases:
        assert pegimp(argv) == 2, argv
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err and err.count("\n") == 1, (argv, err)


def test_unknown_type_in_a_bag_is_a_clear_error(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from pegimp_ros.bag import BagWriter, MessageDefinition

    with BagWriter(tmp_path / "foreign") as bag:
        bag.add_topic("/pegimp/thing", "foreign_msgs/msg/Thing",
                      definition=MessageDefinition("foreign_msgs/msg/Thing", "ros2msg",
                                                   "float64 x\n"),
                      type_description_hash="")
        bag.write("/pegimp/thing", b"\x00\x01\x00\x00" + bytes(8), 5)
    assert pegimp(["bag", "info", str(tmp_path / "foreign")]) == 0
    assert "foreign_msgs/msg/Thing" in capsys.readouterr().out
    assert pegimp(["bag", "play", str(tmp_path / "foreign")]) == 2
    err = capsys.readouterr().err
    assert "foreign_msgs/msg/Thing is not installed" in err and "Traceback" not in err
