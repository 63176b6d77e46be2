"""``robot_bridge``: runs each TrialCommand on a robot backend and reports a TrialResult.

Subscribes ``pegimp/trial_command``; publishes ``pegimp/wrench`` (sensor-data QoS) during trials,
``pegimp/trial_result`` (reliable; exactly one result per command, echoing campaign_id, trial_id
and attempt) and ``/diagnostics``. An invalid parameter set is answered REJECTED and never reaches
the backend; a command while a trial runs is REJECTED; shutdown aborts a running trial.

Whatever goes wrong, each command gets exactly one result: REJECTED when it cannot run (invalid
set, peg or time limit, busy, shutting down), ABORTED when the backend failed while running it.
The trial worker never dies; ``/diagnostics`` goes ERROR while the bridge cannot work.
"""

from __future__ import annotations

import math
import queue
import threading
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.duration import Duration
from rclpy.node import Node

from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import ImpedanceError, validate_peg
from pegimp_ros.nodes.common import (
    DIAGNOSTICS_TOPIC,
    RELIABLE_QOS,
    SENSOR_QOS,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    WRENCH_TOPIC,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    result_qos,
    run_node,
)
from pegimp_ros.nodes.convert import (
    parameters_from_msg,
    result_for_command,
    result_from_report,
    wrench_to_msg,
)
from pegimp_ros.robot.base import ConnectionState, Outcome, RobotBackend, TrialRequest, WrenchSample
from pegimp_ros.robot.errors import InvalidRequestError, RobotBusyError, RobotError
from pegimp_ros.robot.registry import BACKENDS, open_backend
from pegimp_ros.robot.sunrise.protocol import FriStatus

BRIDGE_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("backend", "sim", "robot backend", choices=tuple(BACKENDS)),
    ParameterSpec("host", "127.0.0.1", "address of the Sunrise application (sunrise backend)"),
    ParameterSpec("port", 30001, "TCP port of the Sunrise application", 1, 65535),
    ParameterSpec("replay_data", "",
                  "recorded data the replay backend answers from: a directory of the authors' "
                  "parameters_<peg>.txt, one such file, a bag or a campaign directory (replay)"),
    ParameterSpec("seed", 0, "seed of the simulated robot (sim, replay, physics)", 0, 2**31 - 1),
    ParameterSpec("time_scale", 1.0,
                  "simulated time per wall time: 1 = real time, 0 = as fast as possible "
                  "(sim, replay, physics)",
                  0.0, 1000.0),
    ParameterSpec("wrench_rate_hz", 100.0,
                  "wrench samples per second of trial time (sim, replay, physics); 0 streams "
                  "none", 0.0, 1000.0),
    ParameterSpec("frame_id", "lbr_tcp", "frame_id of the published wrench"),
    ParameterSpec("force_limit_n", 55.0,
                  "insertion stops at this force along tool z, N (sim, replay, physics)",
                  1.0, 150.0),
    ParameterSpec("secret_file", "",
                  "file holding the Sunrise shared secret; empty: $PEGIMP_SUNRISE_SECRET_FILE or "
                  "$PEGIMP_SUNRISE_SECRET (sunrise)"),
    ParameterSpec("connect_timeout_s", 5.0, "TCP connect timeout (sunrise)", 0.1, 120.0),
    ParameterSpec("read_timeout_s", 2.0, "silence after which the link counts as lost (sunrise)",
                  0.1, 120.0),
    ParameterSpec("default_trial_timeout_s", 60.0,
                  "trial time limit when a command gives timeout_s = 0", 0.1, 3600.0),
    ParameterSpec("diagnostics_period_s", 1.0, "period of /diagnostics messages", 0.05, 60.0),
    ParameterSpec("result_history", 0,
                  "keep the last N results for subscribers that join or come back later "
                  "(transient-local; a cell on another PC); 0 = volatile", 0, 1000),
)

_JOIN_TIMEOUT_S: Final = 10.0
_ACK_TIMEOUT_S: Final = 0.7


@dataclass(frozen=True)
class BridgeConfig:
    """Validated parameters of the robot bridge."""

    backend: str
    host: str
    port: int
    replay_data: str
    seed: int
    time_scale: float
    wrench_rate_hz: float
    frame_id: str
    force_limit_n: float
    secret_file: str
    connect_timeout_s: float
    read_timeout_s: float
    default_trial_timeout_s: float
    diagnostics_period_s: float
    result_history: int = 0

    def backend_options(self) -> dict[str, Any]:
        simulated = {"seed": self.seed, "time_scale": self.time_scale,
                     "wrench_rate_hz": self.wrench_rate_hz, "force_limit_n": self.force_limit_n}
        if self.backend in ("sim", "physics"):
            return simulated
        if self.backend == "replay":
            if not self.replay_data:
                raise NodeParameterError("the replay backend needs replay_data (a path)")
            return {"replay_data": self.replay_data, **simulated}
        return {"host": self.host, "port": self.port,
                "connect_timeout_s": self.connect_timeout_s,
                "read_timeout_s": self.read_timeout_s, "secret_file": self.secret_file}


def _stamp_after(start_ns: int, seconds: float) -> Time:
    total = start_ns + int(seconds * 1e9)
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


class RobotBridge(Node):
    """Thin shell around a :class:`RobotBackend`: messages in, core calls, messages out."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("robot_bridge", **node_kwargs)
        self.config = BridgeConfig(**declare_parameters(self, BRIDGE_PARAMETERS))
        try:
            self._backend: RobotBackend = open_backend(self.config.backend,
                                                       **self.config.backend_options())
        except (RobotError, OSError, ValueError, ImportError) as error:
            raise NodeParameterError(f"cannot open the {self.config.backend} backend: {error}") \
                from error
        self._state_lock = threading.Lock()
        self._in_flight: TrialCommand | None = None
        self._trials_run = 0
        self._trials_rejected = 0
        self._last_outcome = ""
        self._last_error = ""
        self._failing = False
        self._fri_logged: FriStatus | None = None
        self._work: queue.Queue[TrialCommand] = queue.Queue(maxsize=1)
        self._stopping = threading.Event()

        self._result_pub = self.create_publisher(TrialResult, TRIAL_RESULT_TOPIC,
                                                 result_qos(self.config.result_history))
        self._wrench_pub = self.create_publisher(WrenchStamped, WRENCH_TOPIC, SENSOR_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._command_sub = self.create_subscription(
            TrialCommand, TRIAL_COMMAND_TOPIC, self._on_command, RELIABLE_QOS,
            callback_group=MutuallyExclusiveCallbackGroup())
        self._diagnostics_timer = self.create_timer(self.config.diagnostics_period_s,
                                                    self._publish_diagnostics)
        self._worker = threading.Thread(target=self._work_loop, name="robot_bridge-trials",
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"robot bridge ready: backend={self.config.backend} "
            + " ".join(f"{k}={v}" for k, v in self.config.backend_options().items())
            + f" frame_id={self.config.frame_id} commands on "
              f"{self.resolve_topic_name(TRIAL_COMMAND_TOPIC)}")

    # --- callbacks ------------------------------------------------------------------------------
    def _on_command(self, command: TrialCommand) -> None:
        try:
            self._accept_or_reject(command)
        except Exception as error:  # noqa: BLE001 - every command gets its one result
            self._note_internal_error(error)
            self._reject(command, f"bridge could not take the command: "
                                  f"{type(error).__name__}: {error}")

    def _accept_or_reject(self, command: TrialCommand) -> None:
        reason = self._command_problem(command)
        if reason:
            self._reject(command, f"invalid trial command: {reason}")
            return
        with self._state_lock:
            busy = self._in_flight
            if busy is None and not self._stopping.is_set():
                self._in_flight = command
        if self._stopping.is_set():
            self._reject(command, "bridge is shutting down")
        elif busy is not None:
            self._reject(command, f"busy: trial {busy.campaign_id}/{busy.trial_id} is running")
        elif not self._worker.is_alive():
            with self._state_lock:
                self._in_flight = None
            self._reject(command, "bridge cannot run trials: its trial worker has stopped")
        else:
            self.get_logger().info(f"trial {command.campaign_id}/{command.trial_id} attempt "
                                   f"{command.attempt} accepted")
            self._work.put_nowait(command)

    @staticmethod
    def _command_problem(command: TrialCommand) -> str:
        """Why ``command`` can never run, or ''."""
        try:
            parameters_from_msg(command.parameters)
            validate_peg(command.peg)
        except ImpedanceError as error:
            return str(error)
        timeout = command.timeout_s
        if math.isnan(timeout) or math.isinf(timeout) or timeout < 0.0:
            return f"timeout_s must be finite and >= 0 (0 = default), got {timeout}"
        return ""

    def _note_internal_error(self, error: BaseException) -> None:
        with self._state_lock:
            self._last_error = f"{type(error).__name__}: {error}"
            self._failing = True
        self.get_logger().error("internal error: " + "".join(
            traceback.format_exception(type(error), error, error.__traceback__)).rstrip())

    def _reject(self, command: TrialCommand, reason: str) -> None:
        with self._state_lock:
            self._trials_rejected += 1
        self.get_logger().warning(f"trial {command.campaign_id}/{command.trial_id} "
                                  f"rejected: {reason}")
        result = result_for_command(command, Outcome.REJECTED, reason, self.config.backend)
        result.command_invalid = reason.startswith("invalid trial command")
        self._publish_result(result)

    def _publish_result(self, result: TrialResult) -> None:
        if not result.header.stamp.sec and not result.header.stamp.nanosec:
            result.header.stamp = self.get_clock().now().to_msg()
        self._result_pub.publish(result)

    # --- trial worker ---------------------------------------------------------------------------
    def _work_loop(self) -> None:
        while not self._stopping.is_set():
            try:
                command = self._work.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                result = self._run(command)
            except Exception as error:  # noqa: BLE001 - the worker must never die
                self._note_internal_error(error)
                result = result_for_command(command, Outcome.ABORTED,
                                            f"bridge error: {type(error).__name__}: {error}",
                                            self.config.backend)
            finally:
                with self._state_lock:
                    self._in_flight = None
            self._publish_safely(result)
        # A command accepted just before shutdown still gets its one result.
        while True:
            try:
                command = self._work.get_nowait()
            except queue.Empty:
                break
            self._publish_safely(result_for_command(command, Outcome.ABORTED,
                                                    "bridge shut down before the trial started",
                                                    self.config.backend))

    def _publish_safely(self, result: TrialResult) -> None:
        try:
            self._publish_result(result)
        except Exception as error:  # noqa: BLE001 - the context may already be shut down
            self.get_logger().error(f"could not publish the result of trial "
                                    f"{result.campaign_id}/{result.trial_id}: {error}")

    def _run(self, command: TrialCommand) -> TrialResult:
        timeout = command.timeout_s if command.timeout_s > 0 else \
            self.config.default_trial_timeout_s
        request = TrialRequest(trial_id=command.trial_id, peg=command.peg,
                               parameters=parameters_from_msg(command.parameters),
                               timeout_s=timeout)
        start_ns = self.get_clock().now().nanoseconds
        frame_id = self.config.frame_id
        publish = self._wrench_pub.publish

        def on_wrench(sample: WrenchSample) -> None:
            publish(wrench_to_msg(sample, _stamp_after(start_ns, sample.t_s), frame_id))

        try:
            report = self._backend.run_trial(request, on_wrench=on_wrench)
        except (ImpedanceError, InvalidRequestError) as error:
            result = result_for_command(command, Outcome.REJECTED,
                                        f"invalid trial command: {error}", self.config.backend)
            result.command_invalid = True
            return result
        except RobotBusyError as error:
            return result_for_command(command, Outcome.REJECTED, f"busy: {error}",
                                      self.config.backend)
        except RobotError as error:
            with self._state_lock:
                self._last_error = str(error)
                self._failing = self._backend.closed
            return result_for_command(command, Outcome.ABORTED, f"robot error: {error}",
                                      self.config.backend)
        with self._state_lock:
            # A set the backend refused without running it (e.g. not in the replay data) is
            # no trial: it counts as rejected, not as run.
            if report.outcome is Outcome.REJECTED and not report.started:
                self._trials_rejected += 1
            else:
                self._trials_run += 1
            self._last_outcome = report.outcome.name
            self._failing = False
        stamp = _stamp_after(start_ns, max(report.duration_s, 0.0))
        if report.outcome is Outcome.ABORTED:
            self.get_logger().warning(f"trial {command.campaign_id}/{command.trial_id} "
                                      f"aborted: {report.detail}")
        result = result_from_report(command, report, stamp)
        result.wrench_samples_expected = int(report.expected_samples)
        result.trial_started = bool(report.started)
        result.command_invalid = bool(report.invalid)
        if not report.samples_complete:
            self.get_logger().warning(
                f"trial {command.campaign_id}/{command.trial_id}: wrench samples incomplete, "
                f"{report.wrench_samples} of {report.expected_samples} received")
        return result

    # --- diagnostics ----------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        state = self._backend.connection_state
        with self._state_lock:
            running = self._in_flight
            values = {
                "backend": self.config.backend,
                "connection": state.value,
                "trials_run": str(self._trials_run),
                "trials_rejected": str(self._trials_rejected),
                "last_outcome": self._last_outcome,
                "last_error": self._last_error,
                "running_trial": "" if running is None else
                f"{running.campaign_id}/{running.trial_id}",
            }
            failing = self._failing
        level = {ConnectionState.CONNECTED: DiagnosticStatus.OK,
                 ConnectionState.CONNECTING: DiagnosticStatus.WARN}.get(
                     state, DiagnosticStatus.ERROR)
        message = state.value
        if not self._worker.is_alive() and not self._stopping.is_set():
            level, message = DiagnosticStatus.ERROR, "trial worker stopped; no trial can run"
        elif failing:
            level, message = DiagnosticStatus.ERROR, f"bridge error: {values['last_error']}"
        fri = self._robot_fri()
        if fri is not None:
            values.update(fri.diagnostic_values())
            if fri.state == "error" and level == DiagnosticStatus.OK:
                level, message = DiagnosticStatus.WARN, f"{message}; robot FRI session error"
        elif hasattr(self._backend, "fri_status"):
            values["fri_state"] = "unknown (robot not connected)"
        status = DiagnosticStatus(
            level=level, name=f"{self.get_fully_qualified_name()}: robot connection",
            message=message, hardware_id=self.config.backend,
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _robot_fri(self) -> FriStatus | None:
        """The robot application's FRI session (sunrise backend), logged when it changes."""
        fri = getattr(self._backend, "fri_status", None)
        if not isinstance(fri, FriStatus):
            self._fri_logged = None
            return None
        if fri != self._fri_logged:
            self._fri_logged = fri
            log = self.get_logger().warning if fri.state == "error" else self.get_logger().info
            log(f"robot FRI session: {fri.describe()}")
        return fri

    # --- shutdown -------------------------------------------------------------------------------
    def destroy_node(self) -> None:
        """Abort a running trial, publish its ABORTED result, close the backend, then destroy."""
        self._stopping.set()
        backend = getattr(self, "_backend", None)
        if backend is not None:
            backend.close()
        worker = getattr(self, "_worker", None)
        if worker is not None:
            worker.join(timeout=_JOIN_TIMEOUT_S)
            if worker.is_alive():
                self.get_logger().error("trial worker did not stop in time")
        publisher = getattr(self, "_result_pub", None)
        if publisher is not None:
            # A reliable result still unacknowledged would die with this process: the
            # scheduler and the recorder must both have it.
            try:
                if not publisher.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT_S)):
                    self.get_logger().warning(
                        f"not every subscriber acknowledged the last results within "
                        f"{_ACK_TIMEOUT_S:g} s")
            except Exception as error:  # noqa: BLE001 - the context may be shut down already
                self.get_logger().warning(f"could not wait for result acknowledgements: {error}")
        super().destroy_node()

    @property
    def backend(self) -> RobotBackend:
        return self._backend

    @property
    def trials_run(self) -> int:
        """Trials handed to the backend since start."""
        with self._state_lock:
            return self._trials_run


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run pegimp_ros robot_bridge``."""
    return run_node(RobotBridge, args, parameters=BRIDGE_PARAMETERS,
                    summary="Runs each TrialCommand on a robot backend (sim, sunrise, replay or "
                            "physics) and "
                            "publishes its TrialResult and wrench stream.")


if __name__ == "__main__":
    raise SystemExit(main())
