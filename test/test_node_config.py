"""The shipped config/*.yaml files match the nodes' parameters and start the real nodes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from pegimp_ros.nodes.common import ParameterSpec

REPO = Path(__file__).resolve().parent.parent


def specs(node: str) -> tuple[ParameterSpec, ...]:
    if node == "robot_bridge":
        from pegimp_ros.nodes.robot_bridge import BRIDGE_PARAMETERS
        return BRIDGE_PARAMETERS
    if node == "trial_scheduler":
        from pegimp_ros.nodes.trial_scheduler import SCHEDULER_PARAMETERS
        return SCHEDULER_PARAMETERS
    from pegimp_ros.nodes.predictor import PREDICTOR_PARAMETERS
    return PREDICTOR_PARAMETERS


@pytest.mark.parametrize("node", ["robot_bridge", "trial_scheduler", "predictor"])
def test_config_file_lists_exactly_the_declared_parameters(node):
    document = yaml.safe_load((REPO / "config" / f"{node}.yaml").read_text())
    (parameters,) = [v["ros__parameters"] for v in document.values()]
    declared = {spec.name: spec for spec in specs(node)}
    assert set(parameters) == set(declared)
    for name, value in parameters.items():
        default = declared[name].default
        assert type(value) is type(default), f"{name}: {value!r} vs default {default!r}"


def test_bridge_starts_from_its_config_file_and_stops_on_sigint():
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", "robot_bridge", "--ros-args",
         "--params-file", str(REPO / "config" / "robot_bridge.yaml"), "-p", "time_scale:=0.0",
         "-r", "__ns:=/cellcfg"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        deadline = time.monotonic() + 30.0
        lines = []
        assert process.stdout is not None
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            lines.append(line)
            if "robot bridge ready" in line:
                break
        assert "backend=sim" in lines[-1] and "/cellcfg/pegimp/trial_command" in lines[-1], lines
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_bad_parameter_value_is_a_clear_error():
    completed = subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", "robot_bridge", "--ros-args",
         "-p", "backend:=ur5"], capture_output=True, text=True, timeout=60,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert completed.returncode == 2
    assert "backend = 'ur5' is not one of sim, sunrise" in completed.stderr
    assert "Traceback" not in completed.stderr
    completed = subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", "trial_scheduler", "--ros-args",
         "-p", "output_dir:=/tmp/pegimp-cfg-test", "-p", "pegs:=[octagon]"],
        capture_output=True, text=True, timeout=60,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert completed.returncode == 2
    assert "unknown peg 'octagon'" in completed.stderr


def run_node(node: str, *ros_args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``pegimp run NODE --ros-args ...`` to its end (each case here is refused at start)."""
    return subprocess.run(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", node, "--ros-args", *ros_args],
        capture_output=True, text=True, timeout=90, cwd=cwd,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def refusal(completed: subprocess.CompletedProcess) -> str:
    """The one line a refused start prints (exit code 2, no traceback)."""
    assert completed.returncode == 2, completed.stdout + completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1, completed.stderr
    return lines[0]


@pytest.mark.parametrize("node, typo, nearest", [
    ("robot_bridge", "backnd:=sunrise", "backend"),
    ("trial_scheduler", "output_dirr:=/tmp/pegimp-typo", "output_dir"),
    ("recorder", "flush_period:=2.0", "flush_period_s"),
    ("predictor", "feasible_treshold:=0.7", "feasible_threshold"),
    ("fri_monitor", "robot_modle:=iiwa7", "robot_model"),
])
def test_a_misspelt_parameter_is_refused_naming_the_nearest(node, typo, nearest):
    line = refusal(run_node(node, "-p", "use_sim_time:=false", "-p", typo))
    name = typo.split(":=")[0]
    assert line == (f"[ERROR] {node}: unknown parameter {name!r} (did you mean {nearest!r}?)")


def test_params_file_keys_of_the_node_and_of_wildcards_are_checked(tmp_path):
    params = tmp_path / "bridge.yaml"
    params.write_text("robot_bridge:\n  ros__parameters:\n    backnd: sunrise\n"
                      "/**:\n  ros__parameters:\n    time_scale: 0.0\n    wrench_rte_hz: 10.0\n"
                      "other_node:\n  ros__parameters:\n    not_mine: 1\n")
    line = refusal(run_node("robot_bridge", "--params-file", str(params)))
    assert line == ("[ERROR] robot_bridge: unknown parameters 'backnd' (did you mean "
                    "'backend'?), 'wrench_rte_hz' (did you mean 'wrench_rate_hz'?)")
    # A name with nothing near it lists the declared ones.
    line = refusal(run_node("predictor", "-p", "xyzzy:=1"))
    assert line.startswith("[ERROR] predictor: unknown parameter 'xyzzy' (known: ")
    assert "model_path" in line and "use_sim_time" in line


def test_bridge_takes_every_backends_options_and_rclpys_own(tmp_path):
    """The bridge declares the options of all backends (the chosen one uses its own): a
    sunrise option with the sim backend, and use_sim_time, are no typos."""
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "run", "robot_bridge", "--ros-args",
         "-p", "backend:=sim", "-p", "host:=10.0.0.9", "-p", "use_sim_time:=false",
         "-p", "start_type_description_service:=false", "-r", "__ns:=/cellopt"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        assert process.stdout is not None
        lines = []
        for line in process.stdout:
            lines.append(line)
            if "robot bridge ready" in line or "[ERROR]" in line:
                break
        assert "robot bridge ready: backend=sim" in lines[-1], lines
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_missing_or_broken_params_file_is_one_line(tmp_path):
    line = refusal(run_node("robot_bridge", "--params-file", "missing.yaml", cwd=tmp_path))
    assert line == "[ERROR] params file missing.yaml: No such file or directory"
    broken = tmp_path / "broken.yaml"
    broken.write_text("robot_bridge:\n  ros__parameters:\n    backend: [sim\n")
    line = refusal(run_node("trial_scheduler", "--params-file", str(broken)))
    assert line.startswith(f"[ERROR] params file {broken}: not valid YAML: ")
    assert "(line 4, column 1)" in line
    # YAML, but not the ros__parameters layout: rcl's reason, without its own log line.
    layout = tmp_path / "layout.yaml"
    layout.write_text("robot_bridge:\n  backend: sim\n")
    line = refusal(run_node("robot_bridge", "--params-file", str(layout)))
    assert line == (f"[ERROR] params file {layout}: Cannot have a value before "
                    "ros__parameters at line 2")


def test_config_path_names_the_shipped_file_from_any_directory(tmp_path):
    for node in ("robot_bridge", "trial_scheduler", "recorder", "predictor", "fri_monitor"):
        completed = subprocess.run(
            [sys.executable, "-m", "pegimp_ros.cli.main", "config-path", node],
            capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert completed.returncode == 0, completed.stderr
        path = Path(completed.stdout.strip())
        assert path.is_absolute() and path == REPO / "config" / f"{node}.yaml"
    readme = (REPO / "README.md").read_text()
    assert "--params-file $(pegimp config-path robot_bridge)" in readme
