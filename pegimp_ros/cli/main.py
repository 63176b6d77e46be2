"""``pegimp``: the offline command-line tool.

Every module in :mod:`pegimp_ros.cli` that defines ``register(subparsers)`` contributes its
subcommands. ``register`` adds a parser and sets ``handler`` to a function taking the parsed
arguments and returning the exit code. Handlers import heavy libraries themselves, so
``pegimp --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from typing import NoReturn

import pegimp_ros.cli as cli_package
from pegimp_ros.campaign.supervisor import ExitCode
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.text import plural as plural  # re-exported for the subcommands


class CommandError(PegimpError):
    """A user error: printed as one line without a traceback, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line (``pegimp campaign: error: argument --port:
    must be within [1, 65535], got 70000``), exit code 2; ``--help`` shows the usage."""

    def error(self, message: str) -> NoReturn:
        self.exit(ExitCode.USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pegimp",
        description="Impedance-parameter campaigns for peg-in-hole assembly on a KUKA LBR.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(cli_package.__path__), key=lambda m: m.name):
        if info.name in ("main", "__init__") or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{cli_package.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pegimp``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    name = " ".join(["pegimp", args.command]
                    + [getattr(args, "bag_command", None) or ""]).strip()
    try:
        return int(args.handler(args) or 0)
    except CommandError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return ExitCode.USAGE
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED


if __name__ == "__main__":
    # Run the package module, not this __main__ copy, so that CommandError is one class.
    from pegimp_ros.cli.main import main as package_main

    sys.exit(package_main())
