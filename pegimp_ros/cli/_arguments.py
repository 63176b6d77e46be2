"""Value checks and options shared by the ``pegimp`` commands.

The checks are argparse ``type=`` functions: a bad value is a one-line usage error that names
the option (``argument --bins: must be at least 2, got 1``). A value a node takes as a
parameter is checked against that node's own parameter table (:func:`node_parameter`), a
backend option against the backend's declaration; a parser passed to :func:`track_given`
notes which options were given on the command line, so that one of another backend, design or
mode is refused (:func:`check_backend_options`) instead of silently ignored.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final

from pegimp_ros.campaign.preflight import ROS_DOMAIN_IDS
from pegimp_ros.cli.main import CommandError
from pegimp_ros.robot.base import BackendOption, OptionValue
from pegimp_ros.robot.registry import all_backend_options, backend_class

#: Where the options given on the command line are noted (:func:`track_given`).
GIVEN_ATTRIBUTE: Final = "given_options"
#: The node parameter tables by node name: (module, table).
_NODE_TABLES: Final = {
    "trial_scheduler": ("pegimp_ros.nodes.trial_scheduler", "SCHEDULER_PARAMETERS"),
    "robot_bridge": ("pegimp_ros.nodes.robot_bridge", "BRIDGE_PARAMETERS"),
    "fri_monitor": ("pegimp_ros.nodes.fri_monitor", "FRI_MONITOR_PARAMETERS"),
}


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


def given_options(args: argparse.Namespace) -> frozenset[str]:
    """The destinations of the options given on the command line (of a parser passed to
    :func:`track_given`)."""
    return frozenset(getattr(args, GIVEN_ATTRIBUTE, frozenset()))


def track_given(parser: argparse.ArgumentParser) -> None:
    """Make every option of ``parser`` note on the parsed arguments that it was given."""
    for action in parser._actions:
        if action.option_strings and not isinstance(action, argparse._HelpAction):
            action.__class__ = _noting(type(action))


def _noting(action_class: type[argparse.Action]) -> type[argparse.Action]:
    def __call__(self: argparse.Action, parser: argparse.ArgumentParser,
                 namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        setattr(namespace, GIVEN_ATTRIBUTE, given_options(namespace) | {self.dest})
        action_class.__call__(self, parser, namespace, values, option_string)

    return type(action_class.__name__, (action_class,), {"__call__": __call__})


def flag(dest: str) -> str:
    """The command-line flag of a destination: ``design_file`` -> ``--design-file``."""
    return "--" + dest.replace("_", "-")


def not_yours(dest: str, owners: Sequence[str], kind: str, chosen: str,
              chosen_given: bool) -> str:
    """The refusal of an option of another backend or design: ``--host is an option of the
    sunrise backend; add --backend sunrise``."""
    names = (owners[0] if len(owners) == 1 else
             f"{', '.join(owners[:-1])} and {owners[-1]}")
    text = f"{flag(dest)} is an option of the {names} {kind}{'s' if len(owners) > 1 else ''}"
    if chosen_given:
        return f"{text}, not of --{kind} {chosen}"
    others = f" (or {', '.join(owners[1:])})" if len(owners) > 1 else ""
    return f"{text}; add --{kind} {owners[0]}{others}"


def _number(text: str, kind: type, low: float | None, high: float | None) -> int | float:
    """``text`` as a number of ``kind`` within [low, high] (either end may be open)."""
    value: float = int(text) if kind is int else float(text)
    if not math.isfinite(value) or (low is not None and value < low) or (
            high is not None and value > high):
        if low is not None and high is not None:
            raise argparse.ArgumentTypeError(f"must be within [{low}, {high}], got {text}")
        if low is not None:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {text}")
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def node_parameter(node: str, name: str, at_least: float | None = None
                   ) -> Callable[[str], int | float]:
    """An argparse ``type=`` check of a value that ``node`` takes as its parameter ``name``:
    the type and range of the node's own parameter table (read when a value is checked, so
    that ``--help`` does not load the nodes); ``at_least`` raises the lower end for this
    command."""
    module, table = _NODE_TABLES[node]

    def check(text: str) -> int | float:
        specs = getattr(importlib.import_module(module), table)
        spec = next(s for s in specs if s.name == name)
        kind = type(spec.default)
        check.__name__ = kind.__name__  # argparse names the type in "invalid int value: 'x'"
        lows = [v for v in (spec.min_value, at_least) if v is not None]
        return _number(text, kind, max(lows) if lows else None, spec.max_value)

    check.__name__ = "number"
    return check


def check_ros_domain_id() -> None:
    """Refuse a ``ROS_DOMAIN_ID`` the nodes cannot use, before any of them starts.

    :raises CommandError: not an integer, or outside :data:`ROS_DOMAIN_IDS`.
    """
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return
    if not (text.isdigit() and int(text) in ROS_DOMAIN_IDS):
        raise CommandError(
            f"ROS_DOMAIN_ID={text} is not a ROS domain: use an integer "
            f"{ROS_DOMAIN_IDS.start}..{ROS_DOMAIN_IDS.stop - 1}, the same on every PC of the "
            "campaign")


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
        return _number(text, kind, option.min_value, option.max_value)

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
            flag(option.name), dest=option.name, type=_option_type(option),
            default=default, metavar=option.name.upper(),
            help=f"{option.help} ({', '.join(users)}{required}{note}; default {shown})")


def check_backend_options(args: argparse.Namespace, own: frozenset[str] = frozenset()) -> None:
    """Refuse a backend option given for another backend than ``args.backend`` (the parser
    passed to :func:`track_given`): it would be silently ignored. ``own``: options the
    command uses beyond the backend (``campaign --seed`` seeds the design too).

    :raises CommandError: naming the option and the backends that take it.
    """
    given = given_options(args) - own
    for option, users in all_backend_options():
        if option.name in given and args.backend not in users:
            raise CommandError(not_yours(option.name, users, "backend", args.backend,
                                         "backend" in given))


def check_replay_data(path: str) -> None:
    """The replay backend's data loads, as its bridge will load it.

    :raises CommandError: no ``--replay-data``, or data that does not load.
    """
    from pathlib import Path

    from pegimp_ros.robot.replay.data import ReplayData, ReplayDataError

    if not path:
        raise CommandError("--backend replay needs --replay-data PATH")
    if not Path(path).exists():
        raise CommandError(f"--replay-data {path}: no such file or directory")
    try:
        ReplayData.load(path)
    except ReplayDataError as error:
        raise CommandError(f"--replay-data: {error}") from error


def check_sunrise_secret(secret_file: str) -> None:
    """The sunrise backend's shared secret loads, as its bridge will load it (``--secret-file``
    or the environment the bridge inherits).

    :raises CommandError: no usable secret (the message never shows it).
    """
    from pegimp_ros.robot.sunrise.protocol import SecretError, load_secret

    try:
        load_secret(secret_file or None)
    except SecretError as error:
        raise CommandError(f"--backend sunrise: {error}") from error


def backend_values(args: argparse.Namespace, backend: str) -> dict[str, OptionValue]:
    """The options of ``backend`` from the flags :func:`add_backend_arguments` added."""
    return {option.name: getattr(args, option.name) for option in backend_class(backend).options
            if option.name not in _OWN_FLAGS}
