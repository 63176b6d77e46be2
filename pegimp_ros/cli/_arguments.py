"""Value checks and options shared by the ``pegimp`` commands.

The checks are argparse ``type=`` functions: a bad value is a one-line usage error that names
the option (``argument --bins: must be at least 2, got 1``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping
from typing import Final

from pegimp_ros.robot.base import BackendOption, OptionValue
from pegimp_ros.robot.registry import all_backend_options, backend_class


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


#: Backend options the commands set from a flag of their own (``--seed`` seeds the design too).
_OWN_FLAGS: Final = frozenset({"seed"})


def _option_type(option: BackendOption) -> Callable[[str], OptionValue]:
    """An argparse ``type=`` check of one backend option: its type and its declared range."""
    kind = option.value_type

    def check(text: str) -> OptionValue:
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise argparse.ArgumentTypeError(f"must be true or false, got {text}")
            return text.lower() in ("true", "1")
        if kind is str:
            return text
        value: float = int(text) if kind is int else float(text)
        low, high = option.min_value, option.max_value
        if not math.isfinite(value) or (low is not None and value < low) or (
                high is not None and value > high):
            raise argparse.ArgumentTypeError(
                f"must be within [{low}, {high}], got {text}" if low is not None
                or high is not None else f"must be finite, got {text}")
        return value

    check.__name__ = kind.__name__  # argparse names the type in "invalid int value: 'x'"
    return check


def add_backend_arguments(parser: argparse.ArgumentParser,
                          defaults: Mapping[str, OptionValue] | None = None,
                          notes: Mapping[str, str] | None = None) -> None:
    """One flag per option the registered backends declare (``port`` -> ``--port``).

    The backends' own declarations (:func:`pegimp_ros.robot.registry.all_backend_options`)
    give the type, range, help and default; ``defaults`` replaces a default for this command
    (a campaign runs the stand-ins as fast as possible), ``notes`` adds to an option's help.
    """
    defaults = defaults or {}
    notes = notes or {}
    group = parser.add_argument_group(
        "backend options", "each backend's settings, as it declares them; a backend takes "
        "only its own")
    for option, users in all_backend_options():
        if option.name in _OWN_FLAGS:
            continue
        default = defaults.get(option.name, option.default)
        shown = default if default != "" else "none"
        note = f"; {notes[option.name]}" if option.name in notes else ""
        required = "; required" if option.required else ""
        group.add_argument(
            "--" + option.name.replace("_", "-"), dest=option.name, type=_option_type(option),
            default=default, metavar=option.name.upper(),
            help=f"{option.help} ({', '.join(users)}{required}{note}; default {shown})")


def backend_values(args: argparse.Namespace, backend: str) -> dict[str, OptionValue]:
    """The options of ``backend`` from the flags :func:`add_backend_arguments` added."""
    return {option.name: getattr(args, option.name) for option in backend_class(backend).options
            if option.name not in _OWN_FLAGS}
