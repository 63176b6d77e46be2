"""QoS profiles as rosbag2 (Jazzy) stores them: ``offered_qos_profiles``.

In the MCAP channel metadata the value is a YAML string in yaml-cpp's block style (what
rosbag2 emits, no trailing newline); in ``metadata.yaml`` version 9 it is a YAML list of the
same maps. Enums are words, durations ``{sec, nsec}``, every key present.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Final

from pegimp_ros.bag.errors import BagError

HISTORY: Final = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY: Final = ("system_default", "reliable", "best_effort", "best_available", "unknown")
DURABILITY: Final = ("system_default", "transient_local", "volatile", "best_available",
                     "unknown")
LIVELINESS: Final = ("system_default", "automatic", "manual_by_topic", "best_available",
                     "unknown")
#: Integer enum values of older bags (rmw enums), for reading.
_HISTORY_INT: Final = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY_INT: Final = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                           4: "best_available"}
_DURABILITY_INT: Final = {0: "system_default", 1: "transient_local", 2: "volatile",
                          3: "unknown", 4: "best_available"}
_LIVELINESS_INT: Final = {0: "system_default", 1: "automatic", 3: "manual_by_topic",
                          4: "unknown", 5: "best_available"}
_NS: Final = 1_000_000_000


class QosError(BagError, ValueError):
    """A QoS profile that rosbag2 could not represent or read."""


def _duration(ns: int) -> tuple[int, int]:
    if ns < 0:
        raise QosError(f"negative QoS duration {ns} ns")
    return ns // _NS, ns % _NS


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile; durations as (sec, nsec)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = (0, 0)
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (("history", HISTORY), ("reliability", RELIABILITY),
                              ("durability", DURABILITY), ("liveliness", LIVELINESS)):
            if getattr(self, name) not in allowed:
                raise QosError(f"QoS {name} {getattr(self, name)!r} is not one of "
                               f"{', '.join(allowed)}")
        if self.depth < 0:
            raise QosError(f"QoS depth {self.depth} is negative")

    @classmethod
    def from_policies(cls, *, history: str, depth: int, reliability: str, durability: str,
                      deadline_ns: int, lifespan_ns: int, liveliness: str,
                      liveliness_lease_duration_ns: int,
                      avoid_ros_namespace_conventions: bool = False) -> QosProfile:
        """Build a profile from policy names (any case) and durations in nanoseconds."""
        return cls(history.lower(), int(depth), reliability.lower(), durability.lower(),
                   _duration(deadline_ns), _duration(lifespan_ns), liveliness.lower(),
                   _duration(liveliness_lease_duration_ns), bool(avoid_ros_namespace_conventions))

    def to_dict(self) -> dict[str, Any]:
        """Return the map rosbag2 writes, keys in rosbag2's order."""
        values = asdict(self)
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            sec, nsec = values[key]
            values[key] = {"sec": int(sec), "nsec": int(nsec)}
        order = ("history", "depth", "reliability", "durability", "deadline", "lifespan",
                 "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")
        return {key: values[key] for key in order}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> QosProfile:
        """Parse one map of a bag (words or the integers of older bags).

        :raises QosError: a key is missing or a value is not understood.
        """
        try:
            def word(key: str, table: Mapping[int, str]) -> str:
                value = data[key]
                if isinstance(value, bool):
                    raise QosError(f"QoS {key} {value!r} is not understood")
                return table.get(value, "unknown") if isinstance(value, int) else str(value)

            def duration(key: str) -> tuple[int, int]:
                value = data[key]
                return int(value["sec"]), int(value["nsec"])

            return cls(word("history", _HISTORY_INT), int(data["depth"]),
                       word("reliability", _RELIABILITY_INT), word("durability", _DURABILITY_INT),
                       duration("deadline"), duration("lifespan"),
                       word("liveliness", _LIVELINESS_INT), duration("liveliness_lease_duration"),
                       bool(data["avoid_ros_namespace_conventions"]))
        except (KeyError, TypeError, ValueError) as error:
            if isinstance(error, QosError):
                raise
            raise QosError(f"QoS profile {dict(data)!r} is not valid: {error!r}") from error


def _bool(value: bool) -> str:
    return "true" if value else "false"


def serialize_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` string exactly as rosbag2 writes it in MCAP."""
    blocks = []
    for profile in profiles:
        lines = []
        for key, value in profile.to_dict().items():
            if isinstance(value, dict):
                lines.append(f"{key}:")
                lines.extend(f"  {sub}: {number}" for sub, number in value.items())
            elif isinstance(value, bool):
                lines.append(f"{key}: {_bool(value)}")
            else:
                lines.append(f"{key}: {value}")
        blocks.append("- " + "\n  ".join(lines))
    if not blocks:
        return "[]"
    return "\n".join(blocks)


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` from a channel (string) or metadata.yaml (list).

    :raises QosError: not a YAML sequence of valid profiles.
    """
    if value is None or value == "":
        return []
    if isinstance(value, str):
        import yaml
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as error:
            raise QosError(f"offered_qos_profiles is not valid YAML: {error}") from error
        if value is None:
            return []
    if not isinstance(value, list):
        raise QosError("offered_qos_profiles is not a YAML sequence")
    return [QosProfile.from_dict(item) for item in value]
