"""``fri_monitor``: the robot's FRI state on ROS, from a monitor-only FRI client.

A separate node rather than part of robot_bridge: the FRI reply loop has a hard real-time
budget (one reply per 1-10 ms send period) and must keep answering while the bridge is busy with
a trial or restarting, and FRI monitoring works with any backend (or without one), so the two
stay independent processes that a campaign starts side by side.

The reply loop runs in :class:`pegimp_ros.robot.fri.monitor.FriMonitor`'s own thread and never
waits on ROS; every ``publish_decimation``-th sample is queued (bounded) and published by a
timer. Topics (relative names, so namespaces work):

- ``pegimp/joint_states`` (sensor_msgs/JointState): ``lbr_A1`` .. ``lbr_A7``, measured position
  (rad) and measured torque (Nm) in ``effort``.
- ``pegimp/fri/external_torque`` (sensor_msgs/JointState): external torques in ``effort``.
- ``pegimp/fri/wrench`` (geometry_msgs/WrenchStamped): FRI 2.7 ``externalForce`` when the
  controller sends it (frame ``measured_wrench_frame_id``), else estimated from the external
  torques (:mod:`pegimp_ros.robot.fri.wrench`, base frame ``estimated_wrench_frame_id``);
  ``pegimp/fri/state`` says which (``wrench_source``).
- ``pegimp/fri/state`` (pegimp_msgs/FriState): session state, quality, version, counters.
- ``/diagnostics``: the same, once per ``diagnostics_period_s`` and when the link changes, with
  ``stream_subscribers``: the fewest subscriptions any stream publisher has matched (before the
  first sample also as soon as it changes: ``pegimp fake-fri --wait-stream-subscribers`` starts
  sending on it) and ``address``, the ``host:port`` the monitor listens on.

On shutdown the monitor stops receiving, publishes what is still queued and a last
``pegimp/fri/state`` (whose ``received`` then equals the samples published) and waits up to
``ACK_TIMEOUT_S`` for the subscribers to acknowledge.
"""

from __future__ import annotations

import collections
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any, Final

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from pegimp_msgs.msg import FriState
from pegimp_ros.nodes.common import (
    DIAGNOSTICS_TOPIC,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    listeners,
    run_node,
)
from pegimp_ros.robot.fri.codec import FriSample, Quality, SessionState
from pegimp_ros.robot.fri.monitor import FriMonitor
from pegimp_ros.robot.fri.wrench import DH, estimate_wrench

JOINT_STATES_TOPIC: Final = "pegimp/joint_states"
EXTERNAL_TORQUE_TOPIC: Final = "pegimp/fri/external_torque"
FRI_WRENCH_TOPIC: Final = "pegimp/fri/wrench"
FRI_STATE_TOPIC: Final = "pegimp/fri/state"
JOINT_NAMES: Final = tuple(f"lbr_A{i}" for i in range(1, 8))
#: Every sample matters for the bag: reliable, deep enough for 1 ms at a slow subscriber.
STREAM_QOS: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                               reliability=ReliabilityPolicy.RELIABLE)
QUEUE_LIMIT: Final = 20_000
#: On shutdown, how long the streams wait (in all) for their subscribers to acknowledge, s.
ACK_TIMEOUT_S: Final = 0.5

FRI_MONITOR_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("host", "127.0.0.1", "address the FRI client binds (the controller sends here)"),
    ParameterSpec("port", 30200, "UDP port of the FRI client (SDK default 30200; 0 = any free)",
                  0, 65535),
    ParameterSpec("publish_decimation", 1, "publish every N-th monitoring message", 1, 1000),
    ParameterSpec("link_timeout_s", 0.5, "no monitoring message for this long = link lost",
                  0.01, 60.0),
    ParameterSpec("diagnostics_period_s", 1.0, "period of /diagnostics and idle state messages",
                  0.05, 60.0),
    ParameterSpec("robot_model", "iiwa14", "kinematics for the estimated wrench",
                  choices=tuple(DH)),
    ParameterSpec("wrench_damping", 0.02, "damping of the wrench pseudo-inverse", 0.0, 10.0),
    ParameterSpec("estimated_wrench_frame_id", "lbr_link_0",
                  "frame of the estimated wrench (base frame, at the flange origin)"),
    ParameterSpec("measured_wrench_frame_id", "lbr_link_ee",
                  "frame of FRI 2.7 externalForce (as configured in the robot application)"),
)


def _stamp(wall_time: float) -> Time:
    seconds = int(wall_time)
    return Time(sec=seconds, nanosec=int((wall_time - seconds) * 1e9))


class FriMonitorNode(Node):
    """Thin rclpy shell around :class:`FriMonitor`."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("fri_monitor", **node_kwargs)
        values = declare_parameters(self, FRI_MONITOR_PARAMETERS)
        self._decimation = int(values["publish_decimation"])
        self._link_timeout_s = float(values["link_timeout_s"])
        self._model = str(values["robot_model"])
        self._damping = float(values["wrench_damping"])
        self._estimated_frame = str(values["estimated_wrench_frame_id"])
        self._measured_frame = str(values["measured_wrench_frame_id"])
        self._queue: collections.deque[tuple[float, FriSample]] = collections.deque(
            maxlen=QUEUE_LIMIT)
        self._count = 0
        self._dropped = 0
        self._count_lock = threading.Lock()
        self._wrench_source = ""
        self._connected = False
        self._subscribers_reported = -1
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, STREAM_QOS)
        self._external_pub = self.create_publisher(JointState, EXTERNAL_TORQUE_TOPIC, STREAM_QOS)
        self._wrench_pub = self.create_publisher(WrenchStamped, FRI_WRENCH_TOPIC, STREAM_QOS)
        self._state_pub = self.create_publisher(FriState, FRI_STATE_TOPIC, STREAM_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._monitor = FriMonitor(host=str(values["host"]), port=int(values["port"]),
                                   on_sample=self._on_sample)
        try:
            self._monitor.start()
        except OSError as error:
            raise NodeParameterError(
                f"cannot bind the FRI client to {values['host']}:{values['port']}: "
                f"{error.strerror or error}") from error
        self._drain_timer = self.create_timer(0.005, self._drain)
        self._diagnostics_timer = self.create_timer(float(values["diagnostics_period_s"]),
                                                    self._periodic)
        host, port = self._monitor.address
        self.get_logger().info(
            f"FRI monitor listening on {host}:{port} (monitor only), publishing every "
            f"{self._decimation}. sample on {self.resolve_topic_name(JOINT_STATES_TOPIC)}")

    @property
    def fri_address(self) -> tuple[str, int]:
        return self._monitor.address

    # Runs in the monitor thread: must not block (deque.append is atomic).
    def _on_sample(self, sample: FriSample) -> None:
        self._count += 1
        if self._count % self._decimation == 0:
            if len(self._queue) == QUEUE_LIMIT:
                self._dropped += 1
            self._queue.append((time.time(), sample))

    def _drain(self) -> None:
        while self._queue:
            received_at, sample = self._queue.popleft()
            self._publish(received_at, sample)
        self._check_link()
        if self._count == 0 and self._stream_subscribers() != self._subscribers_reported:
            self._publish_diagnostics()   # a controller may wait for the recorder to match

    def _publish(self, received_at: float, sample: FriSample) -> None:
        stamp = _stamp(received_at)
        if len(sample.measured_position) == len(JOINT_NAMES):
            joints = JointState()
            joints.header.stamp = stamp
            joints.name = list(JOINT_NAMES)
            joints.position = list(sample.measured_position)
            if len(sample.measured_torque) == len(JOINT_NAMES):
                joints.effort = list(sample.measured_torque)
            self._joint_pub.publish(joints)
        if len(sample.external_torque) == len(JOINT_NAMES):
            external = JointState()
            external.header.stamp = stamp
            external.name = list(JOINT_NAMES)
            external.effort = list(sample.external_torque)
            self._external_pub.publish(external)
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            force: tuple[float, ...]
            if len(sample.external_force) == 6:
                force = sample.external_force
                wrench.header.frame_id = self._measured_frame
                self._wrench_source = "measured"
            elif len(sample.measured_position) == len(JOINT_NAMES):
                try:
                    force = tuple(map(float, estimate_wrench(
                        sample.measured_position, sample.external_torque, self._damping,
                        self._model)))
                except ValueError:
                    force = ()
                wrench.header.frame_id = self._estimated_frame
                self._wrench_source = "estimated"
            else:
                force = ()
            if force:
                w = wrench.wrench
                w.force.x, w.force.y, w.force.z = force[0], force[1], force[2]
                w.torque.x, w.torque.y, w.torque.z = force[3], force[4], force[5]
                self._wrench_pub.publish(wrench)
        self._state_pub.publish(self._state_message(sample, stamp, connected=True))
        if not self._connected:
            self._connected = True
            self.get_logger().info(f"FRI {sample.version.value} session: "
                                   f"{sample.session_state.name}, {sample.quality.name}")
            self._publish_diagnostics()

    def _state_message(self, sample: FriSample | None, stamp: Time, connected: bool) -> FriState:
        stats = self._monitor.stats()
        message = FriState()
        message.header.stamp = stamp
        message.connected = connected
        message.wrench_source = self._wrench_source
        message.received = stats.received
        message.replied = stats.replied
        message.decode_errors = stats.decode_errors
        message.refused_commanding = stats.refused_commanding
        message.missed_incoming = stats.missed_incoming
        if sample is not None:
            message.version = sample.version.value
            message.session_state = int(sample.session_state)
            message.session_state_name = sample.session_state.name
            message.quality = int(sample.quality)
            message.quality_name = sample.quality.name
            message.send_period_ms = sample.send_period_ms
            message.receive_multiplier = sample.receive_multiplier
            message.sequence_counter = sample.sequence_counter
        return message

    def _check_link(self) -> bool:
        _, received = self._monitor.latest()
        alive = received > 0 and time.monotonic() - received <= self._link_timeout_s
        if self._connected and not alive:
            self._connected = False
            self.get_logger().warning(
                f"FRI link lost: no monitoring message for {self._link_timeout_s:g} s")
            self._publish_idle_state()
            self._publish_diagnostics()
        return alive

    def _periodic(self) -> None:
        if not self._check_link():
            self._publish_idle_state()
        self._publish_diagnostics()

    def _publish_idle_state(self) -> None:
        sample, _ = self._monitor.latest()
        self._state_pub.publish(self._state_message(
            sample, _stamp(time.time()), connected=False))

    def _publish_diagnostics(self) -> None:
        stats = self._monitor.stats()
        sample, _ = self._monitor.latest()
        status = DiagnosticStatus(name="fri_monitor: FRI session", hardware_id="kuka_lbr")
        if not self._connected or sample is None:
            status.level = DiagnosticStatus.ERROR
            status.message = "no FRI link" if sample is None else "FRI link lost"
        elif sample.session_state.commanding:
            status.level = DiagnosticStatus.ERROR
            status.message = f"{sample.session_state.name}: monitor refuses to command"
        elif sample.quality < Quality.GOOD or sample.session_state is not \
                SessionState.MONITORING_READY:
            status.level = DiagnosticStatus.WARN
            status.message = f"{sample.session_state.name}, quality {sample.quality.name}"
        else:
            status.level = DiagnosticStatus.OK
            status.message = f"{sample.session_state.name}, quality {sample.quality.name}"
        values = {
            "version": sample.version.value if sample else "",
            "session_state": sample.session_state.name if sample else "",
            "quality": sample.quality.name if sample else "",
            "send_period_ms": str(sample.send_period_ms) if sample else "",
            "wrench_source": self._wrench_source, "received": str(stats.received),
            "replied": str(stats.replied), "decode_errors": str(stats.decode_errors),
            "refused_commanding": str(stats.refused_commanding),
            "missed_incoming": str(stats.missed_incoming),
            "publish_queue_dropped": str(self._dropped), "last_error": stats.last_error,
            "peer": f"{stats.peer[0]}:{stats.peer[1]}" if stats.peer else "",
            "stream_subscribers": str(self._stream_subscribers()),
            "address": "{}:{}".format(*self._monitor.address),
            "node": self.get_fully_qualified_name(),
        }
        self._subscribers_reported = int(values["stream_subscribers"])
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _stream_subscribers(self) -> int:
        """Fewest subscriptions matched by any of the four stream publishers (0: one stream
        reaches nobody, e.g. no recorder yet; samples published before a match are lost to it)."""
        publishers = (self._joint_pub, self._external_pub, self._wrench_pub, self._state_pub)
        return min(listeners(self, publisher.topic_name, publisher.get_subscription_count())
                   for publisher in publishers)

    def destroy_node(self) -> None:
        """Stop receiving, publish what is queued and a last state, wait for the acks."""
        started = time.monotonic()
        self._monitor.close()
        for timer in (self._drain_timer, self._diagnostics_timer):
            timer.cancel()   # the flush below publishes the rest, alone
        closed = time.monotonic()
        published, acked = self._flush_on_close()
        self.get_logger().info(
            f"FRI monitor stopped: receiving closed in {closed - started:.3f} s, {published} "
            f"queued samples published, streams acknowledged: {acked} "
            f"({time.monotonic() - started:.3f} s in all)")
        super().destroy_node()

    def _flush_on_close(self) -> tuple[int, bool]:
        """Publish the queue and a last state; (samples published, all acknowledged in time)."""
        from rclpy.duration import Duration

        published = 0
        try:
            while self._queue:
                received_at, sample = self._queue.popleft()
                self._publish(received_at, sample)
                published += 1
            if self._monitor.stats().received:
                self._publish_idle_state()
            deadline = time.monotonic() + ACK_TIMEOUT_S
            acked = True
            for publisher in (self._joint_pub, self._external_pub, self._wrench_pub,
                              self._state_pub):
                remaining = max(0.0, deadline - time.monotonic())
                acked = publisher.wait_for_all_acked(Duration(seconds=remaining)) and acked
            return published, acked
        except Exception as error:  # noqa: BLE001 - shutting down: report, never hang
            self.get_logger().warning(f"FRI streams not flushed on shutdown: {error}")
            return published, False


#: GIL switch interval of the node's process (CPython's default is 5 ms): the reply thread
#: must get the interpreter within a fraction of the 1-10 ms send period while the executor
#: thread publishes.
SWITCH_INTERVAL_S: Final = 0.0005


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run pegimp_ros fri_monitor``."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node(FriMonitorNode, args, parameters=FRI_MONITOR_PARAMETERS,
                    summary="Answers the robot's FRI monitoring messages (monitor only, never "
                            "commands) and publishes joint states, external torques, wrench "
                            "and FRI session state.")


if __name__ == "__main__":
    raise SystemExit(main())
