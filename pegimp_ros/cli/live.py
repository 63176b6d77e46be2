"""``pegimp live``: the Foxglove live view of a running graph (e.g. on the lab PC of a
``--remote-cells`` campaign); the ``live_view`` node in this process (docs/live.md)."""

from __future__ import annotations

import argparse
import os

from pegimp_ros.cli._arguments import int_at_least
from pegimp_ros.cli.campaign_live import add_host_port, check_address
from pegimp_ros.cli.main import CommandError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "live", help="serve a running campaign to Foxglove (WebSocket, read-only)",
        description="Serve the pegimp topics of a running campaign (commands, results, wrench, "
                    "campaign status, joint states, FRI, diagnostics) and a campaign summary "
                    "to Foxglove over its WebSocket protocol, read-only, until Ctrl-C. Open "
                    "ws://HOST:PORT in Foxglove and import config/foxglove/pegimp_live.json "
                    "(docs/live.md).")
    add_host_port(parser, "--port", "--host", optional_port=False)
    parser.add_argument("--cells", nargs="+", default=[], metavar="NAMESPACE",
                        help="cell namespaces subscribed at once, e.g. /cell1 /cell2 (default: "
                             "the root namespace; pegimp topics of other namespaces are found "
                             "as they appear)")
    parser.add_argument("--backlog", type=int_at_least(16), default=1024,
                        help="messages buffered per viewer; a viewer that cannot keep up "
                             "loses its oldest ones, counted in the log (default 1024)")
    parser.add_argument("--campaign-dir", default="",
                        help="the campaign directory, when this PC has it: an adaptive "
                             "campaign's proposals in the summary (default: none)")
    parser.set_defaults(handler=run_live)


def _namespace(text: str) -> str:
    name = "/" + text.strip().strip("/")
    if name == "/":
        return ""
    if not all(part.isidentifier() for part in name[1:].split("/")):
        raise CommandError(f"--cells: {text!r} is not a ROS namespace (e.g. /cell1)")
    return name


def run_live(args: argparse.Namespace) -> int:
    from pegimp_ros.cli._arguments import check_ros_domain_id
    from pegimp_ros.nodes import live_view

    cells = [_namespace(c) for c in args.cells] or [""]
    check_ros_domain_id()
    check_address(args.host, args.port, "--port")
    print(f"live view: ws://{args.host}:{args.port} for "
          f"{', '.join(c or '/' for c in cells)}; Ctrl-C ends it")
    cell_list = "[" + ", ".join(f"'{c}'" for c in cells) + "]"
    ros_args = ["pegimp live", "--ros-args", "-p", f"host:={args.host}", "-p",
                f"port:={args.port}", "-p", f"cells:={cell_list}", "-p",
                f"backlog:={args.backlog}"]
    if args.campaign_dir:
        ros_args += ["-p", f"campaign_dir:={os.path.abspath(args.campaign_dir)}"]
    return live_view.main(ros_args)
