"""One trial from a bag: FRI joint torques next to the wrench (``pegimp analyze --trial N``).

The trial's window runs from its TrialCommand to its TrialResult (the last attempt recorded);
inside it the cell's FRI streams (``<ns>/pegimp/fri/external_torque``, ``<ns>/pegimp/joint_states``
efforts, ``<ns>/pegimp/fri/wrench``) and the bridge's Algorithm-1 wrench (``<ns>/pegimp/wrench``)
are read with rosbags and drawn on one time axis (seconds since the command).
"""

from __future__ import annotations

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
    """The series of one trial, times in s since its command."""

    trial_id: int
    namespace: str
    outcome: int
    start_ns: int
    end_ns: int
    external: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    measured: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    fri_wrench: list[tuple[float, Sequence[float]]] = field(default_factory=list)
    bridge_wrench: list[tuple[float, Sequence[float]]] = field(default_factory=list)


def _window(bags: Sequence[Path], trial_id: int) -> tuple[str, int, int, int]:
    """(namespace, outcome, start ns, end ns) of the trial's last recorded attempt."""
    from rosbags.highlevel import AnyReader

    commands: dict[tuple[str, int], int] = {}
    found: tuple[str, int, int, int] | None = None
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
                start = commands.get(key, timestamp - int(message.duration_s * 1e9))
                found = (namespace, int(message.outcome), start, timestamp)
    if found is None:
        raise TrialPlotError(f"trial {trial_id}: no TrialResult for it in the bag")
    return found


def load_trial(bags: Sequence[Path], trial_id: int) -> TrialStreams:
    """Read the trial's window and its FRI and wrench streams from ``bags``."""
    from rosbags.highlevel import AnyReader

    namespace, outcome, start, end = _window(bags, trial_id)
    streams = TrialStreams(trial_id, namespace, outcome, start, end)
    targets = {f"{namespace}/pegimp/fri/external_torque": streams.external,
               f"{namespace}/pegimp/joint_states": streams.measured,
               f"{namespace}/pegimp/fri/wrench": streams.fri_wrench,
               f"{namespace}/pegimp/wrench": streams.bridge_wrench}
    with AnyReader(list(bags)) as reader:
        wanted = [c for c in reader.connections if c.topic in targets]
        for connection, timestamp, raw in reader.messages(connections=wanted, start=start,
                                                          stop=end + 1):
            message: Any = reader.deserialize(raw, connection.msgtype)
            t = (timestamp - start) / 1e9
            if connection.msgtype == "sensor_msgs/msg/JointState":
                targets[connection.topic].append((t, tuple(message.effort)))
            else:
                force, torque = message.wrench.force, message.wrench.torque
                targets[connection.topic].append(
                    (t, (force.x, force.y, force.z, torque.x, torque.y, torque.z)))
    if not streams.external and not streams.measured:
        raise TrialPlotError(f"trial {trial_id}: the bag has no FRI joint torques in its window "
                             f"(record them with `pegimp campaign --fri`)")
    return streams


def _series(rows: list[tuple[float, Sequence[float]]]) -> tuple[np.ndarray, np.ndarray]:
    if not rows:
        return np.zeros(0), np.zeros((0, 7))
    return np.array([t for t, _ in rows]), np.array([v for _, v in rows], dtype=float)


def plot_trial(streams: TrialStreams, path: Path) -> Path:
    """Three panels: external joint torques, measured joint torques, wrench (force)."""
    figure = _figure(8.0, 8.0, top=0.93, bottom=0.07, hspace=0.35)
    outcome = (Outcome(streams.outcome).name if streams.outcome in Outcome._value2member_map_
               else str(streams.outcome))
    figure.suptitle(f"trial {streams.trial_id} {streams.namespace or '/'}: {outcome}")
    axes = figure.subplots(3, 1, sharex=True)
    for ax, rows, title in ((axes[0], streams.external, "external joint torque (FRI)"),
                            (axes[1], streams.measured, "measured joint torque (FRI)")):
        t, values = _series(rows)
        for joint in range(values.shape[1]):
            ax.plot(t, values[:, joint], lw=0.8, label=f"A{joint + 1}")
        ax.set_ylabel("Nm")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, ncol=7, loc="upper right")
    ax = axes[2]
    for rows, style, source in ((streams.bridge_wrench, "-", "bridge"),
                                (streams.fri_wrench, "--", "FRI")):
        t, values = _series(rows)
        for axis, name in enumerate("xyz"):
            if values.size:
                ax.plot(t, values[:, axis], style, lw=0.8, label=f"F{name} {source}")
    ax.set_ylabel("N")
    ax.set_xlabel("s since the trial command")
    ax.set_title("wrench: Algorithm-1 stream of the bridge and FRI", fontsize=9)
    ax.legend(fontsize=6, ncol=6, loc="upper right")
    return _save(figure, path)
