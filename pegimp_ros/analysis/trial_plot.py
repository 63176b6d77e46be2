"""One trial from a bag: FRI joint torques next to the wrench (``pegimp analyze --trial N``).

The trial's window runs from its TrialCommand to its TrialResult (the last attempt recorded);
inside it the cell's FRI streams (``<ns>/pegimp/fri/external_torque``, ``<ns>/pegimp/joint_states``
efforts, ``<ns>/pegimp/fri/wrench``) and the bridge's Algorithm-1 wrench (``<ns>/pegimp/wrench``)
are read with rosbags and drawn on one time axis: the robot's trial time. The bridge's wrench
carries it in its stamps (the bridge's clock at the trial's start plus the robot's sample
time); the FRI streams, stamped on receipt, are mapped onto it by a line fitted to the bridge
wrench's (receive time, trial time) pairs, or by the trial's duration on the robot over its
recorded span when there is no bridge wrench. With ``--time-scale 0.1`` a 22 s trial so reads
22 s, not the 2.2 s it took on the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pegimp_ros.analysis.figures import _figure, _save
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.outcome import Outcome


class TrialPlotError(PegimpError, ValueError):
    """The bags cannot give the requested trial's plot (one-line reason)."""


@dataclass
class TrialStreams:
    """The series of one trial, times in s of the robot's trial time (see the module)."""

    trial_id: int
    namespace: str
    outcome: int
    start_ns: int
    end_ns: int
    duration_s: float = float("nan")  #: the trial's duration on the robot (TrialResult)
    external: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    measured: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    fri_wrench: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    bridge_wrench: list[tuple[float, Sequence[float]]] = field(default_factory=list)


@dataclass(frozen=True)
class _Window:
    namespace: str
    outcome: int
    start_ns: int  #: receive time of the command
    end_ns: int  #: receive time of the result
    robot_start_ns: int  #: the bridge's clock at the trial's start (result stamp - duration)
    duration_s: float


def _window(bags: Sequence[Path], trial_id: int) -> _Window:
    """The receive times and the robot's timing of the trial's last recorded attempt."""
    from rosbags.highlevel import AnyReader

    commands: dict[tuple[str, int], int] = {}
    found: _Window | None = None
    with AnyReader(list(bags)) as reader:
        wanted = [c for c in reader.connections
                  if c.topic.endswith(("/pegimp/trial_command", "/pegimp/trial_result"))]
        for connection, timestamp, raw in reader.messages(connections=wanted):
            message: Any = reader.deserialize(raw, connection.msgtype)
            if int(message.trial_id) != trial_id:
                continue
            namespace = connection.topic.rsplit("/pegimp/", 1)[0]
            key = (namespace, int(message.attempt))
            if connection.topic.endswith("/trial_command"):
                commands[key] = timestamp
            else:
                duration = float(message.duration_s)
                known = math.isfinite(duration) and duration > 0
                start = commands.get(key, timestamp - int(duration * 1e9) if known else timestamp)
                stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
                found = _Window(namespace, int(message.outcome), start, timestamp,
                                stamp - int(duration * 1e9) if known else 0,
                                duration if known else math.nan)
    if found is None:
        raise TrialPlotError(f"trial {trial_id}: no TrialResult for it in the bag")
    return found


def _robot_clock(window: _Window, pairs: list[tuple[int, float]]) -> tuple[float, float]:
    """``(a, b)`` of robot trial time = a * (receive time - command receive time) / 1e9 + b."""
    if len(pairs) >= 2:
        received = np.array([(at - window.start_ns) / 1e9 for at, _ in pairs])
        robot = np.array([t for _, t in pairs])
        if np.ptp(received) > 0:
            slope, intercept = np.polyfit(received, robot, 1)
            return float(slope), float(intercept)
    span = (window.end_ns - window.start_ns) / 1e9
    if math.isfinite(window.duration_s) and span > 0:
        return window.duration_s / span, 0.0
    return 1.0, 0.0


def load_trial(bags: Sequence[Path], trial_id: int) -> TrialStreams:
    """Read the trial's window and its FRI and wrench streams from ``bags``.

    :raises TrialPlotError: a bag cannot be read (unfinished, damaged), no such trial, or no
        FRI joint torques in its window.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    from pegimp_ros.records import RecordsError
    from pegimp_ros.records.bags import bag_sources

    try:
        sources = [source for bag in bags for source in bag_sources(bag)]
        window = _window(sources, trial_id)
    except RecordsError as error:
        raise TrialPlotError(str(error)) from error
    except (AnyReaderError, ReaderError, OSError) as error:
        raise TrialPlotError(f"cannot read {', '.join(map(str, bags))}: {error}") from error
    streams = TrialStreams(trial_id, window.namespace, window.outcome, window.start_ns,
                           window.end_ns, window.duration_s)
    bridge = f"{window.namespace}/pegimp/wrench"
    targets = {f"{window.namespace}/pegimp/fri/external_torque": streams.external,
               f"{window.namespace}/pegimp/joint_states": streams.measured,
               f"{window.namespace}/pegimp/fri/wrench": streams.fri_wrench, bridge: []}
    received: dict[str, list[tuple[int, Sequence[float]]]] = {t: [] for t in targets}
    pairs: list[tuple[int, float]] = []  # the bridge wrench: (receive time, robot trial time)
    with AnyReader(sources) as reader:
        wanted = [c for c in reader.connections if c.topic in targets]
        for connection, timestamp, raw in reader.messages(connections=wanted,
                                                          start=window.start_ns,
                                                          stop=window.end_ns + 1):
            message: Any = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == "sensor_msgs/msg/JointState":
                received[connection.topic].append((timestamp, tuple(message.effort)))
                continue
            force, torque = message.wrench.force, message.wrench.torque
            values = (force.x, force.y, force.z, torque.x, torque.y, torque.z)
            if connection.topic == bridge and window.robot_start_ns:
                stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
                pairs.append((timestamp, (stamp - window.robot_start_ns) / 1e9))
                streams.bridge_wrench.append((pairs[-1][1], values))
            else:
                received[connection.topic].append((timestamp, values))
    slope, intercept = _robot_clock(window, pairs)
    for topic, rows in received.items():
        series = streams.bridge_wrench if topic == bridge else targets[topic]
        series += [(slope * (at - window.start_ns) / 1e9 + intercept, v) for at, v in rows]
    if not streams.external and not streams.measured:
        raise TrialPlotError(f"trial {trial_id}: the bag has no FRI joint torques in its window "
                             f"(record them with `pegimp campaign --fri`)")
    return streams


def _series(rows: list[tuple[float, Sequence[float]]]) -> tuple[np.ndarray, np.ndarray]:
    if not rows:
        return np.zeros(0), np.zeros((0, 7))
    return np.array([t for t, _ in rows]), np.array([v for _, v in rows], dtype=float)


def trial_title(streams: TrialStreams) -> str:
    """``trial 1: FAILURE, 22.7 s on the robot`` (with the cell's namespace when it has one)."""
    outcome = (Outcome(streams.outcome).name if streams.outcome in Outcome._value2member_map_
               else str(streams.outcome))
    cell = f" ({streams.namespace})" if streams.namespace else ""
    duration = (f", {streams.duration_s:.1f} s on the robot"
                if math.isfinite(streams.duration_s) else "")
    return f"trial {streams.trial_id}{cell}: {outcome}{duration}"


def draw_trial(streams: TrialStreams) -> Any:
    """The figure: external joint torques, measured joint torques, wrench (force); each
    panel's legend beside it, outside the traces."""
    figure = _figure(9.0, 8.0, top=0.93, bottom=0.07, left=0.09, right=0.82, hspace=0.35)
    figure.suptitle(trial_title(streams))
    axes = figure.subplots(3, 1, sharex=True)
    for ax, rows, title in ((axes[0], streams.external, "external joint torque (FRI)"),
                            (axes[1], streams.measured, "measured joint torque (FRI)")):
        t, values = _series(rows)
        for joint in range(values.shape[1]):
            ax.plot(t, values[:, joint], lw=0.8, label=f"A{joint + 1}")
        ax.set_ylabel("Nm")
        ax.set_title(title, fontsize=9)
    ax = axes[2]
    for rows, style, source in ((streams.bridge_wrench, "-", "bridge"),
                                (streams.fri_wrench, "--", "FRI")):
        t, values = _series(rows)
        for axis, name in enumerate("xyz"):
            if values.size:
                ax.plot(t, values[:, axis], style, lw=0.8, label=f"F{name} {source}")
    ax.set_ylabel("N")
    ax.set_xlabel("trial time on the robot (s)")
    ax.set_title("wrench: Algorithm-1 stream of the bridge and FRI", fontsize=9)
    for ax in axes:
        if ax.get_lines():
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0)
    return figure


def plot_trial(streams: TrialStreams, path: Path) -> Path:
    """Draw the trial (:func:`draw_trial`) into the PNG ``path``."""
    return _save(draw_trial(streams), path)
