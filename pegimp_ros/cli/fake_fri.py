"""``pegimp fake-fri``: a fake KUKA FRI controller sending monitoring messages on loopback."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from typing import TYPE_CHECKING

from pegimp_ros.cli._arguments import non_negative_float, probability
from pegimp_ros.cli.main import CommandError
from pegimp_ros.core.processes import StopFlag

if TYPE_CHECKING:
    from pegimp_ros.cli.fri_follow import TrialListener
    from pegimp_ros.robot.fri.fake_robot import FakeFriRobot


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fake-fri", help="run a fake KUKA FRI controller (monitoring messages) for testing",
        description="Send FRI monitoring messages from a trial-shaped joint trajectory to an FRI "
                    "client (UDP, the client listens, default 127.0.0.1:30200), grade the "
                    "connection quality from the client's replies and walk the session states "
                    "(docs/fri.md). Prints one JSON summary line at the end; stop with Ctrl-C "
                    "or --duration-s.")
    parser.add_argument("--client-host", default="127.0.0.1",
                        help="FRI client address (default loopback)")
    parser.add_argument("--client-port", type=int, default=30200,
                        help="FRI client port (default 30200)")
    parser.add_argument("--bind-host", default="127.0.0.1",
                        help="address the fake controller sends from (default loopback)")
    parser.add_argument("--bind-port", type=int, default=0,
                        help="port the fake controller sends from (default: any)")
    parser.add_argument("--fri-version", choices=("1.x", "2.5", "2.7"), default="1.x",
                        help="message layout and framing (default 1.x)")
    parser.add_argument("--send-period-ms", type=int, choices=(1, 2, 5, 10), default=5,
                        help="send period (default 5)")
    parser.add_argument("--receive-multiplier", type=int, default=1,
                        help="client answers every N-th message (default 1)")
    parser.add_argument("--duration-s", type=non_negative_float, default=0.0,
                        help="stop after this long (default 0: until Ctrl-C)")
    parser.add_argument("--command-after-s", type=non_negative_float,
                        help="enter COMMANDING_WAIT this long after the start, as if an FRI "
                             "overlay motion started (tests a client's refusal to command)")
    parser.add_argument("--status-interval-s", type=non_negative_float, default=0.0,
                        help="print state and quality every this many seconds (default off)")
    _add_wait_options(parser)
    follow = parser.add_argument_group("following a campaign's simulated trials")
    follow.add_argument("--follow-namespace", default=None, metavar="NS",
                        help="move with the sim trials of the cell in namespace NS ('/' for "
                             "a single cell): each TrialCommand is rebuilt with --sim-seed and "
                             "played at --time-scale (docs/fri.md); default: a fixed 12 s "
                             "trial shape")
    follow.add_argument("--sim-seed", type=int, default=0,
                        help="the campaign's sim seed (default 0)")
    follow.add_argument("--time-scale", type=non_negative_float, default=0.0,
                        help="the sim's time scale (default 0: as fast as possible)")
    follow.add_argument("--sim-wrench-rate-hz", type=non_negative_float, default=0.0,
                        help="the sim's wrench rate (default 0: 100 Hz)")
    faults = parser.add_argument_group("fault injection (per message sent)")
    faults.add_argument("--loss", type=probability, default=0.0, help="drop probability")
    faults.add_argument("--delay-ms", type=non_negative_float, default=0.0,
                        help="delay of a delayed message")
    faults.add_argument("--delay-probability", type=probability, default=0.0,
                        help="probability that a message is delayed by --delay-ms")
    faults.add_argument("--reorder", type=probability, default=0.0,
                        help="probability that a message is swapped with the next")
    faults.add_argument("--wrong-version", type=probability, default=0.0,
                        help="probability that a message is sent in the other framing")
    faults.add_argument("--garbage", type=probability, default=0.0,
                        help="probability of an extra datagram of random bytes")
    faults.add_argument("--seed", type=int, default=0, help="fault random seed")
    parser.set_defaults(handler=_run)


def _add_wait_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--wait-stream-subscribers", type=int, default=0, metavar="N",
                        help="send nothing until the fri_monitor at --client-host:--client-port "
                             "reports N matched subscriptions on each stream (its /diagnostics; "
                             "a campaign passes 1: the recorder); default 0: send at once")
    parser.add_argument("--wait-timeout-s", type=non_negative_float, default=60.0,
                        help="give up waiting for the subscribers after this long and send "
                             "anyway, with a warning (default 60)")


def _make_robot(args: argparse.Namespace) -> FakeFriRobot:
    """The fake controller the options describe (not started)."""
    from pegimp_ros.robot.fri.codec import FriVersion
    from pegimp_ros.robot.fri.fake_robot import FakeFriRobot, Faults

    if not 1 <= args.client_port <= 65535:
        raise CommandError(f"--client-port {args.client_port} is not a UDP port")
    if args.receive_multiplier < 1:
        raise CommandError("--receive-multiplier must be at least 1")
    faults = Faults(loss=args.loss, delay_ms=args.delay_ms,
                    delay_probability=args.delay_probability, reorder=args.reorder,
                    wrong_version=args.wrong_version, garbage=args.garbage, seed=args.seed)
    trajectory = None
    if args.follow_namespace is not None:
        from pegimp_ros.robot.fri.follow import SimTrialFollower

        trajectory = SimTrialFollower(seed=args.sim_seed, time_scale=args.time_scale,
                                      wrench_rate_hz=args.sim_wrench_rate_hz)
    try:
        return FakeFriRobot(trajectory=trajectory, client=(args.client_host, args.client_port),
                            send_period_ms=args.send_period_ms,
                            version=FriVersion(args.fri_version),
                            receive_multiplier=args.receive_multiplier, faults=faults,
                            command_after_s=args.command_after_s,
                            bind=(args.bind_host, args.bind_port))
    except (OSError, ValueError) as error:
        raise CommandError(f"cannot start: {error}") from error


def _run(args: argparse.Namespace) -> int:
    from pegimp_ros.robot.fri.follow import SimTrialFollower

    robot = _make_robot(args)
    trajectory = robot.trajectory if isinstance(robot.trajectory, SimTrialFollower) else None
    done = StopFlag()
    previous = signal.signal(signal.SIGTERM, lambda *_: done.set())
    # Also when started with SIGINT ignored (a background job): a campaign stops it with SIGINT.
    previous_int = signal.signal(signal.SIGINT, lambda *_: done.set())
    if args.wait_stream_subscribers > 0:
        _wait_for_subscribers(args, done)
    # The send loop shares the interpreter with the follower's ROS thread: a short GIL switch
    # interval (default 5 ms) keeps its sends and reply reads on time.
    sys.setswitchinterval(0.0005)
    listener = _start_follower(args, robot)
    robot.start()
    host, port = robot.address
    print(f"fake FRI {args.fri_version} controller on {host}:{port} sending every "
          f"{args.send_period_ms} ms to {args.client_host}:{args.client_port}", flush=True)
    end = time.monotonic() + args.duration_s if args.duration_s else float("inf")
    next_status = time.monotonic() + (args.status_interval_s or float("inf"))
    try:
        while not done.is_set() and time.monotonic() < end and _parent_alive():
            done.wait(min(0.1, max(0.0, end - time.monotonic())))
            if time.monotonic() >= next_status:
                print(f"state {robot.state.name} quality {robot.quality.name} "
                      f"sent {robot.stats.sent} replies {robot.stats.replies}", flush=True)
                next_status += args.status_interval_s
    except KeyboardInterrupt:
        pass
    finally:
        robot.stop()
        if listener is not None:
            listener.close()
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
    summary = robot.summary()
    if trajectory is not None:
        summary["trials_followed"] = trajectory.trials
    print(json.dumps(summary), flush=True)
    sys.stdout.flush()
    return 0


def _start_follower(args: argparse.Namespace, robot: FakeFriRobot) -> TrialListener | None:
    """With --follow-namespace: the node that feeds the trajectory the cell's trials."""
    from pegimp_ros.robot.fri.follow import SimTrialFollower

    if not isinstance(robot.trajectory, SimTrialFollower):
        return None
    from pegimp_ros.cli.fri_follow import TrialListener

    return TrialListener(robot.trajectory, args.follow_namespace).start()


def _wait_for_subscribers(args: argparse.Namespace, done: StopFlag) -> None:
    """Hold the first sample until the monitor's streams are matched (see cli/fri_wait.py)."""
    from pegimp_ros.cli.fri_wait import wait_for_stream_subscribers

    address = f"{args.client_host}:{args.client_port}"
    started = time.monotonic()
    matched = wait_for_stream_subscribers(
        address, args.wait_stream_subscribers, args.wait_timeout_s,
        lambda: done.is_set() or not _parent_alive())
    if matched is None:
        print(f"warning: the fri_monitor at {address} reported fewer than "
              f"{args.wait_stream_subscribers} stream subscribers within "
              f"{args.wait_timeout_s:g} s; sending anyway", file=sys.stderr, flush=True)
    else:
        print(f"fri_monitor at {address} has {matched} stream subscriber(s) after "
              f"{time.monotonic() - started:.2f} s; sending", flush=True)


def _parent_alive() -> bool:
    """False once the process named in $PEGIMP_PARENT_PID (a campaign) has gone."""
    parent = os.environ.get("PEGIMP_PARENT_PID", "")
    return not parent.isdigit() or os.getppid() == int(parent)
