"""Every option of the offline commands says what it does and what it does by default."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from pegimp_ros.cli.main import build_parser, plural

#: Commands whose options are checked (``run`` hands its arguments to a node).
COMMANDS = ("analyze", "bag info", "bag recover", "bag play", "bag import-paper", "campaign",
            "evaluate", "fake-sunrise", "predict", "train")


def _subparser(parser: argparse.ArgumentParser, path: str) -> argparse.ArgumentParser:
    for name in path.split():
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_with_its_default(command: str) -> None:
    parser = _subparser(build_parser(), command)
    checked = 0
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = action.option_strings[-1] if action.option_strings else action.dest
        assert action.help and len(action.help) > 10, f"{command} {name}: no help"
        flag = isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction))
        if action.option_strings and not action.required and not flag:
            assert "default" in action.help, f"{command} {name}: default not stated"
        if action.required and action.option_strings:
            assert "required" in action.help, f"{command} {name}: not marked required"
        checked += 1
    assert checked >= 1


def test_numeric_defaults_in_help_match_the_parser() -> None:
    """Where help names a number as the default, it is the one the parser uses."""
    import re

    for command in COMMANDS:
        for action in _subparser(build_parser(), command)._actions:
            if not action.help or not isinstance(action.default, (int, float)) or isinstance(
                    action.default, bool):
                continue
            stated = re.search(r"default (-?[0-9][0-9.]*)", action.help)
            if stated:
                assert float(stated.group(1)) == action.default, (command, action.dest)


def test_plural() -> None:
    assert plural(1, "success") == "1 success"
    assert plural(2, "success") == "2 successes"
    assert plural(0, "trial") == "0 trials"
    assert plural(1, "partial") == "1 partial"
    assert plural(74, "partial") == "74 partials"
    assert plural(20, "epoch") == "20 epochs"
    assert plural(1, "epoch") == "1 epoch"


# --- refusals before anything starts (the real command, as a user runs it) ------------------------
def pegimp(*args: str, env: dict[str, str] | None = None,
           timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                                   **(env or {})))


def assert_refused(done: subprocess.CompletedProcess[str], message: str) -> None:
    """Exit code 2 and one line on stderr holding ``message``, nothing on stdout."""
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and not done.stdout.strip(), done.stdout


@pytest.mark.parametrize("args, message", [
    (["--host", "172.31.1.147"],
     "--host is an option of the sunrise backend; add --backend sunrise"),
    (["--backend", "sim", "--port", "30005"],
     "--port is an option of the sunrise backend, not of --backend sim"),
    (["--backend", "sunrise", "--time-scale", "1"],
     "--time-scale is an option of the sim, replay and physics backends, not of --backend "
     "sunrise"),
    (["--design-file", "f.csv"], "--design-file is an option of the file design; add --design "
                                 "file"),
    (["--min-probability", "0.7"], "--min-probability is an option of the suggested design"),
    (["--design", "file", "--design-file", "f.csv", "--count", "3"],
     "--count is an option of the paper, uniform and suggested designs, not of --design file"),
    (["--fri-port", "30300"], "--fri-port is an option of --fri; add --fri"),
    (["--clock-skew-warn", "2"], "--clock-skew-warn is an option of --remote-cells"),
    (["--remote-cells", "/cell1", "--wrench-rate-hz", "50"],
     "--wrench-rate-hz sets a bridge, and with --remote-cells the bridges run on the cell PCs"),
    (["--model", "m", "--no-predictor"], "--model is the predictor's model; drop --no-predictor"),
])
def test_an_option_the_campaign_would_ignore_is_refused(tmp_path, args, message) -> None:
    out = tmp_path / "campaign"
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), *args), message)
    assert not out.exists()


def test_an_option_of_another_backend_is_refused_by_pegimp_cell(tmp_path) -> None:
    logs = tmp_path / "cell"
    base = ["cell", "--namespace", "/cell1", "--log-dir", str(logs)]
    assert_refused(pegimp(*base, "--time-scale", "0.1"),
                   "--time-scale is an option of the sim, replay and physics backends; add "
                   "--backend sim (or replay, physics)")
    assert_refused(pegimp(*base, "--seed", "3"), "--seed is an option of the sim, replay and "
                                                 "physics backends")
    assert_refused(pegimp(*base, "--backend", "sim", "--host", "10.0.0.2"),
                   "--host is an option of the sunrise backend, not of --backend sim")
    assert_refused(pegimp(*base, "--fri-port", "30300"), "--fri-port is an option of --fri")
    assert not logs.exists()


def _range(node: str, name: str) -> str:
    """``[low, high]`` of a node's parameter as its own table declares it."""
    import importlib

    module, table = {"trial_scheduler": ("trial_scheduler", "SCHEDULER_PARAMETERS"),
                     "robot_bridge": ("robot_bridge", "BRIDGE_PARAMETERS"),
                     "fri_monitor": ("fri_monitor", "FRI_MONITOR_PARAMETERS")}[node]
    specs = getattr(importlib.import_module(f"pegimp_ros.nodes.{module}"), table)
    spec = next(s for s in specs if s.name == name)
    return f"[{spec.min_value}, {spec.max_value}]"


@pytest.mark.parametrize("args, flag, node, parameter", [
    (["--time-scale", "-1"], "--time-scale", "robot_bridge", "time_scale"),
    (["--wrench-rate-hz", "5000"], "--wrench-rate-hz", "robot_bridge", "wrench_rate_hz"),
    (["--backend", "sunrise", "--port", "70000"], "--port", "robot_bridge", "port"),
    (["--trial-timeout", "0"], "--trial-timeout", "trial_scheduler", "trial_timeout_s"),
    (["--max-retries", "1000"], "--max-retries", "trial_scheduler", "max_retries"),
    (["--repeats", "0"], "--repeats", "trial_scheduler", "repeats"),
    (["--count", "-2"], "--count", "trial_scheduler", "count"),
    (["--seed", "-1"], "--seed", "trial_scheduler", "seed"),
    (["--max-outage", "-5"], "--max-outage", "trial_scheduler", "max_outage_s"),
    (["--remote-cells", "/c1", "--clock-skew-warn", "4000"], "--clock-skew-warn",
     "trial_scheduler", "clock_skew_warn_s"),
])
def test_a_value_outside_the_nodes_range_is_refused_at_once(tmp_path, args, flag, node,
                                                             parameter) -> None:
    out = tmp_path / "campaign"
    done = pegimp("campaign", "--peg", "square", "--out", str(out), *args)
    assert_refused(done, f"argument {flag}: must be within {_range(node, parameter)}, got ")
    assert not out.exists()


def test_every_cells_port_must_be_in_range(tmp_path) -> None:
    out = tmp_path / "campaign"
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), "--backend",
                          "sunrise", "--port", "65535", "--cells", "2"),
                   "--port 65535: 2 cells need TCP ports 65535..65536")
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), "--fri",
                          "--fri-port", "65535", "--cells", "2"),
                   "--fri-port 65535: cells need UDP ports 65535..65536")
    assert not out.exists()


def test_cell_values_are_checked_against_the_bridge_and_fri_monitor(tmp_path) -> None:
    logs = tmp_path / "cell"
    base = ["cell", "--namespace", "/cell1", "--log-dir", str(logs)]
    done = pegimp(*base, "--port", "0")
    assert_refused(done, f"argument --port: must be within {_range('robot_bridge', 'port')}")
    done = pegimp(*base, "--trial-timeout", "7200")
    assert_refused(done, "argument --trial-timeout: must be within "
                         f"{_range('robot_bridge', 'default_trial_timeout_s')}")
    done = pegimp(*base, "--fri", "--fri-port", "70000")
    assert_refused(done, f"argument --fri-port: must be within {_range('fri_monitor', 'port')}")
    assert not logs.exists()


@pytest.mark.parametrize("value", ["300", "102", "-1", "cell1"])
def test_a_ros_domain_id_out_of_range_is_refused(tmp_path, value) -> None:
    out, logs = tmp_path / "campaign", tmp_path / "cell"
    message = f"ROS_DOMAIN_ID={value} is not a ROS domain: use an integer 0..101"
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out),
                          env={"ROS_DOMAIN_ID": value}), message)
    assert_refused(pegimp("cell", "--namespace", "/cell1", "--backend", "sim", "--log-dir",
                          str(logs), env={"ROS_DOMAIN_ID": value}), message)
    assert not out.exists() and not logs.exists()


def test_a_model_that_does_not_load_is_refused_before_the_campaign(tmp_path) -> None:
    out = tmp_path / "campaign"
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), "--model",
                          str(tmp_path / "missing")), f"--model {tmp_path / 'missing'}: ")
    (tmp_path / "empty").mkdir()
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), "--model",
                          str(tmp_path / "empty")), "model.safetensors missing")
    assert not out.exists()


def test_a_sunrise_campaign_without_a_usable_secret_is_refused(tmp_path) -> None:
    out = tmp_path / "campaign"
    assert_refused(pegimp("campaign", "--peg", "square", "--out", str(out), "--backend",
                          "sunrise", "--secret-file", str(tmp_path / "no_secret")),
                   "--backend sunrise: cannot read the Sunrise secret file")
    assert not out.exists()


def test_evaluate_allow_training_data_needs_a_model() -> None:
    assert_refused(pegimp("evaluate", "--allow-training-data", "--no-progress"),
                   "--allow-training-data is an option of --model; add --model MODEL")
    assert_refused(pegimp("evaluate", "--model", "m", "--folds", "3"),
                   "--folds is an option of the cross-validation, which --model replaces")
