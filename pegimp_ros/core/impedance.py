"""Impedance parameter sets, the robot's renderable limits and the paper's categories.

This module is the single place where every limit lives. Everything that accepts a parameter
set from outside (nodes, the robot channel, designs, the predictor) validates it here.

Canonical order of the eight values is the authors' data order::

    k_x, k_y, k_z   translational stiffness, N/m
    k_a, k_b, k_c   rotational stiffness, Nm/rad (KUKA A/B/C = rotation about z/y/x)
    zeta_t, zeta_r  translational / rotational damping ratio
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import astuple, dataclass, fields
from typing import ClassVar, Final

import numpy as np

from pegimp_ros.core.errors import PegimpError

#: Field names in canonical order (identical to the authors' column order).
PARAMETER_NAMES: Final[tuple[str, ...]] = (
    "k_x", "k_y", "k_z", "k_a", "k_b", "k_c", "zeta_t", "zeta_r",
)
#: Column names of the authors' data files, in the same order.
AUTHORS_COLUMNS: Final[tuple[str, ...]] = (
    "k_x", "k_y", "k_z", "k_A", "k_B", "k_C", "damp_t", "damp_r",
)
UNITS: Final[Mapping[str, str]] = {
    "k_x": "N/m", "k_y": "N/m", "k_z": "N/m",
    "k_a": "Nm/rad", "k_b": "Nm/rad", "k_c": "Nm/rad",
    "zeta_t": "", "zeta_r": "",
}

#: The pegs of the published experiment.
PEGS: Final[tuple[str, ...]] = ("triangle", "square", "hexagon", "cylinder")
#: File-name stems of the authors' data files for each peg.
PEG_FILE_STEMS: Final[Mapping[str, str]] = {
    "triangle": "triangle", "square": "square", "hexagon": "hex", "cylinder": "cylinder",
}


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]``."""

    low: float
    high: float

    def __contains__(self, value: float) -> bool:
        return self.low <= value <= self.high

    def __str__(self) -> str:
        return f"[{self.low:g}, {self.high:g}]"


TRANSLATIONAL_STIFFNESS: Final = Range(50.0, 1000.0)
ROTATIONAL_STIFFNESS: Final = Range(5.0, 200.0)
DAMPING_RATIO: Final = Range(0.1, 0.9)

#: What the robot renders: every parameter set sent to a robot lies inside these limits.
RENDERABLE_LIMITS: Final[Mapping[str, Range]] = {
    "k_x": TRANSLATIONAL_STIFFNESS, "k_y": TRANSLATIONAL_STIFFNESS,
    "k_z": TRANSLATIONAL_STIFFNESS,
    "k_a": ROTATIONAL_STIFFNESS, "k_b": ROTATIONAL_STIFFNESS, "k_c": ROTATIONAL_STIFFNESS,
    "zeta_t": DAMPING_RATIO, "zeta_r": DAMPING_RATIO,
}

#: The authors' network normalisation bounds (min-max to [0, 1]); damping max is 1.0 there.
NETWORK_BOUNDS: Final[tuple[tuple[float, ...], tuple[float, ...]]] = (
    (50.0, 50.0, 50.0, 5.0, 5.0, 5.0, 0.1, 0.1),
    (1000.0, 1000.0, 1000.0, 200.0, 200.0, 200.0, 1.0, 1.0),
)

#: Category names of the paper's stratified design, in order.
CATEGORIES: Final[tuple[str, ...]] = ("small", "medium", "large")
_TRANSLATIONAL_BINS: Final = (Range(50, 300), Range(301, 700), Range(701, 1000))
_ROTATIONAL_BINS: Final = (Range(5, 10), Range(11, 80), Range(81, 200))
_DAMPING_BINS: Final = (Range(0.1, 0.3), Range(0.4, 0.7), Range(0.8, 0.9))
#: The paper's small/medium/large bins per parameter (inclusive).
CATEGORY_BINS: Final[Mapping[str, tuple[Range, Range, Range]]] = {
    "k_x": _TRANSLATIONAL_BINS, "k_y": _TRANSLATIONAL_BINS, "k_z": _TRANSLATIONAL_BINS,
    "k_a": _ROTATIONAL_BINS, "k_b": _ROTATIONAL_BINS, "k_c": _ROTATIONAL_BINS,
    "zeta_t": _DAMPING_BINS, "zeta_r": _DAMPING_BINS,
}
#: Grid step inside a category: integer stiffness, damping in 0.1 steps.
CATEGORY_STEP: Final[Mapping[str, float]] = {
    name: (0.1 if name.startswith("zeta") else 1.0) for name in PARAMETER_NAMES
}


class ImpedanceError(PegimpError, ValueError):
    """A parameter set or peg name that must not reach a robot."""


def validate_peg(peg: str) -> str:
    """Return ``peg`` if it is a known peg name.

    :raises ImpedanceError: for an unknown peg, naming the known ones.
    """
    if peg not in PEGS:
        raise ImpedanceError(f"unknown peg {peg!r}; known pegs: {', '.join(PEGS)}")
    return peg


def check_value(name: str, value: float) -> float:
    """Check one parameter against its renderable range and return it as float.

    :raises ImpedanceError: naming the field, the value and the allowed range.
    """
    if name not in RENDERABLE_LIMITS:
        raise ImpedanceError(
            f"unknown impedance parameter {name!r}; expected one of {', '.join(PARAMETER_NAMES)}")
    limits = RENDERABLE_LIMITS[name]
    unit = f" {UNITS[name]}" if UNITS[name] else ""
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise ImpedanceError(f"{name} = {value!r} is not a number") from error
    if math.isnan(number):
        raise ImpedanceError(f"{name} is NaN; allowed range {limits}{unit}")
    if math.isinf(number):
        raise ImpedanceError(f"{name} is {number}; allowed range {limits}{unit}")
    if number < 0.0:
        raise ImpedanceError(f"{name} = {number:g} is negative; allowed range {limits}{unit}")
    # The protocol's tolerance, 1e-9 x max(1, upper limit) (the same on the robot), absorbs
    # float noise such as 0.1 * 9 = 0.9000000000000001.
    tolerance = 1e-9 * max(1.0, limits.high)
    if not (limits.low - tolerance <= number <= limits.high + tolerance):
        raise ImpedanceError(
            f"{name} = {number:g}{unit} is outside the renderable range {limits}{unit}")
    return number


@dataclass(frozen=True)
class ImpedanceParameters:
    """One impedance parameter set, always within the robot's renderable limits.

    Construction validates; an instance that exists is safe to send to a robot.
    """

    k_x: float
    k_y: float
    k_z: float
    k_a: float
    k_b: float
    k_c: float
    zeta_t: float
    zeta_r: float

    NAMES: ClassVar[tuple[str, ...]] = PARAMETER_NAMES

    def __post_init__(self) -> None:
        for field in fields(self):
            object.__setattr__(self, field.name, check_value(field.name, getattr(self, field.name)))

    @classmethod
    def from_sequence(cls, values: Sequence[float] | np.ndarray) -> ImpedanceParameters:
        """Build from eight values in canonical (= the authors' data) order."""
        values = list(values)
        if len(values) != len(PARAMETER_NAMES):
            raise ImpedanceError(
                f"expected {len(PARAMETER_NAMES)} values ({', '.join(PARAMETER_NAMES)}), "
                f"got {len(values)}")
        return cls(*values)

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> ImpedanceParameters:
        """Build from a mapping with canonical or authors' column names."""
        resolved: dict[str, object] = {}
        for name, authors in zip(PARAMETER_NAMES, AUTHORS_COLUMNS):
            if name in values:
                resolved[name] = values[name]
            elif authors in values:
                resolved[name] = values[authors]
            else:
                raise ImpedanceError(f"missing impedance parameter {name!r}")
        return cls(**resolved)  # type: ignore[arg-type]

    @classmethod
    def from_message(cls, msg: object) -> ImpedanceParameters:
        """Build from a ``pegimp_msgs/ImpedanceParameters`` (any object with the 8 attributes)."""
        return cls(*(getattr(msg, name) for name in PARAMETER_NAMES))

    def to_message(self, msg_type: type) -> object:
        """Fill a new message of ``msg_type`` (e.g. ``pegimp_msgs.msg.ImpedanceParameters``)."""
        return msg_type(**self.as_dict())

    def as_tuple(self) -> tuple[float, ...]:
        return astuple(self)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(PARAMETER_NAMES, astuple(self)))

    def as_array(self) -> np.ndarray:
        return np.asarray(astuple(self), dtype=np.float64)

    def categories(self) -> tuple[int, ...]:
        """Category index (0 small, 1 medium, 2 large) of each value; see :func:`category_of`."""
        return tuple(category_of(name, value) for name, value in self.as_dict().items())

    def __str__(self) -> str:
        return " ".join(f"{name}={value:g}" for name, value in self.as_dict().items())


def category_of(name: str, value: float) -> int:
    """Return the paper's category index of ``value`` (0 small, 1 medium, 2 large).

    A value between two bins (e.g. 300.4 N/m, 0.34) goes to the nearer bin edge; the split is
    the midpoint between one bin's upper and the next bin's lower limit.
    """
    bins = CATEGORY_BINS[name]
    number = check_value(name, value)
    for index in range(len(bins) - 1):
        if number < (bins[index].high + bins[index + 1].low) / 2.0:
            return index
    return len(bins) - 1


def category_grid(name: str, category: int) -> np.ndarray:
    """All values the paper's design can draw for ``name`` in ``category`` (inclusive grid)."""
    interval = CATEGORY_BINS[name][category]
    step = CATEGORY_STEP[name]
    count = int(round((interval.high - interval.low) / step)) + 1
    return np.round(interval.low + step * np.arange(count), 10)


def validate_array(values: np.ndarray) -> np.ndarray:
    """Return a boolean mask of rows (shape ``(n, 8)``) inside the renderable limits."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != len(PARAMETER_NAMES):
        raise ImpedanceError(f"expected an array of shape (n, 8), got {values.shape}")
    low, high = renderable_bounds()
    tolerance = 1e-9 * np.maximum(1.0, high)
    # NaN fails both comparisons and +-inf one of them, so non-finite rows come out False.
    with np.errstate(invalid="ignore"):
        return ((values >= low - tolerance) & (values <= high + tolerance)).all(axis=1)


def renderable_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper renderable limits as arrays in canonical order."""
    low = np.array([RENDERABLE_LIMITS[n].low for n in PARAMETER_NAMES])
    high = np.array([RENDERABLE_LIMITS[n].high for n in PARAMETER_NAMES])
    return low, high


def draw_candidates(rng: np.random.Generator, n: int, damping_decimals: int = 1,
                    low: np.ndarray | None = None, high: np.ndarray | None = None) -> np.ndarray:
    """``n`` candidate sets (rows in canonical order) within ``low``..``high`` (default: the
    renderable limits): even rows uniform over the range, odd rows from the paper's stratified
    design (a random category bin per parameter, uniform inside it). Stiffness is rounded to
    integers and damping to ``damping_decimals`` places.
    """
    if low is None or high is None:
        low, high = renderable_bounds()
    uniform = rng.uniform(low, high, size=(n, len(PARAMETER_NAMES)))
    design = np.empty_like(uniform)
    for j, name in enumerate(PARAMETER_NAMES):
        bins = CATEGORY_BINS[name]
        lows = np.array([b.low for b in bins])
        highs = np.array([b.high for b in bins])
        which = rng.integers(0, len(bins), size=n)
        design[:, j] = rng.uniform(lows[which], highs[which])
    x = np.where((np.arange(n) % 2 == 0)[:, None], uniform, design)
    damping = np.array([name.startswith("zeta") for name in PARAMETER_NAMES])
    x[:, ~damping] = np.round(x[:, ~damping])
    x[:, damping] = np.round(x[:, damping], damping_decimals)
    return np.clip(x, low, high)
