"""Conversions between pegimp_msgs messages and the ROS-free core types."""

from __future__ import annotations

import math
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3, Wrench, WrenchStamped

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import BackendResult, TrialRequest, WrenchSample


def parameters_from_msg(msg: ImpedanceParametersMsg) -> ImpedanceParameters:
    """Validate a parameter message; raises ImpedanceError naming the bad field."""
    return ImpedanceParameters.from_message(msg)


def parameters_to_msg(parameters: ImpedanceParameters) -> ImpedanceParametersMsg:
    return ImpedanceParametersMsg(**parameters.as_dict())


def request_from_command(command: TrialCommand, default_timeout_s: float) -> TrialRequest:
    """The command as a valid :class:`TrialRequest` (``timeout_s`` 0: ``default_timeout_s``).

    The one check of a command on its way in: the parameter set validates itself, the request
    its peg and time limit.

    :raises pegimp_ros.core.impedance.ImpedanceError: an invalid parameter set or peg.
    :raises pegimp_ros.robot.errors.InvalidRequestError: a time limit that is not finite and
        >= 0.
    """
    parameters = parameters_from_msg(command.parameters)
    timeout_s = default_timeout_s if command.timeout_s == 0.0 else command.timeout_s
    return TrialRequest(trial_id=command.trial_id, peg=command.peg, parameters=parameters,
                        timeout_s=timeout_s)


@dataclass(frozen=True)
class NotRun:
    """How a command ended without a trial on the backend: REJECTED before it ran (busy,
    shutting down, or ``invalid``: the command itself can never run), or ABORTED (the bridge
    failed or shut down first)."""

    outcome: Outcome
    detail: str
    #: True when the command itself can never run (invalid parameter set, peg or time limit).
    invalid: bool = False


def trial_result(command: TrialCommand, end: BackendResult | NotRun, backend: str,
                 stamp: Time) -> TrialResult:
    """The TrialResult answering ``command``, every field set, for a trial run or not run.

    Echoes the command's ids, peg and parameter set; ``backend`` is the registry name.
    """
    result = TrialResult()
    result.header.stamp = stamp
    result.header.frame_id = command.header.frame_id
    result.campaign_id = command.campaign_id
    result.trial_id = command.trial_id
    result.attempt = command.attempt
    result.peg = command.peg
    result.parameters = command.parameters
    result.outcome = int(end.outcome)
    result.detail = end.detail
    result.backend = backend
    result.command_invalid = bool(end.invalid)
    if isinstance(end, NotRun):
        result.duration_s = 0.0
        result.insertion_depth_m = math.nan
        result.final_z_m = math.nan
        result.peak_wrench = Wrench()
        result.wrench_samples = 0
        result.wrench_samples_expected = 0
        result.trial_started = False
        return result
    result.duration_s = float(end.duration_s)
    result.insertion_depth_m = float(end.insertion_depth_m)
    result.final_z_m = float(end.final_z_m)
    result.peak_wrench = Wrench(force=Vector3(x=end.peak_force[0], y=end.peak_force[1],
                                              z=end.peak_force[2]),
                                torque=Vector3(x=end.peak_torque[0], y=end.peak_torque[1],
                                               z=end.peak_torque[2]))
    result.wrench_samples = int(end.wrench_samples)
    result.wrench_samples_expected = int(end.expected_samples)
    result.trial_started = bool(end.started)
    return result


def wrench_to_msg(sample: WrenchSample, stamp: Time, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.wrench.force = Vector3(x=sample.force[0], y=sample.force[1], z=sample.force[2])
    msg.wrench.torque = Vector3(x=sample.torque[0], y=sample.torque[1], z=sample.torque[2])
    return msg
