"""Conversions between pegimp_msgs messages and the ROS-free core types."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3, Wrench, WrenchStamped

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.msg import TrialCommand, TrialResult
from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.robot.base import BackendResult, Outcome, WrenchSample


def parameters_from_msg(msg: ImpedanceParametersMsg) -> ImpedanceParameters:
    """Validate a parameter message; raises ImpedanceError naming the bad field."""
    return ImpedanceParameters.from_message(msg)


def parameters_to_msg(parameters: ImpedanceParameters) -> ImpedanceParametersMsg:
    return ImpedanceParametersMsg(**parameters.as_dict())


def result_for_command(command: TrialCommand, outcome: Outcome, detail: str,
                       backend: str) -> TrialResult:
    """A result without a trial run (REJECTED, or ABORTED before start), echoing the command."""
    result = TrialResult()
    result.campaign_id = command.campaign_id
    result.trial_id = command.trial_id
    result.attempt = command.attempt
    result.peg = command.peg
    result.parameters = command.parameters
    result.outcome = int(outcome)
    result.detail = detail
    result.duration_s = 0.0
    result.insertion_depth_m = math.nan
    result.final_z_m = math.nan
    result.backend = backend
    return result


def result_from_report(command: TrialCommand, report: BackendResult, stamp: Time) -> TrialResult:
    """The TrialResult for a finished trial."""
    result = result_for_command(command, report.outcome, report.detail, report.backend)
    result.header.stamp = stamp
    result.header.frame_id = command.header.frame_id
    result.parameters = parameters_to_msg(report.parameters)
    result.duration_s = float(report.duration_s)
    result.insertion_depth_m = float(report.insertion_depth_m)
    result.final_z_m = float(report.final_z_m)
    result.peak_wrench = Wrench(force=Vector3(x=report.peak_force[0], y=report.peak_force[1],
                                              z=report.peak_force[2]),
                                torque=Vector3(x=report.peak_torque[0], y=report.peak_torque[1],
                                               z=report.peak_torque[2]))
    result.wrench_samples = int(report.wrench_samples)
    return result


def wrench_to_msg(sample: WrenchSample, stamp: Time, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.wrench.force = Vector3(x=sample.force[0], y=sample.force[1], z=sample.force[2])
    msg.wrench.torque = Vector3(x=sample.torque[0], y=sample.torque[1], z=sample.torque[2])
    return msg
