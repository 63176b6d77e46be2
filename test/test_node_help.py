"""``--help`` of every node prints its declared parameters and exits without starting it."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pegimp_ros.cli.run import NODES
from pegimp_ros.nodes.common import ParameterSpec, format_parameters, help_requested

#: The ParameterSpec table of each node module.
TABLES = {"trial_scheduler": "SCHEDULER_PARAMETERS", "robot_bridge": "BRIDGE_PARAMETERS",
          "recorder": "RECORDER_PARAMETERS", "predictor": "PREDICTOR_PARAMETERS",
          "fri_monitor": "FRI_MONITOR_PARAMETERS", "live_view": "LIVE_VIEW_PARAMETERS"}


def _specs(node: str) -> tuple[ParameterSpec, ...]:
    return getattr(importlib.import_module(NODES[node]), TABLES[node])


def _env() -> dict[str, str]:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _check(completed: subprocess.CompletedProcess[str], node: str, cwd: Path) -> None:
    assert completed.returncode == 0, completed.stderr
    out = completed.stdout
    assert out.startswith(f"usage: {node}"), out[:200]
    for spec in _specs(node):
        line = next((text for text in out.splitlines()
                     if text.strip().startswith(f"{spec.name}  (")), None)
        assert line is not None, f"{node}: parameter {spec.name} not listed"
        assert "default" in line
        if spec.choices:
            assert all(choice in line for choice in spec.choices), line
        if spec.min_value is not None:
            assert "range" in line, line
        assert spec.description in out
    assert list(cwd.iterdir()) == [], f"{node} --help wrote {list(cwd.iterdir())}"
    assert "[INFO]" not in completed.stderr + out  # no node was started


def test_every_registered_node_has_a_parameter_table() -> None:
    assert set(NODES) == set(TABLES)


@pytest.mark.parametrize("node", sorted(NODES))
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_pegimp_run_node_help_lists_parameters(node: str, flag: str, tmp_path: Path) -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", node, flag], cwd=tmp_path,
        capture_output=True, text=True, timeout=120.0, env=_env())
    _check(completed, node, tmp_path)


@pytest.mark.parametrize("node", sorted(NODES))
def test_console_script_help_lists_parameters(node: str, tmp_path: Path) -> None:
    script = shutil.which(node, path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip(f"console script {node} not installed next to {sys.executable}")
    completed = subprocess.run([script, "--help"], cwd=tmp_path, capture_output=True,
                               text=True, timeout=120.0, env=_env())
    _check(completed, node, tmp_path)


def test_help_after_ros_args_is_left_to_ros() -> None:
    assert help_requested(["robot_bridge", "--help"])
    assert help_requested(["robot_bridge", "-h", "--ros-args", "-p", "seed:=1"])
    assert not help_requested(["robot_bridge", "--ros-args", "--help"])
    assert not help_requested(["robot_bridge", "--ros-args", "-p", "backend:=sim"])
    assert not help_requested(["robot_bridge"])


def test_format_shows_defaults_ranges_and_choices() -> None:
    text = format_parameters("demo", "Does a thing.", (
        ParameterSpec("rate", 10.0, "a rate, Hz", 0.5, 100.0),
        ParameterSpec("mode", "a", "the mode", choices=("a", "b")),
        ParameterSpec("names", ["x"], "some names"),
        ParameterSpec("on", False, "a switch")))
    assert "rate  (float; default 10.0; range 0.5 .. 100.0)" in text
    assert "mode  (str; default 'a'; one of: a, b)" in text
    assert "names  (list; default ['x'])" in text
    assert "on  (bool; default false)" in text
    assert "Does a thing." in text
