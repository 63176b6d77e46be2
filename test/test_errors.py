"""Every error pegimp raises on purpose derives from the package root, ``PegimpError``."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from typing import Final

import pytest

import pegimp_ros
from pegimp_ros.core.errors import PegimpError

#: Modules that need an optional heavy dependency or ROS at import; their errors are checked
#: when that dependency is present.
OPTIONAL: Final = ("pegimp_ros.robot.physics", "pegimp_ros.nodes", "pegimp_ros.cli")
#: Private control-flow exceptions that never leave their module (caught where raised).
CONTROL_FLOW: Final = frozenset({"TrialAborted", "_SessionEnd"})


def _modules() -> list[str]:
    return [info.name for info in pkgutil.walk_packages(pegimp_ros.__path__, "pegimp_ros.")]


def _exception_classes() -> list[type[BaseException]]:
    found: list[type[BaseException]] = []
    for name in _modules():
        try:
            module = importlib.import_module(name)
        except ImportError:
            if name.startswith(OPTIONAL):
                continue
            raise
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if (issubclass(obj, BaseException) and obj.__module__ == name
                    and obj.__name__ not in CONTROL_FLOW):
                found.append(obj)
    return found


def test_every_package_error_derives_from_the_root() -> None:
    classes = _exception_classes()
    assert len(classes) >= 20, "the walk found too few error classes to be meaningful"
    strays = [f"{cls.__module__}.{cls.__qualname__}" for cls in classes
              if not issubclass(cls, PegimpError)]
    assert not strays, f"errors outside the PegimpError root: {strays}"


@pytest.mark.parametrize(("module", "name", "mixin"), [
    ("pegimp_ros.core.impedance", "ImpedanceError", ValueError),
    ("pegimp_ros.robot.errors", "RobotConnectionError", ConnectionError),
    ("pegimp_ros.robot.errors", "RobotTimeoutError", TimeoutError),
    ("pegimp_ros.bag.errors", "BagExistsError", FileExistsError),
    ("pegimp_ros.learning.artifact", "ModelNotFoundError", FileNotFoundError),
])
def test_errors_keep_their_standard_library_mixin(module: str, name: str,
                                                  mixin: type[BaseException]) -> None:
    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, PegimpError) and issubclass(cls, mixin)
