"""Small helpers shared by the test modules (``from helpers import ...``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceParameters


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
