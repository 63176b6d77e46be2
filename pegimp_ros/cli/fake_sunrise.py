"""``pegimp fake-sunrise``: serve the Sunrise protocol on loopback, driven by the sim backend."""

from __future__ import annotations

import argparse
import signal
import sys

from pegimp_ros.cli._arguments import (
    int_at_least,
    non_negative_float,
    positive_float,
    probability,
)
from pegimp_ros.cli.main import CommandError
from pegimp_ros.core.processes import StopFlag


def register(subparsers: argparse._SubParsersAction) -> None:
    """The ``fake-sunrise`` command. Long because it declares each fault option once, in the
    order ``--help`` shows them."""
    parser = subparsers.add_parser(
        "fake-sunrise", help="run a fake KUKA Sunrise trial server (sim-driven) for testing",
        description="Serve the Sunrise command-channel protocol (docs/sunrise_protocol.md) on a "
                    "TCP port, running every trial in the sim backend. One client at a time; "
                    "clients must send the shared secret (--secret-file or the "
                    "PEGIMP_SUNRISE_SECRET_FILE / PEGIMP_SUNRISE_SECRET environment variables, "
                    "never on the command line). Prints the bound address; stop with Ctrl-C.")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback)")
    parser.add_argument("--port", type=int, default=30001,
                        help="port to bind; 0 picks a free one (default 30001)")
    parser.add_argument("--seed", type=int, default=0, help="sim seed (default 0)")
    parser.add_argument("--time-scale", type=non_negative_float, default=1.0,
                        help="1 real time, 0 as fast as possible (default 1)")
    parser.add_argument("--wrench-rate-hz", type=non_negative_float, default=200.0,
                        help="wrench samples per simulated second (default 200)")
    parser.add_argument("--rot-damping", choices=("fixed", "original"), default="fixed",
                        help="rotational-damping mode reported with each result (default fixed)")
    parser.add_argument("--secret-file", metavar="PATH",
                        help="file whose first line is the shared secret clients must send "
                             "(default: $PEGIMP_SUNRISE_SECRET_FILE, else $PEGIMP_SUNRISE_SECRET)")
    parser.add_argument("--client-timeout-s", type=positive_float, default=5.0,
                        help="drop a client that sent no valid line for this long (default 5)")
    fri = parser.add_argument_group("FRI monitoring session (reported in WELCOME/STATUS)")
    fri.add_argument("--fri-client-ip", metavar="IP", default=None,
                     help="run a fake FRI controller sending to this address (the PC's "
                          "fri_monitor); default: no FRI (state none)")
    fri.add_argument("--fri-port", type=int, default=30200,
                     help="the PC's FRI UDP port (default 30200)")
    fri.add_argument("--fri-send-period-ms", type=int, choices=(1, 2, 5, 10), default=5,
                     help="FRI send period (default 5)")
    fri.add_argument("--fri-version", choices=("1.x", "2.5", "2.7"), default="2.7",
                     help="FRI version of the fake controller (default 2.7)")
    fri.add_argument("--fri-fail", metavar="TEXT", default=None,
                     help="fault injection: opening the FRI session fails with TEXT (state "
                          "error; trials still run); default: it opens")
    fri.add_argument("--fri-loss", type=probability, default=0.0, metavar="P",
                     help="fault injection: the fake FRI controller drops each message it "
                          "sends with probability P, so the session's quality stays below good "
                          "(default 0)")
    faults = parser.add_argument_group("fault injection")
    faults.add_argument("--drop-after-samples", type=int_at_least(1), metavar="N",
                        help="drop the connection after N samples of each trial (default: never)")
    faults.add_argument("--delay-s", type=non_negative_float, default=0.0,
                        help="wait this long before handling each received line (default 0)")
    faults.add_argument("--garbage-every", type=int_at_least(1), metavar="N",
                        help="send a malformed line after every N-th sample (default: never)")
    faults.add_argument("--oversized-every", type=int_at_least(1), metavar="N",
                        help="send an over-long line after every N-th sample (default: never)")
    faults.add_argument("--no-handshake", action="store_true",
                        help="accept connections but never answer HELLO (default: answer)")
    faults.add_argument("--halted", metavar="REASON", default=None,
                        help="start halted, as the robot is after a motion error: every RUN is "
                             "refused 'halted REASON' (default: ready)")
    faults.add_argument("--resume-after-s", type=non_negative_float, default=None,
                        help="play the operator's resume this long after each halt (default: "
                             "never)")
    faults.add_argument("--protocol-version", type=int_at_least(1), metavar="N",
                        default=None,
                        help="speak protocol version N, as an older or newer robot application "
                             "does: a client of any other version is refused 'version' (default: "
                             "this PC's version)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from pegimp_ros.robot.sunrise import protocol as p
    from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer
    from pegimp_ros.robot.sunrise.fri_session import FriSessionOptions

    if not 0 <= args.port < 65536:
        raise CommandError(f"--port must be in 0..65535, got {args.port}")
    if not 0 < args.fri_port < 65536:
        raise CommandError(f"--fri-port must be in 1..65535, got {args.fri_port}")
    fri = None if args.fri_client_ip is None and args.fri_fail is None else FriSessionOptions(
        args.fri_client_ip or "127.0.0.1", args.fri_port, args.fri_send_period_ms,
        args.fri_version, args.fri_fail, args.fri_loss)
    try:
        secret = p.load_secret(args.secret_file)
    except p.SecretError as error:
        raise CommandError(str(error)) from error
    try:
        server = FakeSunriseServer(
            args.host, args.port, seed=args.seed, time_scale=args.time_scale, secret=secret,
            client_timeout_s=args.client_timeout_s,
            wrench_rate_hz=args.wrench_rate_hz, rot_damping=args.rot_damping,
            drop_after_samples=args.drop_after_samples, delay_s=args.delay_s,
            garbage_every=args.garbage_every, oversized_every=args.oversized_every,
            answer_handshake=not args.no_handshake, fri=fri, halted=args.halted,
            resume_after_s=args.resume_after_s,
            protocol_version=args.protocol_version or p.PROTOCOL_VERSION)
        server.start()
    except ValueError as error:
        raise CommandError(str(error)) from error
    except OSError as error:
        raise CommandError(f"cannot listen on {args.host}:{args.port}: "
                           f"{error.strerror or error}") from error
    stop = StopFlag()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # Also when started with SIGINT ignored (a background job), SIGINT stops it.
    previous_int = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        print(f"fake Sunrise server listening on {args.host}:{server.port}", flush=True)
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        fri_was_open = server.fri.status().state not in ("none", "error", "closed")
        server.stop()
        print(f"served {server.received_trials} trials ({server.received_invalid} invalid "
              f"parameter sets refused)", file=sys.stderr, flush=True)
        if fri_was_open:
            print("FRI session closed", file=sys.stderr, flush=True)
    return 0
