"""Value checks and options shared by the ``pegimp`` commands.

The checks are argparse ``type=`` functions: a bad value is a one-line usage error that names
the option (``argument --bins: must be at least 2, got 1``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An integer check: ``minimum`` or more."""

    def check(text: str) -> int:
        value = int(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {text}")
        return value

    check.__name__ = "int"  # argparse names the type in "invalid int value: 'x'"
    return check


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = float(text)
    if not (value >= 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be >= 0 and finite, got {text}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = float(text)
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return value


def probability(text: str) -> float:
    """A number within [0, 1]."""
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be within [0, 1], got {text}")
    return value


def add_data_option(parser: argparse.ArgumentParser) -> None:
    """``--data``: where the training trials are (the learning commands)."""
    parser.add_argument("--data", default=None,
                        help="data directory, authors' file, bag or campaign directory (default: "
                             "PEGIMP_DATA_DIR or the shared data folder)")
