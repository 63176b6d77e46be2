"""``pegimp campaign --live [PORT]``: the Foxglove live view of the run (docs/live.md); the
node is :mod:`pegimp_ros.nodes.live_view`, its core :mod:`pegimp_ros.campaign.live`."""

from __future__ import annotations

import argparse
import socket
import sys
from typing import Any

from pegimp_ros.cli._arguments import flag, given_options
from pegimp_ros.cli.main import CommandError

DEFAULT_PORT = 8765
LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


def port_number(text: str) -> int:
    """A TCP port, 1..65535."""
    try:
        port = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"must be a port number, got {text!r}") from error
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be within [1, 65535], got {port}")
    return port


def add_host_port(parser: argparse.ArgumentParser, port_flag: str, host_flag: str,
                  optional_port: bool) -> None:
    """The live view's port and host options (``--live [PORT]`` or ``--port``)."""
    if optional_port:
        parser.add_argument(port_flag, nargs="?", const=DEFAULT_PORT, default=None,
                            type=port_number, metavar="PORT",
                            help=f"serve the run to Foxglove (ws://HOST:PORT, read-only; "
                                 f"default port {DEFAULT_PORT}) from a live_view node; its "
                                 "death is a warning (default off; docs/live.md)")
    else:
        parser.add_argument(port_flag, type=port_number, default=DEFAULT_PORT,
                            help=f"WebSocket port (default {DEFAULT_PORT})")
    parser.add_argument(host_flag, default="127.0.0.1", metavar="HOST",
                        help="address to serve on (default 127.0.0.1, this PC only); another "
                             "one, e.g. 0.0.0.0 for a lab, lets anyone who reaches the port "
                             "watch")


def add_options(parser: argparse.ArgumentParser) -> None:
    """--live and --live-host."""
    group = parser.add_argument_group("live view (Foxglove)")
    add_host_port(group, "--live", "--live-host", optional_port=True)  # type: ignore[arg-type]


def check_address(host: str, port: int, option: str) -> None:
    """The live view can listen on ``host:port``; warn when others can reach it.

    :raises CommandError: naming the option.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as error:
        raise CommandError(f"{option} {host}: not an address of this PC ({error})") from error
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as error:
            raise CommandError(f"{option}: cannot serve on {host}:{port} ("
                               f"{error.strerror or error}); another program or live view "
                               "holds it, choose another port") from error
    if host not in LOCAL_HOSTS:
        print(f"warning: the live view serves on {host}:{port}: anyone who reaches this port "
              "can watch the campaign (read-only)", file=sys.stderr)


def check_options(args: argparse.Namespace) -> None:
    """Refuse ``--live-host`` without ``--live``; check the address of ``--live``.

    :raises CommandError: in one line.
    """
    if "live_host" in given_options(args) and args.live is None:
        raise CommandError(f"{flag('live_host')} is an option of --live; add --live")
    if args.live is not None:
        check_address(args.live_host, args.live, "--live")


def parameters(args: argparse.Namespace) -> dict[str, Any] | None:
    """The live_view node's parameters of the run (None: no --live); says where it serves."""
    if getattr(args, "live", None) is None:
        return None
    print(f"live view: ws://{args.live_host}:{args.live} (open it in Foxglove with the layout "
          "config/foxglove/pegimp_live.json; docs/live.md)", file=sys.stderr)
    return {"host": args.live_host, "port": int(args.live)}
