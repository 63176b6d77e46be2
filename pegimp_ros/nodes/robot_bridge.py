"""``robot_bridge``: runs each TrialCommand on a robot backend and reports a TrialResult.

Subscribes ``pegimp/trial_command``; publishes ``pegimp/wrench`` (sensor-data QoS) during trials,
``pegimp/trial_result`` (reliable; exactly one result per command, echoing campaign_id, trial_id
and attempt) and ``/diagnostics`` (with this PC's ``host`` and, once the robot application
introduced itself, ``robot_application`` and ``robot_protocol_version``). A command is checked
once, as it comes in (:func:`~pegimp_ros.nodes.convert.request_from_command`): an invalid
parameter set, peg or time limit is answered REJECTED and never reaches the backend; a command
while a trial runs is REJECTED; shutdown aborts a running trial. The parameters are the
registry's: ``backend`` and each registered backend's declared options
(:func:`bridge_parameters`).

Whatever goes wrong, each command gets exactly one result: REJECTED when it cannot run (invalid
set, peg or time limit, busy, shutting down), ABORTED when the backend failed while running it.
The trial worker never dies; ``/diagnostics`` goes ERROR while the bridge cannot work.

A configuration the robot refused for good (the shared secret, the protocol version:
:class:`~pegimp_ros.robot.errors.RobotConfigurationError`) is no outage: the bridge publishes
it in ``/diagnostics`` (``configuration_error``), prints it as its last line and exits with
``ExitCode.CONFIGURATION`` (78), which ``pegimp campaign`` does not restart.
"""

from __future__ import annotations

import queue
import socket
import threading
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import ImpedanceError
from pegimp_ros.core.outcome import Outcome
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
    wait_delivered,
)
from pegimp_ros.nodes.convert import NotRun, request_from_command, trial_result, wrench_to_msg
from pegimp_ros.robot.base import (
    ConnectionState,
    FriSessionState,
    OptionValue,
    ReportsFriStatus,
    ReportsRobotApplication,
    RobotBackend,
    TrialRequest,
    WrenchSample,
)
from pegimp_ros.robot.errors import (
    BackendOptionError,
    InvalidRequestError,
    RobotBusyError,
    RobotConfigurationError,
    RobotError,
)
from pegimp_ros.robot.registry import (
    BACKENDS,
    all_backend_options,
    backend_arguments,
    backend_help,
    open_backend,
)

#: The bridge's own parameters; the backends' options come from the registry.
COMMON_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("frame_id", "lbr_tcp", "frame_id of the published wrench"),
    ParameterSpec("default_trial_timeout_s", 60.0,
                  "trial time limit when a command gives timeout_s = 0", 0.1, 3600.0),
    ParameterSpec("diagnostics_period_s", 1.0, "period of /diagnostics messages", 0.05, 60.0),
    ParameterSpec("result_history", 0,
                  "keep the last N results for subscribers that join or come back later "
                  "(transient-local; a cell on another PC); 0 = volatile", 0, 1000),
)


def bridge_parameters() -> tuple[ParameterSpec, ...]:
    """The bridge's parameter table, from the registry as it is now: ``backend`` (one of the
    registered names), every option of every registered backend (once, naming the backends
    that take it), then :data:`COMMON_PARAMETERS`."""
    backend = ParameterSpec("backend", "sim", f"robot backend: {backend_help()}",
                            choices=tuple(BACKENDS))
    options = tuple(ParameterSpec(option.name, option.default,
                                  f"{option.help} ({', '.join(users)})",
                                  option.min_value, option.max_value)
                    for option, users in all_backend_options())
    return (backend, *options, *COMMON_PARAMETERS)


#: The parameter table of the registered backends (``--help``, the shipped config file).
BRIDGE_PARAMETERS: Final[tuple[ParameterSpec, ...]] = bridge_parameters()

_JOIN_TIMEOUT_S: Final = 10.0
_ACK_TIMEOUT_S: Final = 0.7
#: How often the bridge looks for a refused configuration (it then exits).
_REFUSAL_CHECK_S: Final = 0.2


@dataclass(frozen=True)
class BridgeConfig:
    """Validated parameters of the robot bridge."""

    backend: str
    frame_id: str
    default_trial_timeout_s: float
    diagnostics_period_s: float
    result_history: int
    #: The chosen backend's declared options, as its constructor takes them.
    backend_options: Mapping[str, OptionValue]

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> BridgeConfig:
        """The configuration from the declared parameters' ``values``.

        :raises NodeParameterError: the chosen backend lacks a required option.
        """
        try:
            options = backend_arguments(values["backend"], values)
        except BackendOptionError as error:
            raise NodeParameterError(str(error)) from error
        return cls(backend=values["backend"], frame_id=values["frame_id"],
                   default_trial_timeout_s=values["default_trial_timeout_s"],
                   diagnostics_period_s=values["diagnostics_period_s"],
                   result_history=values["result_history"], backend_options=options)


def _stamp_after(start_ns: int, seconds: float) -> Time:
    total = start_ns + int(seconds * 1e9)
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


class RobotBridge(Node):
    """Thin shell around a :class:`RobotBackend`: messages in, core calls, messages out."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("robot_bridge", **node_kwargs)
        self.config = BridgeConfig.from_parameters(declare_parameters(self, bridge_parameters()))
        try:
            self._backend: RobotBackend = open_backend(self.config.backend,
                                                       **self.config.backend_options)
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
        self._fri_logged: FriSessionState | None = None
        self._host = socket.gethostname()
        self._work: queue.Queue[tuple[TrialCommand, TrialRequest]] = queue.Queue(maxsize=1)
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
        self._refusal_timer = self.create_timer(_REFUSAL_CHECK_S, self._end_if_refused)
        self._worker = threading.Thread(target=self._work_loop, name="robot_bridge-trials",
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"robot bridge ready: backend={self.config.backend} "
            + " ".join(f"{k}={v}" for k, v in self.config.backend_options.items())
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
        try:
            request = request_from_command(command, self.config.default_trial_timeout_s)
        except (ImpedanceError, InvalidRequestError) as error:
            self._reject(command, f"invalid trial command: {error}", invalid=True)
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
            self._work.put_nowait((command, request))

    def _note_internal_error(self, error: BaseException) -> None:
        with self._state_lock:
            self._last_error = f"{type(error).__name__}: {error}"
            self._failing = True
        self.get_logger().error("internal error: " + "".join(
            traceback.format_exception(type(error), error, error.__traceback__)).rstrip())

    def _reject(self, command: TrialCommand, reason: str, invalid: bool = False) -> None:
        with self._state_lock:
            self._trials_rejected += 1
        self.get_logger().warning(f"trial {command.campaign_id}/{command.trial_id} "
                                  f"rejected: {reason}")
        self._result_pub.publish(self._not_run(command, NotRun(Outcome.REJECTED, reason,
                                                               invalid)))

    def _not_run(self, command: TrialCommand, end: NotRun) -> TrialResult:
        """The result of a command that did not run on the backend, stamped now."""
        return trial_result(command, end, self.config.backend, self.get_clock().now().to_msg())

    # --- trial worker ---------------------------------------------------------------------------
    def _work_loop(self) -> None:
        while not self._stopping.is_set():
            try:
                command, request = self._work.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                result = self._run(command, request)
            except Exception as error:  # noqa: BLE001 - the worker must never die
                self._note_internal_error(error)
                result = self._not_run(command, NotRun(
                    Outcome.ABORTED, f"bridge error: {type(error).__name__}: {error}"))
            finally:
                with self._state_lock:
                    self._in_flight = None
            self._publish_safely(result)
        # A command accepted just before shutdown still gets its one result.
        while True:
            try:
                command, _ = self._work.get_nowait()
            except queue.Empty:
                break
            self._publish_safely(self._not_run(command, NotRun(
                Outcome.ABORTED, "bridge shut down before the trial started")))

    def _publish_safely(self, result: TrialResult) -> None:
        try:
            self._result_pub.publish(result)
        except Exception as error:  # noqa: BLE001 - the context may already be shut down
            self.get_logger().error(f"could not publish the result of trial "
                                    f"{result.campaign_id}/{result.trial_id}: {error}")

    def _run(self, command: TrialCommand, request: TrialRequest) -> TrialResult:
        start_ns = self.get_clock().now().nanoseconds
        frame_id = self.config.frame_id
        publish = self._wrench_pub.publish

        def on_wrench(sample: WrenchSample) -> None:
            publish(wrench_to_msg(sample, _stamp_after(start_ns, sample.t_s), frame_id))

        try:
            report = self._backend.run_trial(request, on_wrench=on_wrench)
        except ImpedanceError as error:
            # The Sunrise encoder, the last guard before the robot's socket, refused the set.
            return self._not_run(command, NotRun(Outcome.REJECTED,
                                                 f"invalid trial command: {error}", invalid=True))
        except RobotBusyError as error:
            return self._not_run(command, NotRun(Outcome.REJECTED, f"busy: {error}"))
        except RobotError as error:
            with self._state_lock:
                self._last_error = str(error)
                self._failing = self._backend.closed
            return self._not_run(command, NotRun(Outcome.ABORTED, f"robot error: {error}"))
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
        if not report.samples_complete:
            self.get_logger().warning(
                f"trial {command.campaign_id}/{command.trial_id}: wrench samples incomplete, "
                f"{report.wrench_samples} of {report.expected_samples} received")
        return trial_result(command, report, self.config.backend, stamp)

    def _end_if_refused(self) -> None:
        """Raise the backend's refused configuration, after saying so in ``/diagnostics``
        (:func:`main` turns it into the bridge's one last line and exit code)."""
        refused = self._backend.configuration_error
        if refused is not None:
            self._publish_diagnostics()
            raise refused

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
        values["host"] = self._host
        values.update(self._robot_application())
        level = {ConnectionState.CONNECTED: DiagnosticStatus.OK,
                 ConnectionState.CONNECTING: DiagnosticStatus.WARN}.get(
                     state, DiagnosticStatus.ERROR)
        message = state.value
        if not self._worker.is_alive() and not self._stopping.is_set():
            level, message = DiagnosticStatus.ERROR, "trial worker stopped; no trial can run"
        elif failing:
            level, message = DiagnosticStatus.ERROR, f"bridge error: {values['last_error']}"
        refused = self._backend.configuration_error
        if refused is not None:
            values["configuration_error"] = str(refused)
            level, message = DiagnosticStatus.ERROR, f"configuration refused: {refused}"
        fri = self._robot_fri()
        if fri is not None:
            values.update(fri.diagnostic_values())
            if fri.state == "error" and level == DiagnosticStatus.OK:
                level, message = DiagnosticStatus.WARN, f"{message}; robot FRI session error"
        elif isinstance(self._backend, ReportsFriStatus):
            values["fri_state"] = "unknown (robot not connected)"
        status = DiagnosticStatus(
            level=level, name=f"{self.get_fully_qualified_name()}: robot connection",
            message=message, hardware_id=self.config.backend,
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _robot_application(self) -> dict[str, str]:
        """The robot application and protocol version (a backend that talks to one, once it
        introduced itself)."""
        backend = self._backend
        if not isinstance(backend, ReportsRobotApplication):
            return {}
        application = backend.robot_application
        if application is None:
            return {}
        return {"robot_application": application.name,
                "robot_protocol_version": str(application.protocol_version)}

    def _robot_fri(self) -> FriSessionState | None:
        """The robot application's FRI session (a backend that reports it), logged when it
        changes."""
        backend = self._backend
        fri = backend.fri_status if isinstance(backend, ReportsFriStatus) else None
        if fri is None:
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
                if not wait_delivered([publisher], _ACK_TIMEOUT_S):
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
    return run_node(RobotBridge, args, parameters=bridge_parameters(),
                    refusals=(RobotConfigurationError,),
                    summary=f"Runs each TrialCommand on a robot backend ({', '.join(BACKENDS)}) "
                            f"and publishes its TrialResult and wrench stream.")


if __name__ == "__main__":
    raise SystemExit(main())
