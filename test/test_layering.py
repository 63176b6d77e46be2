"""The package's layering (docs/architecture.md), checked on every module's imports.

core 0 <- bag 1 <- records 2 <- robot, learning 3 <- campaign, analysis 4 <- adaptive 5
    <- nodes 6 <- cli 7

A package (a top-level subpackage of pegimp_ros) imports its own modules and packages of a
lower rank only; packages of one rank do not import each other. Every import counts: at module
level, inside a function (lazy) and under ``if TYPE_CHECKING:``. Because the order is strict,
the package-level import graph has no cycle;
:func:`test_packages_import_one_another_without_a_cycle` checks that on its own and names the
cycle's path. That graph leaves out the imports under ``TYPE_CHECKING`` (they never run, so
they make no import cycle) and those listed in ``KNOWN_EXCEPTIONS`` while they last.

ROS (rclpy, pegimp_msgs, the ROS message packages) is imported by nodes and cli only; a middle
layer may import ``rclpy.serialization`` and message classes inside a function, to turn
messages into bag records and back (no node, no DDS). core never imports ROS. torch is for
learning only, MuJoCo for robot.physics only.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator, Mapping, Set
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import pytest

REPO: Final = Path(__file__).resolve().parent.parent
PACKAGE: Final = "pegimp_ros"

#: Rank of each layer (top-level subpackage): a module may import its own layer and layers of
#: a lower rank, never one of its own rank or above. ``pegimp_ros/__init__.py`` counts as core.
LAYER_RANK: Final = {"core": 0, "bag": 1, "records": 2, "robot": 3, "learning": 3,
                     "campaign": 4, "analysis": 4, "adaptive": 5, "nodes": 6, "cli": 7}
ROS_LAYERS: Final = frozenset({"nodes", "cli"})
#: ROS at run time (plus every ``*_msgs``/``*_srvs``/``*_interfaces`` package). Not here:
#: ament_index_python, a lookup of installed files (message definitions, share directories).
ROS_PACKAGES: Final = frozenset({"rclpy", "rosidl_runtime_py", "rosbag2_py", "launch",
                                 "launch_ros"})
#: ROS imports a middle layer may make inside a function: (de)serializing bag records.
SERIALIZATION: Final = ("rclpy.serialization",)
#: Third-party packages that only one part of the package may import.
CONFINED: Final = {"torch": ("learning",), "mujoco": ("robot.physics",)}

#: Imports that run against the layering today, each with why: (file, imported module) -> reason.
#: The suite fails when one of them is gone, so that the entry goes too.
KNOWN_EXCEPTIONS: Final[dict[tuple[str, str], str]] = {}


@dataclass(frozen=True)
class Import:
    """One imported module, where it is imported and whether it runs only inside a function."""

    module: str
    line: int
    lazy: bool
    type_only: bool


def is_ros(module: str) -> bool:
    top = module.split(".")[0]
    return top in ROS_PACKAGES or top == "pegimp_msgs" or top.endswith(("_msgs", "_srvs",
                                                                            "_interfaces"))


def module_name(path: Path, root: Path) -> str:
    """``pegimp_ros/robot/base.py`` -> ``pegimp_ros.robot.base`` (a package is its __init__)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str | None:
    """The layer of a ``pegimp_ros`` module; ``None`` for a module outside the package."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    if len(parts) == 1:
        return "core"
    return parts[1] if parts[1] in LAYER_RANK else f"?{parts[1]}"


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(source: str, module: str, is_package: bool) -> Iterator[Import]:
    """Every import in ``source`` (the text of ``module``), relative ones resolved."""
    tree = ast.parse(source)

    def walk(node: ast.AST, lazy: bool, type_only: bool) -> Iterator[Import]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield Import(alias.name, child.lineno, lazy, type_only)
            elif isinstance(child, ast.ImportFrom):
                base = _resolve(child, module, is_package)
                if child.module is None or base == PACKAGE:  # `from . import x`: x a module
                    for alias in child.names:
                        yield Import(f"{base}.{alias.name}", child.lineno, lazy, type_only)
                else:
                    yield Import(base, child.lineno, lazy, type_only)
            else:
                inner_lazy = lazy or isinstance(
                    child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                inner_type = type_only or (isinstance(child, ast.If) and _is_type_checking(child))
                yield from walk(child, inner_lazy, inner_type)

    yield from walk(tree, False, False)


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    parts = module.split(".") if is_package else module.split(".")[:-1]
    base = parts[:len(parts) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _layer_rule(own: str, target_layer: str) -> str:
    """Why ``own`` may not import ``target_layer``; empty when it may."""
    if target_layer.startswith("?"):
        return f"imports {PACKAGE}.{target_layer[1:]}, a subpackage without a layer"
    if target_layer == own:
        return ""
    own_rank, target_rank = LAYER_RANK[own], LAYER_RANK[target_layer]
    if target_rank < own_rank:
        return ""
    if target_rank == own_rank:
        return f"{own} may not import {target_layer} (a layer of the same rank {own_rank})"
    return f"{own} may not import {target_layer} (a layer above it)"


def _ros_rule(own: str, imported: Import) -> str:
    if own in ROS_LAYERS or imported.type_only:
        return ""
    if own == "core":
        return "core never imports ROS"
    if imported.lazy and (imported.module.startswith(SERIALIZATION)
                          or imported.module.split(".")[0].endswith("_msgs")):
        return ""
    where = "inside a function" if imported.lazy else "at module level"
    return f"{own} imports ROS {where} (only nodes and cli do)"


def violations(source: str, module: str, is_package: bool = False) -> list[tuple[int, str, str]]:
    """``(line, imported module, rule broken)`` for each import of ``module`` against the rules.

    :param source: the module's text.
    :param module: its dotted name (``pegimp_ros.robot.base``).
    """
    own = layer_of(module)
    if own is None or own.startswith("?"):
        raise ValueError(f"{module} is not in a layer of {PACKAGE}")
    found = []
    for imported in imports_of(source, module, is_package):
        target = layer_of(imported.module)
        reason = ""
        if target is not None:
            reason = _layer_rule(own, target)
        elif target is None and is_ros(imported.module):
            reason = _ros_rule(own, imported)
        elif target is None and imported.module.split(".")[0] in CONFINED:
            allowed = CONFINED[imported.module.split(".")[0]]
            if not any(module.startswith(f"{PACKAGE}.{part}") for part in allowed):
                reason = (f"{imported.module.split('.')[0]} is imported only in "
                          f"{', '.join(allowed)}")
        if reason:
            found.append((imported.line, imported.module, reason))
    return found


def package_modules() -> list[Path]:
    return sorted(path for path in (REPO / PACKAGE).rglob("*.py") if "_pb2" not in path.name)


def all_violations() -> dict[tuple[str, str], list[str]]:
    """Every violation in the package: (file, imported module) -> ``file:line: rule`` lines."""
    found: dict[tuple[str, str], list[str]] = {}
    for path in package_modules():
        label = path.relative_to(REPO).as_posix()
        for line, imported, reason in violations(path.read_text(encoding="utf-8"),
                                                 module_name(path, REPO),
                                                 path.name == "__init__.py"):
            found.setdefault((label, imported), []).append(
                f"{label}:{line}: imports {imported}: {reason}")
    return found


def import_edges(source: str, module: str, is_package: bool = False) -> list[tuple[str, Import]]:
    """``(imported layer, import)`` for each import of ``module`` that runs (at module level or
    inside a function, not only under ``TYPE_CHECKING``) and reaches another layer."""
    own = layer_of(module)
    edges = []
    for imported in imports_of(source, module, is_package):
        target = layer_of(imported.module)
        if target is not None and target != own and not imported.type_only:
            edges.append((target, imported))
    return edges


def package_graph() -> dict[str, dict[str, str]]:
    """The package-level import graph: layer -> {layer it imports: ``file:line`` of the first
    such import}, without the imports in ``KNOWN_EXCEPTIONS``."""
    graph: dict[str, dict[str, str]] = {}
    for path in package_modules():
        label = path.relative_to(REPO).as_posix()
        module = module_name(path, REPO)
        own = graph.setdefault(str(layer_of(module)), {})
        for target, imported in import_edges(path.read_text(encoding="utf-8"), module,
                                             path.name == "__init__.py"):
            if (label, imported.module) not in KNOWN_EXCEPTIONS:
                own.setdefault(target, f"{label}:{imported.line}")
    return graph


def find_cycle(graph: Mapping[str, Set[str] | Mapping[str, str]]) -> list[str] | None:
    """A cycle of ``graph`` (node -> the nodes it imports) as its path ``[a, b, ..., a]``;
    ``None`` when there is none. Depth first, nodes in sorted order (the same answer each run)."""
    done: set[str] = set()
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        path.append(node)
        for successor in sorted(graph.get(node, ())):
            if successor in path:
                return path[path.index(successor):] + [successor]
            if successor not in done:
                found = visit(successor)
                if found is not None:
                    return found
        path.pop()
        done.add(node)
        return None

    for start in sorted(graph):
        if start not in done:
            cycle = visit(start)
            if cycle is not None:
                return cycle
    return None


# -- the package ---------------------------------------------------------------------------------

def test_every_subpackage_has_a_layer():
    subpackages = {path.parent.relative_to(REPO / PACKAGE).parts[0]
                   for path in package_modules() if path.parent != REPO / PACKAGE}
    assert subpackages, "no modules found"
    assert subpackages <= set(LAYER_RANK), (
        f"give {sorted(subpackages - set(LAYER_RANK))} a layer in LAYER_RANK and "
        "docs/architecture.md")


def test_imports_follow_the_layering():
    found = all_violations()
    new = [line for key, lines in sorted(found.items()) if key not in KNOWN_EXCEPTIONS
           for line in lines]
    assert not new, "imports against the layering (docs/architecture.md):\n" + "\n".join(new)


def test_packages_import_one_another_without_a_cycle():
    graph = package_graph()
    cycle = find_cycle(graph)
    assert cycle is None, "the packages import one another in a cycle: " + " -> ".join(
        [cycle[0]] + [f"{b} ({graph[a][b]})" for a, b in zip(cycle, cycle[1:])])


def test_known_exceptions_still_exist():
    found = all_violations()
    gone = [f"{file} no longer imports {module}" for file, module in KNOWN_EXCEPTIONS
            if (file, module) not in found]
    assert not gone, "remove from KNOWN_EXCEPTIONS: " + "; ".join(gone)


# -- the checker, on sources made up for it ------------------------------------------------------

@pytest.mark.parametrize("module, source, expected", [
    ("pegimp_ros.core.impedance", "from pegimp_ros.robot.base import Outcome\n",
     "core may not import robot"),
    ("pegimp_ros.core.impedance", "def f():\n    import rclpy\n", "core never imports ROS"),
    ("pegimp_ros.core.impedance", "def f():\n    from rclpy.serialization import x\n",
     "core never imports ROS"),
    ("pegimp_ros.campaign.store", "from rclpy.node import Node\n",
     "campaign imports ROS at module level"),
    ("pegimp_ros.campaign.store", "import pegimp_msgs.msg\n",
     "campaign imports ROS at module level"),
    ("pegimp_ros.bag.writer", "def f():\n    from rclpy.node import Node\n",
     "bag imports ROS inside a function"),
    ("pegimp_ros.robot.base", "def f():\n    from pegimp_ros.nodes import common\n",
     "robot may not import nodes"),
    ("pegimp_ros.robot.sim.model", "from ...cli import main\n", "robot may not import cli"),
    ("pegimp_ros.nodes.recorder", "from pegimp_ros.cli.progress import progress_bar\n",
     "nodes may not import cli"),
    ("pegimp_ros.analysis.stats", "import torch\n", "torch is imported only in learning"),
    ("pegimp_ros.robot.sim.model", "import mujoco\n", "mujoco is imported only in robot.physics"),
    ("pegimp_ros.campaign.store", "from pegimp_ros.gui import window\n",
     "subpackage without a layer"),
    ("pegimp_ros.bag.reader", "class R:\n    def f(self):\n        lambda: __import__('os')\n"
     "        import std_srvs.srv\n", "bag imports ROS inside a function"),
    ("pegimp_ros.robot.replay.data", "def f():\n    from pegimp_ros.campaign.store import x\n",
     "robot may not import campaign (a layer above it)"),
    ("pegimp_ros.robot.replay.data", "def f():\n    from pegimp_ros.learning import datasets\n",
     "robot may not import learning (a layer of the same rank 3)"),
    ("pegimp_ros.campaign.scheduler", "from typing import TYPE_CHECKING\n"
     "if TYPE_CHECKING:\n    from pegimp_ros.adaptive.planner import AdaptivePlanner\n",
     "campaign may not import adaptive (a layer above it)"),
    ("pegimp_ros.analysis.table", "from pegimp_ros.campaign.store import read_results\n",
     "analysis may not import campaign (a layer of the same rank 4)"),
    ("pegimp_ros.records.reader", "def f():\n    from pegimp_ros.robot.base import Outcome\n",
     "records may not import robot (a layer above it)"),
    ("pegimp_ros.learning.datasets", "from ..adaptive.learner import AdaptiveLearner\n",
     "learning may not import adaptive (a layer above it)"),
])
def test_checker_flags_an_import_against_the_layering(module, source, expected):
    found = violations(source, module)
    assert len(found) == 1, found
    assert expected in found[0][2]


@pytest.mark.parametrize("module, source", [
    ("pegimp_ros.nodes.recorder", "import rclpy\nfrom pegimp_msgs.msg import TrialResult\n"),
    ("pegimp_ros.cli.campaign", "from pegimp_ros.nodes import common\nimport rclpy\n"),
    ("pegimp_ros.robot.base", "from pegimp_ros.core.impedance import ImpedanceParameters\n"),
    ("pegimp_ros.robot.replay.data", "def f():\n    from pegimp_ros.records import reader\n"),
    ("pegimp_ros.adaptive.planner", "from pegimp_ros.campaign.store import CampaignStore\n"
     "from pegimp_ros.learning.service import FeasibilityModel\n"),
    ("pegimp_ros.nodes.adaptive_parameters", "from pegimp_ros.adaptive import planner\n"),
    ("pegimp_ros.records.reader", "from pegimp_ros.bag.reader import read_messages\n"),
    ("pegimp_ros.campaign.bag_check",
     "def f():\n    from rclpy.serialization import deserialize_message\n"
     "    from pegimp_msgs.msg import TrialResult\n"),
    ("pegimp_ros.campaign.scheduler", "from typing import TYPE_CHECKING\n"
     "if TYPE_CHECKING:\n    from pegimp_msgs.msg import TrialResult\n"),
    ("pegimp_ros.learning.training", "import torch\n"),
    ("pegimp_ros.robot.physics.engine", "import mujoco\n"),
    ("pegimp_ros.core", "import json\n"),
])
def test_checker_allows_an_import_that_follows_the_layering(module, source):
    assert violations(source, module) == []


def test_checker_resolves_relative_imports():
    found = violations("from ..nodes.common import RELIABLE_QOS\n", "pegimp_ros.robot.base")
    assert found == [(1, "pegimp_ros.nodes.common",
                      "robot may not import nodes (a layer above it)")]
    assert violations("from . import model\nfrom .model import SimModel\n",
                      "pegimp_ros.robot.sim", is_package=True) == []
    package = violations("from ... import cli\n", "pegimp_ros.robot.sim", is_package=True)
    assert [module for _, module, _ in package] == ["pegimp_ros.cli"]
    absolute = violations("from pegimp_ros import nodes\n", "pegimp_ros.core.impedance")
    assert [module for _, module, _ in absolute] == ["pegimp_ros.nodes"]


# -- the cycle check, on graphs and sources made up for it ---------------------------------------

@pytest.mark.parametrize("graph, cycle", [
    ({"a": {"b"}, "b": {"a"}}, ["a", "b", "a"]),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, ["a", "b", "c", "a"]),
    ({"a": {"b"}, "b": {"c"}, "c": {"b"}}, ["b", "c", "b"]),
    ({"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": {"b"}}, ["b", "d", "b"]),
])
def test_cycle_detector_finds_the_cycle_and_its_path(graph, cycle):
    assert find_cycle(graph) == cycle


@pytest.mark.parametrize("graph", [
    {},
    {"a": set()},
    {"cli": {"nodes", "core"}, "nodes": {"robot", "core"}, "robot": {"core"}, "core": set()},
    {"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set()},  # a diamond is no cycle
])
def test_cycle_detector_passes_a_graph_without_a_cycle(graph):
    assert find_cycle(graph) is None


def test_a_lazy_import_is_an_edge_of_the_graph_a_type_checking_one_is_not():
    lazy = import_edges("def f():\n    from pegimp_ros.campaign.store import x\n",
                        "pegimp_ros.robot.replay.data")
    assert [(layer, imported.lazy) for layer, imported in lazy] == [("campaign", True)]
    type_only = import_edges("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                             "    from pegimp_ros.adaptive.planner import AdaptivePlanner\n",
                             "pegimp_ros.campaign.scheduler")
    assert type_only == []
    own = import_edges("from pegimp_ros.campaign.config import CampaignConfig\n",
                       "pegimp_ros.campaign.scheduler")
    assert own == []
    lazy_cycle = {"robot": {layer for layer, _ in lazy}, "campaign": {"robot"}}
    assert find_cycle(lazy_cycle) == ["campaign", "robot", "campaign"]
