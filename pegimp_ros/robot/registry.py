"""Backends by name, and what each says about itself (summary, options).

A backend is a :class:`RobotBackend` subclass with a ``name``, a one-line ``summary`` and the
options (:class:`BackendOption`) its constructor takes; its entry in :data:`BACKENDS` is all the
bridge node (its parameters) and the command line (``--backend`` choices and help) need.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any, Final

from pegimp_ros.robot.base import BackendOption, OptionValue, RobotBackend
from pegimp_ros.robot.errors import BackendNotFoundError, BackendOptionError

#: Registry name -> (module, class). A module is imported when its backend is opened or
#: described; heavy libraries (MuJoCo) load only when a backend is opened.
BACKENDS: Final[Mapping[str, tuple[str, str]]] = {
    "sim": ("pegimp_ros.robot.sim.backend", "SimBackend"),
    "sunrise": ("pegimp_ros.robot.sunrise.backend", "SunriseBackend"),
    "replay": ("pegimp_ros.robot.replay.backend", "ReplayBackend"),
    "physics": ("pegimp_ros.robot.physics.backend", "PhysicsBackend"),
}


def backend_class(name: str) -> type[RobotBackend]:
    """Return the backend class registered as ``name``.

    :raises BackendNotFoundError: for an unknown name, or an entry that is no backend of
        that name.
    """
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError as error:
        raise BackendNotFoundError(
            f"unknown robot backend {name!r}; available: {', '.join(BACKENDS)}") from error
    module = importlib.import_module(module_name)
    cls = getattr(module, class_name)
    if not (isinstance(cls, type) and issubclass(cls, RobotBackend)):
        raise BackendNotFoundError(f"{module_name}.{class_name} is not a RobotBackend")
    if cls.name != name:
        raise BackendNotFoundError(f"{module_name}.{class_name} is named {cls.name!r}, "
                                   f"registered as {name!r}")
    return cls


def open_backend(name: str, **options: Any) -> RobotBackend:
    """Create the backend ``name`` with its constructor ``options``."""
    return backend_class(name)(**options)


def all_backend_options() -> tuple[tuple[BackendOption, tuple[str, ...]], ...]:
    """Every option of the registered backends once, with the names of the backends taking it.

    In registry order, each backend's options in its own order.

    :raises BackendOptionError: two backends declare one option name differently.
    """
    found: dict[str, tuple[BackendOption, list[str]]] = {}
    for name in BACKENDS:
        for option in backend_class(name).options:
            if option.name not in found:
                found[option.name] = (option, [name])
                continue
            known, users = found[option.name]
            if known != option:
                raise BackendOptionError(
                    f"backends {users[0]} and {name} declare option {option.name} differently")
            users.append(name)
    return tuple((option, tuple(users)) for option, users in found.values())


def backend_arguments(name: str, values: Mapping[str, OptionValue]) -> dict[str, OptionValue]:
    """The constructor options of backend ``name``: each declared option's value from
    ``values``, its default where ``values`` has none.

    :raises BackendNotFoundError: for an unknown name.
    :raises BackendOptionError: a required option without a value.
    """
    arguments: dict[str, OptionValue] = {}
    for option in backend_class(name).options:
        value = values.get(option.name, option.default)
        if option.required and value in ("", None):
            raise BackendOptionError(f"the {name} backend needs {option.name}: {option.help}")
        arguments[option.name] = value
    return arguments


def backend_help() -> str:
    """Each registered backend with its one-line summary, for a ``--backend`` help text."""
    return "; ".join(f"{name}: {backend_class(name).summary}" for name in BACKENDS)
