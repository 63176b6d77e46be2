"""Backends by name, imported only when chosen."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any, Final

from pegimp_ros.robot.base import RobotBackend
from pegimp_ros.robot.errors import BackendNotFoundError

#: Registry name -> (module, class). Modules are imported only when their backend is opened.
BACKENDS: Final[Mapping[str, tuple[str, str]]] = {
    "sim": ("pegimp_ros.robot.sim.backend", "SimBackend"),
    "sunrise": ("pegimp_ros.robot.sunrise.backend", "SunriseBackend"),
    "replay": ("pegimp_ros.robot.replay.backend", "ReplayBackend"),
    "physics": ("pegimp_ros.robot.physics.backend", "PhysicsBackend"),
}


def backend_class(name: str) -> type[RobotBackend]:
    """Return the backend class registered as ``name``.

    :raises BackendNotFoundError: for an unknown name.
    """
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError:
        raise BackendNotFoundError(
            f"unknown robot backend {name!r}; available: {', '.join(BACKENDS)}") from None
    module = importlib.import_module(module_name)
    cls = getattr(module, class_name)
    if not (isinstance(cls, type) and issubclass(cls, RobotBackend)):
        raise BackendNotFoundError(f"{module_name}.{class_name} is not a RobotBackend")
    return cls


def open_backend(name: str, **options: Any) -> RobotBackend:
    """Create the backend ``name`` with its constructor ``options``."""
    return backend_class(name)(**options)
