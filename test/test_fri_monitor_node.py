"""fri_monitor on loopback DDS, fed by the fake FRI controller over real UDP."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosutil import Collector, Spinner, wait_until

from pegimp_ros.robot.fri.codec import FriVersion
from pegimp_ros.robot.fri.fake_robot import FakeFriRobot, sim_trial_trajectory

REPO = Path(__file__).resolve().parent.parent
PEGIMP = [sys.executable, "-c",
          "import sys; from pegimp_ros.cli.main import main; sys.exit(main())"]
JOINTS = [f"lbr_A{i}" for i in range(1, 8)]


def _listener(ros_context, namespace: str):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    from pegimp_msgs.msg import FriState
    from pegimp_ros.nodes.fri_monitor import STREAM_QOS

    # The monitor's reliable streams, with a reader queue deep enough for the whole test: this
    # in-process Python listener takes ~1,000 msg/s off five topics more slowly than 5 ms FRI
    # sends them, and a queue of the publisher's depth (1,000) would drop unread samples.
    qos = QoSProfile(history=STREAM_QOS.history, depth=50_000,
                     reliability=STREAM_QOS.reliability)
    node = Node("fri_listener", namespace=namespace, context=ros_context)
    return node, {
        "joints": Collector(node, JointState, "pegimp/joint_states", qos),
        "external": Collector(node, JointState, "pegimp/fri/external_torque", qos),
        "wrench": Collector(node, WrenchStamped, "pegimp/fri/wrench", qos),
        "state": Collector(node, FriState, "pegimp/fri/state", qos),
        "diagnostics": Collector(node, DiagnosticArray, "/diagnostics", 10),
    }


STREAM_TOPICS = ("pegimp/joint_states", "pegimp/fri/external_torque", "pegimp/fri/wrench",
                 "pegimp/fri/state")


class _MonitorProcess:
    """``pegimp run fri_monitor`` in its own process, in its own namespace, on a free port."""

    def __init__(self, namespace: str, **parameters) -> None:
        self.port = _free_udp_port()
        values = {"port": self.port, "diagnostics_period_s": 0.2, "link_timeout_s": 0.3,
                  **parameters}
        arguments = [a for k, v in values.items() for a in ("-p", f"{k}:={v}")]
        self.process = subprocess.Popen(
            [*PEGIMP, "run", "fri_monitor", "--ros-args", "-r", f"__ns:={namespace}",
             *arguments], cwd=REPO, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def stop(self) -> tuple[int | None, str]:
        err = _stop(self.process)
        return self.process.returncode, err


def _matched(listener, namespace: str) -> bool:
    return all(listener.count_publishers(f"{namespace}/{topic}") >= 1 for topic in STREAM_TOPICS)


def _streams_reach(got) -> bool:
    """The monitor's own view: every stream publisher has matched a subscription. Only then
    does each sample reach the listener (discovery is not symmetric: the listener can see a
    publisher before that publisher has matched the listener)."""
    statuses = _fri_status(got["diagnostics"].messages)
    values = [{kv.key: kv.value for kv in status.values} for status in statuses]
    return any(int(v.get("stream_subscribers", "0")) >= 1 for v in values)


def _wait_matched(listener, got, namespace: str) -> None:
    assert wait_until(lambda: _matched(listener, namespace), timeout_s=30.0)
    assert got["diagnostics"].wait_for(lambda m: _streams_reach(got), 30.0)


def _serve_robot(connection, client, version_value: str, send_period_ms: int,
                 trajectory_s: float) -> None:
    """Child process: a fake FRI controller that answers "summary" and "stop" requests."""
    robot = FakeFriRobot(client=tuple(client), version=FriVersion(version_value),
                         send_period_ms=send_period_ms,
                         trajectory=sim_trial_trajectory(trajectory_s)).start()
    try:
        while True:
            request = connection.recv()
            if request == "stop":
                robot.stop()
                connection.send(robot.summary())
                return
            connection.send(robot.summary())
    finally:
        robot.stop()


class _RobotProcess:
    """The fake controller in its own process, as a real controller is: in this process its
    send loop would share the interpreter with the nodes' executor and fall behind its period."""

    def __init__(self, client, version: FriVersion, send_period_ms: int,
                 trajectory_s: float = 1.0) -> None:
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve_robot, args=(child, tuple(client), version.value, send_period_ms,
                                       trajectory_s), daemon=True)
        self._process.start()
        self._stopped: dict | None = None

    def summary(self) -> dict:
        if self._stopped is not None:
            return self._stopped
        self._connection.send("summary")
        return self._connection.recv() if self._connection.poll(10.0) else {}

    def stop(self) -> dict:
        if self._stopped is None:
            self._connection.send("stop")
            self._stopped = self._connection.recv() if self._connection.poll(10.0) else {}
            self._process.join(10.0)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(5.0)
        return self._stopped


def _fri_status(arrays):
    return [s for a in arrays for s in a.status if s.name == "fri_monitor: FRI session"]


def _namespace(tmp_path: Path) -> str:
    return f"/fri_{os.getpid()}_{abs(hash(str(tmp_path))) % 100000}"


def test_fri_27_streams_measured_wrench_state_and_diagnostics(ros_context, tmp_path) -> None:
    namespace = _namespace(tmp_path)
    monitor = _MonitorProcess(namespace)
    listener, got = _listener(ros_context, namespace)
    try:
        summary = _run_27(ros_context, monitor, listener, got, namespace)
    finally:
        code, err = monitor.stop()
        listener.destroy_node()
    assert code == 0, err
    _check_27(got, summary)


def _run_27(ros_context, monitor, listener, got, namespace) -> dict:
    from diagnostic_msgs.msg import DiagnosticStatus

    with Spinner(ros_context, listener):
        _wait_matched(listener, got, namespace)
        robot = _RobotProcess(("127.0.0.1", monitor.port), FriVersion.V2_7, send_period_ms=10)
        try:
            assert got["state"].wait_for(lambda m: any(
                s.session_state_name == "MONITORING_READY" and s.quality >= 2 for s in m),
                60.0), robot.summary()
            assert got["diagnostics"].wait_for(lambda m: any(
                s.level == DiagnosticStatus.OK for s in _fri_status(m)), 30.0)
            assert got["joints"].wait_count(250, 30.0)
        finally:
            summary = robot.stop()
        # Link lost: the state says so and /diagnostics turns to ERROR.
        assert got["state"].wait_for(lambda m: not m[-1].connected, 60.0)
        assert got["diagnostics"].wait_for(lambda m: _fri_status(m)[-1].level
                                           == DiagnosticStatus.ERROR, 10.0)
        # Every sample arrives on both joint streams (reliable, deep queues), once the
        # listener has caught up with the final link-lost state.
        assert got["state"].wait_for(lambda m: not m[-1].connected and len(
            got["joints"].messages) == m[-1].received, 60.0), (len(got["joints"].messages),
                                                              got["state"].messages[-1].received)
        assert got["external"].wait_for(
            lambda m: len(m) == len(got["joints"].messages), 10.0), (
            len(got["external"].messages), len(got["joints"].messages),
            got["state"].messages[-1].received, summary)
    return summary


def _check_27(got, summary: dict) -> None:
    joints = got["joints"].messages[-1]
    assert list(joints.name) == JOINTS and len(joints.position) == 7 and len(joints.effort) == 7
    wrench = got["wrench"].messages
    assert wrench and all(w.header.frame_id == "lbr_link_ee" for w in wrench)
    # The 1 s trial presses down to -55 N along z between 0.4 s and 0.6 s.
    assert min(w.wrench.force.z for w in wrench) < -40.0
    with_data = [s for s in got["state"].messages if s.connected]
    state = with_data[-1]
    assert state.version == "2.7" and state.wrench_source == "measured"
    assert state.decode_errors == 0 and state.refused_commanding == 0
    # Every monitoring message the controller sent was published once (none before the link).
    idle = got["state"].messages[-1]
    assert len(got["joints"].messages) == idle.received <= summary["sent"] + 1
    # Every message was answered but the controller's final IDLE one (IDLE: send nothing).
    assert idle.replied == idle.received - 1
    values = {kv.key: kv.value for kv in _fri_status(got["diagnostics"].messages)[-1].values}
    assert values["version"] == "2.7" and values["session_state"] in ("MONITORING_READY", "IDLE")


def test_fri_1x_estimated_wrench_and_decimation(ros_context, tmp_path) -> None:
    namespace = _namespace(tmp_path)
    monitor = _MonitorProcess(namespace, publish_decimation=4)
    listener, got = _listener(ros_context, namespace)
    try:
        received = _run_1x(ros_context, monitor, listener, got, namespace)
    finally:
        code, err = monitor.stop()
        listener.destroy_node()
    assert code == 0, err
    # Exactly every 4th sample is published (the link-lost state carries the final count).
    assert len(got["joints"].messages) == received // 4, received
    assert all(w.header.frame_id == "lbr_link_0" for w in got["wrench"].messages)
    # Estimated from external torques J^T F of the fake's press of up to -55 N (damping bias
    # < 2 %; the decimated stream may miss the peak itself).
    assert min(w.wrench.force.z for w in got["wrench"].messages) < -25.0
    # States published before the first monitoring message carry no source or version yet.
    with_data = [s for s in got["state"].messages if s.wrench_source]
    assert with_data and all(s.wrench_source == "estimated" for s in with_data)
    assert all(s.version == "1.x" for s in with_data)


def _run_1x(ros_context, monitor, listener, got, namespace) -> int:
    with Spinner(ros_context, listener):
        _wait_matched(listener, got, namespace)
        robot = _RobotProcess(("127.0.0.1", monitor.port), FriVersion.V1, send_period_ms=2)
        try:
            assert got["joints"].wait_count(150, 60.0)
        finally:
            robot.stop()
        assert got["state"].wait_for(lambda m: not m[-1].connected, 10.0)
        received = got["state"].messages[-1].received
        assert got["joints"].wait_for(lambda m: len(m) >= received // 4, 10.0)
    return received


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _stop(process: subprocess.Popen) -> str:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        _, err = process.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate(timeout=10)
    return err


def test_recorder_bag_holds_the_fri_joint_states(tmp_path: Path) -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    port = _free_udp_port()
    bag = tmp_path / "fri_bag"
    monitor = subprocess.Popen(
        [*PEGIMP, "run", "fri_monitor", "--ros-args", "-p", f"port:={port}"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    recorder = subprocess.Popen(
        [*PEGIMP, "run", "recorder", "--ros-args", "-p", f"output_dir:={bag}",
         "-p", "flush_period_s:=0.2", "-p", "discovery_period_s:=0.2"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    robot = None
    try:
        time.sleep(3.0)   # both nodes up and discovered (the recorder subscribes on discovery)
        assert monitor.poll() is None and recorder.poll() is None
        robot = FakeFriRobot(client=("127.0.0.1", port), version=FriVersion.V2_5,
                             send_period_ms=5).start()
        time.sleep(3.0)
    finally:
        sent = robot.stop().sent if robot is not None else 0
        recorder_err = _stop(recorder)
        monitor_err = _stop(monitor)
    assert recorder.returncode == 0, recorder_err
    assert monitor.returncode == 0, monitor_err
    topics: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic == "/pegimp/joint_states":
                topics.setdefault(connection.topic, []).append(
                    reader.deserialize(raw, connection.msgtype))
            else:
                topics.setdefault(connection.topic, []).append(None)
    joints = topics.get("/pegimp/joint_states", [])
    assert len(joints) > 0.5 * sent, (len(joints), sent, sorted(topics))
    assert list(joints[0].name) == JOINTS and len(joints[0].effort) == 7
    for topic in ("/pegimp/fri/wrench", "/pegimp/fri/state", "/pegimp/fri/external_torque"):
        assert topics.get(topic), sorted(topics)


def test_taken_port_is_a_one_line_error(ros_context) -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        result = subprocess.run([*PEGIMP, "run", "fri_monitor", "--ros-args", "-p",
                                 f"port:={port}"], cwd=REPO, env=env, capture_output=True,
                                text=True, timeout=60)
    assert result.returncode == 2
    assert "cannot bind the FRI client" in result.stderr and "Traceback" not in result.stderr


def test_config_file_lists_exactly_the_declared_parameters() -> None:
    import yaml

    from pegimp_ros.nodes.fri_monitor import FRI_MONITOR_PARAMETERS

    document = yaml.safe_load((REPO / "config" / "fri_monitor.yaml").read_text())
    (parameters,) = [v["ros__parameters"] for v in document.values()]
    declared = {spec.name: spec for spec in FRI_MONITOR_PARAMETERS}
    assert set(parameters) == set(declared)
    for name, value in parameters.items():
        assert type(value) is type(declared[name].default), name


def test_stopping_the_monitor_mid_stream_publishes_every_received_sample(
        ros_context, tmp_path) -> None:
    """SIGINT while the controller still sends at 5 ms: the samples still queued and a last
    state are published before the node ends, so the last state's ``received`` equals the joint
    states delivered, and ``address`` in /diagnostics names the port it listens on."""
    namespace = _namespace(tmp_path)
    monitor = _MonitorProcess(namespace)
    listener, got = _listener(ros_context, namespace)
    robot = None
    try:
        with Spinner(ros_context, listener):
            _wait_matched(listener, got, namespace)
            values = [{kv.key: kv.value for kv in s.values}
                      for s in _fri_status(got["diagnostics"].messages)]
            assert values[-1]["address"] == f"127.0.0.1:{monitor.port}", values[-1]
            robot = _RobotProcess(("127.0.0.1", monitor.port), FriVersion.V2_7,
                                  send_period_ms=5)
            assert got["joints"].wait_count(300, 30.0)
            code, err = monitor.stop()   # the robot keeps sending meanwhile
            assert code == 0, err
            assert got["state"].wait_for(lambda m: not m[-1].connected, 10.0)
            time.sleep(0.5)
            last = got["state"].messages[-1]
            print(f"\nmonitor stopped mid-stream: received {last.received}, joint states "
                  f"delivered {len(got['joints'].messages)}")
            assert len(got["joints"].messages) == last.received > 300
    finally:
        if robot is not None:
            robot.stop()
        monitor.stop()
        listener.destroy_node()
