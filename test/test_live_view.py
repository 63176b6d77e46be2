"""The Foxglove live view (``pegimp campaign --live``, ``live_view`` node, docs/live.md).

A real Foxglove client watches real campaigns: Foxglove's own WebSocket client
(``@foxglove/ws-protocol``) run by Node.js, decoding the ROS messages with
``@foxglove/rosmsg2-serialization`` from the channels' schemas (test/js/live_client.mjs); what
it got is held against the campaign's bag, read with rosbags. A viewer that connects,
subscribes and never reads costs no trial, and is counted as behind.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pegimp_ros.campaign.live import SUMMARY_TOPIC, DropQueue, LiveSummary

REPO = Path(__file__).resolve().parents[1]
JS = REPO / "test" / "js"
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
COUNT = 6


# -- the core ------------------------------------------------------------------------------------

def test_queue_drops_its_oldest_messages_and_counts_them_per_topic() -> None:
    queue = DropQueue(3)
    for index in range(5):
        queue.put("/a" if index < 2 else "/b", bytes([index]), index)
    assert queue.dropped == {"/a": 2}
    assert [queue.get(0.0)[1] for _ in range(3)] == [b"\x02", b"\x03", b"\x04"]
    assert queue.get(0.0) is None


def test_summary_tells_progress_rate_and_each_cells_state_and_set() -> None:
    now = [100.0]
    summary = LiveSummary(["/cell1", "/cell2"], clock=lambda: now[0])
    status = {"campaign_id": "c", "design": "paper", "trials_total": 10, "trials_done": 2,
              "succeeded": 1, "partial": 1, "failed": 0, "success_rate": 0.5, "eta_s": -1.0,
              "waiting_cells": [], "waiting_reasons": [], "waiting_retry_in_s": []}
    summary.on_status(status)
    summary.on_command("/cell1", 3, 1, "square", {"k_x": 500.0, "zeta_t": 0.3})
    now[0] = 100.0 + 1800.0
    summary.on_status({**status, "trials_done": 6, "eta_s": 120.0,
                       "waiting_cells": ["/cell2"], "waiting_reasons": ["/cell2: refused"],
                       "waiting_retry_in_s": [4.0]})
    snapshot = summary.snapshot({"forwarded": 7, "dropped": 1, "viewers_behind": 0})
    assert snapshot["trials_per_hour"] == pytest.approx(8.0)  # 4 trials in half an hour
    assert (snapshot["trials_done"], snapshot["trials_planned"], snapshot["eta_s"]) == (6, 10, 120)
    cells = {c["cell"]: c for c in snapshot["cells"]}
    assert cells["/cell1"]["state"] == "running"
    assert (cells["/cell1"]["trial_id"], cells["/cell1"]["parameters"]["k_x"]) == (3, 500.0)
    assert (cells["/cell2"]["state"], cells["/cell2"]["retry_in_s"]) == ("waiting", 4.0)
    summary.on_result("/cell1", 3, 1)
    cells = {c["cell"]: c for c in summary.snapshot()["cells"]}
    assert (cells["/cell1"]["state"], cells["/cell1"]["last_outcome"]) == ("idle", "SUCCESS")
    assert snapshot["live"]["dropped"] == 1


def test_a_viewer_is_never_taken_for_a_listener(ros_context) -> None:
    """The scheduler's count of a topic's listeners leaves the live view out: with only the
    view subscribed nobody listens, with the recorder too one does (real nodes, loopback DDS)."""
    import rclpy
    from rosutil import wait_until

    from pegimp_msgs.msg import TrialCommand
    from pegimp_ros.nodes.common import RELIABLE_QOS, listeners

    topic = "/pegimp/trial_command"
    scheduler = rclpy.create_node("trial_scheduler", context=ros_context)
    viewer = rclpy.create_node("live_view", context=ros_context)
    recorder = rclpy.create_node("recorder", context=ros_context)
    try:
        publisher = scheduler.create_publisher(TrialCommand, topic, RELIABLE_QOS)
        viewer.create_subscription(TrialCommand, topic, lambda _: None, 10)
        assert wait_until(lambda: publisher.get_subscription_count() == 1
                          and scheduler.count_subscribers(topic) == 1)
        assert listeners(scheduler, topic, publisher.get_subscription_count()) == 0
        assert listeners(scheduler, topic) == 0
        recorder.create_subscription(TrialCommand, topic, lambda _: None, RELIABLE_QOS)
        assert wait_until(lambda: publisher.get_subscription_count() == 2
                          and scheduler.count_subscribers(topic) == 2)
        assert listeners(scheduler, topic, publisher.get_subscription_count()) == 1
        assert listeners(scheduler, topic) == 1
    finally:
        for node in (scheduler, viewer, recorder):
            node.destroy_node()


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node["first"]) + _leaves(node["second"])


def _paths(config: object) -> list[str]:
    """Every message path of a panel's configuration."""
    if isinstance(config, dict):
        found = [v for k, v in config.items() if k in ("value", "topicPath")]
        return found + [p for v in config.values() for p in _paths(v)]
    if isinstance(config, list):
        return [p for v in config for p in _paths(v)]
    return []


def test_the_shipped_layout_shows_only_what_the_live_view_serves() -> None:
    """Each panel of config/foxglove/pegimp_live.json is placed, and each of its message paths
    names a served topic and fields its message (or the summary's schema) has."""
    import re

    from pegimp_ros.campaign.live import SUMMARY_SCHEMA
    from pegimp_ros.nodes.live_view import CELL_TOPICS, GLOBAL_TOPICS
    from pegimp_ros.nodes.topics import message_class

    layout = json.loads((REPO / "config" / "foxglove" / "pegimp_live.json").read_text())
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])
    kinds = {panel.split("!")[0] for panel in layout["configById"]}
    assert {"Plot", "Table", "StateTransitions", "RawMessages"} <= kinds
    types = {"/" + name: type_name for name, type_name, _ in CELL_TOPICS}
    types.update({name: type_name for name, type_name, _ in GLOBAL_TOPICS})
    paths = _paths(layout["configById"])
    assert any(p.startswith("/pegimp/wrench.") for p in paths)
    assert any(p.startswith("/pegimp/joint_states.") for p in paths)
    assert any(p.startswith("/pegimp/fri/state.") for p in paths)
    for path in paths:
        topic, _, fields = path.partition(".")
        names = [re.sub(r"\[\d*\]$", "", part) for part in fields.split(".")] if fields else []
        if topic == SUMMARY_TOPIC:
            schema: dict = SUMMARY_SCHEMA
            for name in names:
                assert name in schema["properties"], path
                schema = schema["properties"][name]
                schema = schema.get("items", schema)
            continue
        assert topic in types, path
        message = message_class(types[topic])()
        for name in names:
            assert name in message.get_fields_and_field_types(), path
            value = getattr(message, name)
            message = value if hasattr(value, "get_fields_and_field_types") else message


# -- real campaigns ------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _free_udp_base(count: int) -> int:
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            base = int(probe.getsockname()[1])
        if base + count <= 65535:
            return base
    raise RuntimeError("no free UDP port")


def _campaign(out: Path, live_port: int, *extra: str) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square",
         "--count", str(COUNT), "--out", str(out), "--no-progress", "--no-predictor", "--fri",
         "--fri-port", str(_free_udp_base(1)), "--live", str(live_port), *extra],
        capture_output=True, text=True, timeout=300, env=ENV)
    assert done.returncode == 0, done.stderr + done.stdout
    return done


def _bag(out: Path) -> tuple[dict[str, tuple[str, str]], dict[str, list]]:
    """The bag's topics (type, schema text) and messages by topic, read with rosbags."""
    from rosbags.highlevel import AnyReader

    topics: dict[str, tuple[str, str]] = {}
    messages: dict[str, list] = {}
    with AnyReader([out / "bag"]) as reader:
        for connection in reader.connections:
            topics[connection.topic] = (connection.msgtype, connection.msgdef.data)
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return topics, messages


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("Node.js is not installed (`node`): the Foxglove client cannot run")
    if not (JS / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail("test/js has no node_modules: run scripts/setup (npm ci in test/js)")
    return node


@pytest.mark.slow
def test_a_foxglove_client_gets_every_topic_of_the_bag_with_its_ros2_schema(tmp_path) -> None:
    port = _free_port()
    viewer = subprocess.Popen([_node(), str(JS / "live_client.mjs"), f"ws://127.0.0.1:{port}",
                               "240"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _campaign(tmp_path / "c", port)
        out, err = viewer.communicate(timeout=60)
    finally:
        viewer.kill()
    (tmp_path / "viewer.json").write_text(out)
    report = json.loads(out or "{}")
    assert report.get("reason") == "server closed", err
    assert report["serverInfo"]["capabilities"] == []  # read-only: nothing to publish or call
    topics, messages = _bag(tmp_path / "c")
    channels = report["channels"]
    assert set(channels) == set(topics) | {SUMMARY_TOPIC}
    for topic, (type_name, schema) in topics.items():
        channel = channels[topic]
        assert (channel["schemaName"], channel["schemaEncoding"], channel["encoding"]) == \
            (type_name, "ros2msg", "cdr")
        assert channel["schema"] == schema, topic  # the bag's text, dependencies included
    assert report["errors"] == {}
    counts = report["counts"]
    for topic in ("/pegimp/trial_command", "/pegimp/trial_result"):
        assert counts.get(topic) == len(messages[topic]) == COUNT, (topic, counts)
    for topic in topics:  # streams are best effort; each decoded as the app would
        assert counts.get(topic, 0) >= 0.5 * len(messages[topic]), (topic, counts)
    assert sorted((r[1], r[3]) for r in report["results"]) == sorted(
        (m.trial_id, m.outcome) for m in messages["/pegimp/trial_result"])
    assert report["first"]["/pegimp/joint_states"]["name"][0] == "lbr_A1"
    summary = report["summaries"][-1]
    assert (summary["trials_done"], summary["trials_planned"]) == (COUNT, COUNT)
    assert summary["successes"] + summary["partials"] + summary["failures"] == COUNT
    assert [cell["cell"] for cell in summary["cells"]] == ["/"]
    assert summary["cells"][0]["trial_id"] is not None and summary["cells"][0]["peg"] == "square"


def _advertised_ids(viewer: socket.socket) -> list[int]:
    """Read the handshake's answer and the first frames: the advertised channels' ids."""
    viewer.settimeout(10.0)
    data = b""
    while b"\r\n\r\n" not in data:
        data += viewer.recv(65536)
    data = data.split(b"\r\n\r\n", 1)[1]
    ids: list[int] = []
    while not ids:
        while len(data) < 4 or len(data) < _frame_end(data):
            data += viewer.recv(65536)
        end = _frame_end(data)
        start = end - _frame_length(data)
        if data[0] & 0x0F == 1:  # a text frame: serverInfo, advertise, ...
            message = json.loads(data[start:end])
            if message.get("op") == "advertise":
                ids = [channel["id"] for channel in message["channels"]]
        data = data[end:]
    return ids


def _frame_length(data: bytes) -> int:
    size = data[1] & 0x7F
    if size == 126:
        return int(struct.unpack(">H", data[2:4])[0])
    if size == 127:
        return int(struct.unpack(">Q", data[2:10])[0])
    return size


def _frame_end(data: bytes) -> int:
    size = data[1] & 0x7F
    header = 2 + (2 if size == 126 else 8 if size == 127 else 0)
    return header + _frame_length(data) if len(data) >= header else 1 << 30


def _stuck_viewer(port: int, deadline_s: float = 60.0) -> socket.socket:
    """A WebSocket client that connects, subscribes to every channel and never reads."""
    end = time.monotonic() + deadline_s
    while True:
        viewer = socket.socket()
        viewer.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
        try:
            viewer.connect(("127.0.0.1", port))
            break
        except OSError:
            viewer.close()
            if time.monotonic() > end:
                raise
            time.sleep(0.05)
    key = base64.b64encode(os.urandom(16)).decode()
    viewer.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                    f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                    "Sec-WebSocket-Version: 13\r\n"
                    "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    ids = _advertised_ids(viewer)
    text = json.dumps({"op": "subscribe",
                       "subscriptions": [{"id": i, "channelId": i} for i in ids]})
    payload, mask = text.encode(), os.urandom(4)
    header = bytes([0x81, 0x80 | 126]) + struct.pack(">H", len(payload))
    viewer.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
    return viewer


#: 1500 wrenches of 20 kB each on /pegimp/wrench while the campaign runs: 30 MB, more than
#: the sockets of a viewer that never reads hold.
FLOOD = """
import sys, time, rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import qos_profile_sensor_data
rclpy.init()
node = rclpy.create_node("flood")
publisher = node.create_publisher(WrenchStamped, "/pegimp/wrench", qos_profile_sensor_data)
time.sleep(2.0)
message = WrenchStamped()
message.header.frame_id = "x" * 20000
for _ in range(int(sys.argv[1])):
    publisher.publish(message)
    time.sleep(0.002)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.slow
def test_a_viewer_that_never_reads_costs_no_trial_and_is_counted(tmp_path) -> None:
    """``pegimp live`` (a small backlog) watches a campaign; its one viewer never reads."""
    import threading

    port = _free_port()
    log = tmp_path / "live.log"
    with open(log, "w") as sink:
        live = subprocess.Popen(
            [sys.executable, "-m", "pegimp_ros.cli.main", "live", "--port", str(port),
             "--backlog", "16"], stdout=sink, stderr=subprocess.STDOUT, env=ENV)
    holder: list[socket.socket] = []
    thread = threading.Thread(target=lambda: holder.append(_stuck_viewer(port)), daemon=True)
    thread.start()
    flood = None
    try:
        thread.join(timeout=60)
        assert holder, log.read_text()
        flood = subprocess.Popen([sys.executable, "-c", FLOOD, "1500"], env=ENV)
        done = subprocess.run(
            [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square",
             "--count", str(COUNT), "--out", str(tmp_path / "c"), "--no-progress",
             "--no-predictor", "--fri", "--fri-port", str(_free_udp_base(1))],
            capture_output=True, text=True, timeout=300, env=ENV)
        assert done.returncode == 0, done.stderr + done.stdout
        live.send_signal(signal.SIGINT)
        assert live.wait(timeout=20) == 0
        assert flood.wait(timeout=60) == 0
    finally:
        live.kill()
        if flood is not None:
            flood.kill()
        for viewer in holder:
            viewer.close()
    rows = (tmp_path / "c" / "results.csv").read_text().strip().splitlines()[1:]
    assert len(rows) == COUNT
    _, messages = _bag(tmp_path / "c")
    assert len(messages["/pegimp/trial_result"]) == COUNT
    text = log.read_text()
    assert "cannot keep up: its oldest messages are dropped" in text, text[-2000:]
    assert "viewers that fell behind: 1" in text, text[-2000:]
