"""Small helpers shared by the test modules (``from helpers import ...``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from hypothesis import strategies as st

from pegimp_ros.core.impedance import (
    DAMPING_RATIO,
    PARAMETER_NAMES,
    ROTATIONAL_STIFFNESS,
    TRANSLATIONAL_STIFFNESS,
    ImpedanceParameters,
)


def unchecked(values: Sequence[float]) -> ImpedanceParameters:
    """An ImpedanceParameters that skipped validation (a caller bypassing the value object).

    Lets a test prove that a later layer (backend, encoder) checks the values again.
    """
    obj = object.__new__(ImpedanceParameters)
    for name, value in zip(PARAMETER_NAMES, values):
        object.__setattr__(obj, name, value)
    return obj


def same_float(a: float, b: float) -> bool:
    """Equal, counting two NaNs as equal (a NaN field must survive a round trip as NaN)."""
    return (math.isnan(a) and math.isnan(b)) or a == b


# --- values at the renderable limits --------------------------------------------------------------
#: Which of the robot's three limits applies to each field, stated here again (not read from
#: ``RENDERABLE_LIMITS``), so that a field checked against another field's range shows.
_LIMIT_OF_FIELD = {
    "k_x": TRANSLATIONAL_STIFFNESS, "k_y": TRANSLATIONAL_STIFFNESS, "k_z": TRANSLATIONAL_STIFFNESS,
    "k_a": ROTATIONAL_STIFFNESS, "k_b": ROTATIONAL_STIFFNESS, "k_c": ROTATIONAL_STIFFNESS,
    "zeta_t": DAMPING_RATIO, "zeta_r": DAMPING_RATIO,
}


def bounds(name: str) -> tuple[float, float]:
    """The renderable ``(low, high)`` of parameter ``name`` (limits of ``core/impedance.py``)."""
    limits = _LIMIT_OF_FIELD[name]
    return limits.low, limits.high


def just_outside(name: str) -> st.SearchStrategy[float]:
    """A value 0.1 % to 10 % beyond one bound of ``name``: out of range, yet inside the range of
    some other field (a k_a of 201-220 is a fine translational stiffness, a zeta of 0.95 a fine
    network bound), so a check against the wrong field's limits lets it through."""
    low, high = bounds(name)
    return st.one_of(st.sampled_from([high * 1.001, low * 0.999]),
                     st.floats(high * 1.001, high * 1.1), st.floats(low * 0.9, low * 0.999))


def just_inside(name: str) -> st.SearchStrategy[float]:
    """A value on or within 0.1 % of one bound of ``name`` (valid: the limits are inclusive)."""
    low, high = bounds(name)
    return st.one_of(st.sampled_from([low, high, low * 1.001, high * 0.999]),
                     st.floats(low, low * 1.001), st.floats(high * 0.999, high))


def near_limit_cases() -> list[tuple[str, float, bool]]:
    """``(field, value, valid)`` on both sides of both bounds of every field: 0.1 %, 1e-6 and
    twice the 1e-9 tolerance outside (invalid); on the bound, half the tolerance outside (float
    noise, accepted) and 0.1 % inside (valid)."""
    cases = []
    for name in PARAMETER_NAMES:
        low, high = bounds(name)
        tolerance = 1e-9 * max(1.0, high)
        cases += [(name, value, False) for value in (
            low * 0.999, low * (1 - 1e-6), low - 2 * tolerance,
            high * 1.001, high * (1 + 1e-6), high + 2 * tolerance)]
        cases += [(name, value, True) for value in (
            low, low - tolerance / 2, low * 1.001, high * 0.999, high, high + tolerance / 2)]
    return cases
