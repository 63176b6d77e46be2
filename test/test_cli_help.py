"""Every option of the offline commands says what it does and what it does by default."""

from __future__ import annotations

import argparse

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
