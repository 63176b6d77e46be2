"""``pegimp bag info|recover|play|import-paper``: tools for rosbag2-compatible MCAP bags."""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from pegimp_ros.cli.main import CommandError, plural

if TYPE_CHECKING:
    from pegimp_ros.bag.check import FileCheck
    from pegimp_ros.bag.reader import BagReader


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bag", help="inspect, recover, play and create bags (rosbag2-compatible MCAP)",
        description="Tools for the project's bags: rosbag2 (Jazzy) MCAP directories.")
    commands = parser.add_subparsers(dest="bag_command", metavar="BAG_COMMAND", required=True)

    info = commands.add_parser(
        "info", help="summarise a bag (the stand-in for ros2 bag info)",
        description="Summarise a bag and check every chunk (CRC, index); a damaged chunk is "
                    "named and the command ends with exit code 2.")
    info.add_argument("bag", type=Path, help="bag directory or .mcap file")
    info.set_defaults(handler=_info)

    recover = commands.add_parser(
        "recover", help="rebuild a bag whose recording was killed or whose file is damaged",
        description="Keep every complete message of unfinished MCAP files and every sound "
                    "chunk of damaged ones (a chunk whose CRC or index check fails is left "
                    "out and reported), write indexed files and metadata.yaml; the "
                    "originals stay as <file>.mcap.orig.")
    recover.add_argument("bag", type=Path, help="bag directory (the folder holding the .mcap "
                                                "files)")
    recover.set_defaults(handler=_recover)

    play = commands.add_parser(
        "play", help="republish a bag with its original timing (the stand-in for ros2 bag play)")
    play.add_argument("bag", type=Path, help="bag directory or .mcap file")
    play.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC",
                      help="play only these topics (default: every topic)")
    play.add_argument("--loop", action="store_true",
                      help="play again and again until Ctrl-C (default: once)")
    play.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                      help="before playing, wait up to S seconds until every topic has a "
                           "subscriber (default: do not wait)")
    play.add_argument("--delay", type=float, default=0.0, metavar="S",
                      help="wait S seconds after creating the publishers, for discovery "
                           "(default 0)")
    play.set_defaults(handler=_play)

    imp = commands.add_parser(
        "import-paper", help="convert the authors' parameters_<peg>.txt files into a bag")
    imp.add_argument("txt_dir", type=Path, help="folder with parameters_<peg>.txt")
    imp.add_argument("out", type=Path, help="bag directory to create (must not exist)")
    imp.set_defaults(handler=_import_paper)


def _time(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _open(path: Path) -> BagReader:
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.reader import BagReader

    try:
        return BagReader(path)
    except BagError as error:
        raise CommandError(str(error)) from error


def _info(args: argparse.Namespace) -> int:
    from pegimp_ros.bag.reader import has_metadata

    with _open(args.bag) as reader:
        start, end = reader.time_range()
        count = reader.message_count
        size = sum(f.stat().st_size for f in reader.files)
        directory = args.bag if args.bag.is_dir() else args.bag.parent
        metadata = ("yes" if has_metadata(directory) else
                    f"no (ros2 bag needs it; `pegimp bag recover {directory}` writes it)")
        lines = [
            f"Bag:               {args.bag}",
            f"Files:             {', '.join(f.name for f in reader.files)}",
            f"metadata.yaml:     {metadata}",
            f"Size:              {size / 1024:.1f} KiB",
            "Storage id:        mcap",
            f"Duration:          {(end - start) / 1e9 if count else 0:.3f} s",
            f"Start:             {_time(start) if count else '-'}",
            f"End:               {_time(end) if count else '-'}",
            f"Messages:          {count}",
            f"Topics:            {len(reader.topics)}",
        ]
        for topic in sorted(reader.topics.values(), key=lambda t: t.name):
            qos = ", ".join(f"{q.reliability}/{q.durability}" for q in topic.qos_profiles) or "-"
            messages = plural(topic.message_count, "message")
            lines.append(f"  {topic.name} | {topic.type} | {messages} | "
                         f"cdr | offered QoS: {qos}")
        damaged = reader.check()
        lines += _damage_lines(damaged) if damaged else _fri_lines(reader)
    print("\n".join(lines))
    if damaged:
        error = reader.damage_error()
        raise CommandError(str(error))
    return 0


def _damage_lines(damaged: list[FileCheck]) -> list[str]:
    """Each damaged chunk (or summary) of the bag, one line each."""
    chunks = sum(len(check.damaged) for check in damaged)
    lines = [f"Damaged:           {plural(chunks, 'chunk')}"
             + (f", {plural(len(damaged), 'file')} with a damaged summary"
                if any(c.summary_damage for c in damaged) else "")]
    for check in damaged:
        if check.summary_damage:
            lines.append(f"  {check.describe()}")
        lines += [f"  {chunk.describe()}" for chunk in check.damaged]
    return lines


#: Topic name endings of the FRI monitor's streams (any namespace).
_FRI_SUFFIXES = ("/pegimp/joint_states", "/pegimp/fri/external_torque", "/pegimp/fri/wrench",
                 "/pegimp/fri/state")


def _fri_lines(reader: BagReader) -> list[str]:
    """Count, mean rate and largest gap of each FRI stream (read from the messages)."""
    names = sorted(n for n in reader.topics if n.endswith(_FRI_SUFFIXES))
    if not names:
        return []
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    gap: dict[str, int] = {}
    count: dict[str, int] = {}
    for message in reader.messages(names):
        topic, at = message.topic, message.log_time_ns
        if topic in last:
            gap[topic] = max(gap.get(topic, 0), at - last[topic])
        first.setdefault(topic, at)
        last[topic] = at
        count[topic] = count.get(topic, 0) + 1
    lines = ["FRI streams:"]
    for name in names:
        n = count.get(name, 0)
        span = (last.get(name, 0) - first.get(name, 0)) / 1e9
        rate = f"{(n - 1) / span:.1f} Hz" if n > 1 and span > 0 else "-"
        lines.append(f"  {name} | {plural(n, 'message')} | {rate} over {span:.1f} s | "
                     f"largest gap {gap.get(name, 0) / 1e6:.1f} ms")
    return lines


def _recover(args: argparse.Namespace) -> int:
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.recover import recover_bag

    if args.bag.is_file():
        raise CommandError(f"{args.bag} is a file; recovery works on the bag directory that "
                           f"holds it: `pegimp bag recover {args.bag.parent}`")
    try:
        report = recover_bag(args.bag)
    except BagError as error:
        raise CommandError(str(error)) from error
    for item in report.files:
        if item.was_complete:
            print(f"{item.path.name}: complete, {plural(item.messages, 'message')} "
                  "(kept as it is)")
            continue
        loss = item.describe_loss()
        print(f"{item.path.name}: rebuilt with {plural(item.messages, 'message')}"
              f"{'; ' + loss if loss else ''} "
              f"(original kept as {item.backup.name if item.backup else '-'})")
        for chunk in item.lost:
            print(f"  left out: {chunk.describe()}")
        if item.stopped_by:
            print(f"  stopped reading {item.stopped_by}")
    print(f"{args.bag}: {plural(report.messages, 'message')}, metadata.yaml written")
    return 0


def _import_paper(args: argparse.Namespace) -> int:
    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.import_paper import import_paper

    try:
        out = import_paper(args.txt_dir, args.out)
    except BagError as error:
        raise CommandError(str(error)) from error
    print(f"wrote {out}")
    return 0


def _play(args: argparse.Namespace) -> int:
    if args.rate <= 0:
        raise CommandError(f"--rate must be positive, got {args.rate}")
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from pegimp_ros.bag.errors import BagError, DefinitionNotFoundError
    from pegimp_ros.nodes.topics import message_class, play_qos

    reader = _open(args.bag)
    with reader:
        damage = reader.damage_error()
        if damage is not None:
            raise CommandError(str(damage))
        names = list(reader.topics) if not args.topics else args.topics
        unknown = [t for t in names if t not in reader.topics]
        if unknown:
            raise CommandError(f"topics not in the bag: {', '.join(unknown)}; it has "
                               f"{', '.join(sorted(reader.topics)) or 'none'}")
        rclpy.init(args=None)
        node = None
        try:
            node = rclpy.create_node("pegimp_bag_player")
            publishers = {}
            for name in names:
                topic = reader.topics[name]
                try:
                    msg_type = message_class(topic.type)
                except DefinitionNotFoundError as error:
                    print(f"pegimp bag play: skipping {name}: {error}", file=sys.stderr)
                    continue
                publishers[name] = node.create_publisher(msg_type, name,
                                                         play_qos(topic.qos_profiles))
            if not publishers:
                raise CommandError("no topic of the bag can be played (types not installed)")
            _wait_for_subscribers(publishers, args.wait_for_subscribers)
            if args.delay > 0:
                time.sleep(args.delay)
            played = 0
            while True:
                played += _play_once(reader, publishers, args.rate)
                if not args.loop:
                    break
            _wait_for_delivery(publishers, _DELIVERY_TIMEOUT_S)
            print(f"played {plural(played, 'message')} on {plural(len(publishers), 'topic')}")
        except BagError as error:
            raise CommandError(str(error)) from error
        except ExternalShutdownException:
            return 130
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


#: Settling time after every topic has a subscriber, before the first sample goes out.
_MATCH_SETTLE_S = 0.25


#: How long play waits, at the end, for reliable subscribers to acknowledge the last samples.
_DELIVERY_TIMEOUT_S = 5.0


def _wait_for_delivery(publishers: dict, timeout_s: float) -> None:
    """Keep the publishers until subscribers acknowledged everything (reliable topics only)."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for name, publisher in publishers.items():
        remaining = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
            print(f"pegimp bag play: {name}: not every message was acknowledged within "
                  f"{timeout_s:g} s", file=sys.stderr)


def _wait_for_subscribers(publishers: dict, timeout_s: float) -> None:
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in publishers.values()):
            # DDS matches the two ends separately: the publisher may see the subscriber before
            # the subscriber accepts samples from it, and a sample sent in between is dropped.
            time.sleep(_MATCH_SETTLE_S)
            return
        time.sleep(0.02)
    missing = [name for name, p in publishers.items() if p.get_subscription_count() == 0]
    print(f"pegimp bag play: no subscriber after {timeout_s:g} s on {', '.join(missing)}; "
          "playing anyway", file=sys.stderr)


def _play_once(reader: BagReader, publishers: dict, rate: float) -> int:
    first_log: int | None = None
    start = time.monotonic()
    count = 0
    for message in reader.messages(topics=list(publishers)):
        if first_log is None:
            first_log = message.log_time_ns
        due = start + (message.log_time_ns - first_log) / 1e9 / rate
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publishers[message.topic].publish(message.data)  # raw CDR bytes, no re-encoding
        count += 1
    return count
