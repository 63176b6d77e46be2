"""What every pegimp node shares: topic names, QoS profiles, validated parameters, ``main``."""

from __future__ import annotations

import contextlib
import difflib
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import rclpy
import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
)
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

from pegimp_ros.campaign.cell import FATAL_LINE_PREFIX
from pegimp_ros.campaign.supervisor import ExitCode
from pegimp_ros.core.errors import PegimpError

# Relative names: a node started in namespace /cell1 uses /cell1/pegimp/...
TRIAL_COMMAND_TOPIC: Final = "pegimp/trial_command"
TRIAL_RESULT_TOPIC: Final = "pegimp/trial_result"
WRENCH_TOPIC: Final = "pegimp/wrench"
CAMPAIGN_STATUS_TOPIC: Final = "pegimp/campaign_status"
PREDICT_SERVICE: Final = "pegimp/predict_success"
SUGGEST_SERVICE: Final = "pegimp/suggest_impedance"
DIAGNOSTICS_TOPIC: Final = "/diagnostics"
#: The recorder echoes each TrialResult here once it is on disk (ids only; header.frame_id is
#: the result's topic), so that a recorded campaign counts a trial only once it is in the bag
#: (:data:`CONFIRMATION_QOS`).
RECORDED_RESULTS_TOPIC: Final = "/recorder/recorded_results"
#: The recorder's RecorderStatus (what its bag has on disk), latched: after every flush and
#: when the bag opens or closes; relative to the recorder's namespace.
RECORDER_STATUS_TOPIC: Final = "recorder/status"
#: The Fast DDS profile of pegimp's nodes (:func:`use_dds_profile`): a reliable writer sends a
#: heartbeat every 0.1 s while a sample is unacknowledged instead of every 3 s, so that a
#: sample a reader missed is sent again within that; UDPv4 only (where the discovery range
#: lets the profile set transports), so that a process that stalled with a full shared-memory
#: queue is not given up by its senders.
DDS_PROFILE: Final = Path(__file__).with_name("fastdds_profile.xml")
#: Environment variables naming a Fast DDS profile file (Jazzy's Fast DDS reads the second).
DDS_PROFILE_ENV: Final = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")

#: Commands and results: every one must arrive. KEEP_ALL on both ends: a KEEP_LAST writer or
#: reader drops its oldest samples in a burst although a reader has not got them yet (a
#: reliable writer resends only what it still holds), e.g. while the recorder is busy.
RELIABLE_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
#: The recorder's confirmations (``RECORDED_RESULTS_TOPIC``), both ends: as
#: :data:`RELIABLE_QOS`, and transient-local, so that a scheduler whose subscription matched
#: the recorder late still gets every confirmation published before.
CONFIRMATION_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


def result_qos(history: int) -> QoSProfile:
    """Results of a bridge: :data:`RELIABLE_QOS`, or with ``history`` > 0 transient-local
    keeping the last ``history`` results, so that a subscriber cut off by the network (or
    started again) still gets a result published meanwhile."""
    if history <= 0:
        return RELIABLE_QOS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=history,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def acknowledged(publishers: Iterable[Publisher]) -> bool:
    """Whether every matched reader has acknowledged all that ``publishers`` sent (no wait)."""
    return all(publisher.wait_for_all_acked(Duration(seconds=0)) for publisher in publishers)


def wait_delivered(publishers: Sequence[Publisher], timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` until every matched reader has acknowledged all that
    ``publishers`` sent (a sample a reader missed is sent again after the writer's next
    heartbeat: :data:`DDS_PROFILE`); True when they have."""
    deadline = time.monotonic() + timeout_s
    for publisher in publishers:
        remaining = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(seconds=remaining)):
            return False
    return True


#: Nodes that only watch (the live view, foxglove_bridge): never counted as a topic's listener,
#: so that the campaign neither waits for them nor takes one for the recorder.
VIEWER_NODES: Final = frozenset({"live_view", "foxglove_bridge"})


def listeners(node: Node, topic: str, matched: int | None = None) -> int:
    """Subscribers of ``topic`` (absolute) that are no viewer (:data:`VIEWER_NODES`).

    ``matched`` is a publisher's count of matched subscriptions (else the graph's count of
    subscribers is taken), less the viewers' subscriptions in the graph. 0 while the graph has
    not seen every matched subscription (it cannot tell which are viewers) and, when a viewer
    is there, while not every subscription in the graph is matched: a live viewer then sees
    the first message too (one that has died has left the graph and is not waited for).
    """
    infos = node.get_subscriptions_info_by_topic(topic)
    viewers = sum(1 for info in infos if info.node_name in VIEWER_NODES)
    if matched is None:
        return len(infos) - viewers
    if len(infos) < matched or (viewers and len(infos) > matched):
        return 0
    return matched - viewers


#: Wrench stream: latest data matters more than every sample.
SENSOR_QOS: Final = qos_profile_sensor_data
#: Latched state (campaign status): late joiners get the last value.
LATCHED_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


class NodeParameterError(PegimpError, ValueError):
    """A node parameter value that the node cannot run with."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared node parameter: default, description, optional range or choices."""

    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(
            name=self.name, read_only=self.read_only,
            description=self.description + (f" (one of: {', '.join(self.choices)})"
                                            if self.choices else ""))
        if self.min_value is not None and self.max_value is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(self.min_value), to_value=int(self.max_value), step=0)]
            elif isinstance(self.default, float):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.min_value), to_value=float(self.max_value), step=0.0)]
        return descriptor


def declare_parameters(node: Node, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and return their values; rclpy enforces ranges.

    :raises NodeParameterError: a value outside its choices or range.
    """
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            # An empty list says nothing about its element type: declare it as string array.
            default = (Parameter.Type.STRING_ARRAY
                       if isinstance(spec.default, list) and not spec.default else spec.default)
            parameter = node.declare_parameter(spec.name, default, spec.descriptor())
        except (rclpy.exceptions.InvalidParameterValueException,
                rclpy.exceptions.InvalidParameterTypeException) as error:
            raise NodeParameterError(f"parameter {spec.name}: {error}") from error
        value = parameter.value
        if value is None and isinstance(spec.default, list):
            value = []
        if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
            value = list(value)
        if spec.choices and value not in spec.choices:
            raise NodeParameterError(
                f"parameter {spec.name} = {value!r} is not one of {', '.join(spec.choices)}")
        values[spec.name] = value
    refuse_unknown_overrides(node)
    return values


def parameter_overrides(node: Node) -> list[str]:
    """The names of the parameter overrides that apply to ``node``, as rcl matched them.

    ``-p NAME:=VALUE`` and the ``--params-file`` sections of the node's name (its full name,
    ``/**`` and the other wildcards), plus the ``parameter_overrides`` given to the node.
    rclpy (Jazzy) keeps them in ``Node._parameter_overrides`` and has no public accessor for
    them (rclcpp's is ``get_parameter_overrides()``).
    """
    return sorted(getattr(node, "_parameter_overrides", {}))


def refuse_unknown_overrides(node: Node) -> None:
    """Refuse overrides of parameters that ``node`` has not declared (a typo would otherwise
    be ignored silently and the node start on its defaults).

    Declared means by the node's parameter table or by rclpy itself (``use_sim_time``,
    ``start_type_description_service``).

    :raises NodeParameterError: naming each unknown parameter and the nearest declared one.
    """
    known = sorted(node.get_parameters_by_prefix(""))
    unknown = [name for name in parameter_overrides(node) if not node.has_parameter(name)]
    if not unknown:
        return

    def described(name: str) -> str:
        nearest = difflib.get_close_matches(name, known, n=1)
        return f"{name!r}" + (f" (did you mean {nearest[0]!r}?)" if nearest else "")

    hint = ("" if all(difflib.get_close_matches(n, known, n=1) for n in unknown)
            else f" (known: {', '.join(known)})")
    raise NodeParameterError(
        f"{node.get_name()}: unknown parameter{'s' if len(unknown) > 1 else ''} "
        f"{', '.join(described(n) for n in unknown)}{hint}")


HELP_FLAGS: Final = ("-h", "--help")


def help_requested(args: Sequence[str] | None) -> bool:
    """Whether ``args`` (``[executable, *args]``) ask for help before any ``--ros-args``.

    ``--help`` after ``--ros-args`` belongs to ROS (its own argument parser answers it).
    """
    words = list(args[1:]) if args is not None else sys.argv[1:]
    if "--ros-args" in words:
        words = words[:words.index("--ros-args")]
    return any(word in HELP_FLAGS for word in words)


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(item) for item in value) + "]"
    return str(value)


def format_parameters(executable: str, summary: str, specs: Sequence[ParameterSpec]) -> str:
    """The ``--help`` text of a node: usage, what it does, and every declared parameter."""
    lines = [f"usage: {executable} [--ros-args -p NAME:=VALUE ...]", "", summary, "",
             "parameters (set with --ros-args -p NAME:=VALUE"
             + ("; all read-only once started):" if all(s.read_only for s in specs) else "):")]
    for spec in specs:
        details = [f"default {_format_value(spec.default)}"]
        if spec.choices:
            details.append("one of: " + ", ".join(spec.choices))
        if spec.min_value is not None and spec.max_value is not None:
            details.append(f"range {_format_value(spec.min_value)} .. "
                           f"{_format_value(spec.max_value)}")
        if not spec.read_only and not all(s.read_only for s in specs):
            details.append("settable while running")
        lines.append(f"  {spec.name}  ({type(spec.default).__name__}; {'; '.join(details)})")
        lines.append(f"      {spec.description}")
    return "\n".join(lines) + "\n"


#: Environment variable naming the process whose death ends the node (set by ``pegimp campaign``).
PARENT_PID_ENV: Final = "PEGIMP_PARENT_PID"
_PARENT_POLL_S: Final = 0.25
_DRAIN_QUIET_S: Final = 0.25


def watch_parent(parent_pid: int | None = None) -> threading.Thread | None:
    """SIGTERM this process when ``parent_pid`` (default ``$PEGIMP_PARENT_PID``) is gone.

    A second line behind the kernel's parent-death signal: it also covers a parent that
    started the node from a thread that has since ended. Returns the watching thread, if any.
    """
    if parent_pid is None:
        text = os.environ.get(PARENT_PID_ENV, "")
        if not text.isdigit():
            return None
        parent_pid = int(text)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(_PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread


def _drain(spinner: Executor, node: Node, limit_s: float) -> None:
    """Spin until ``node.drained()`` is True, or else ``node.drain_progress()`` stops changing
    for a moment; at most ``limit_s``."""
    if limit_s <= 0.0:
        return
    drained = getattr(node, "drained", None)
    progress = getattr(node, "drain_progress", None)
    end = time.monotonic() + limit_s
    last, quiet_since = None, time.monotonic()
    while time.monotonic() < end:
        if drained is not None and drained():
            return
        spinner.spin_once(timeout_sec=0.02)
        if progress is None:
            continue
        value = progress()
        if value != last:
            last, quiet_since = value, time.monotonic()
        elif time.monotonic() - quiet_since > _DRAIN_QUIET_S:
            return


def _spin(spinner: Executor, node: Node, until: Callable[[], bool] | None, linger_s: float,
          drain_s: float) -> None:
    """Spin until ``until()`` (then ``linger_s`` more) or a stop signal (then drain)."""
    try:
        # Short waits, never an unbounded spin(): a signal is handled only when the main
        # thread is back in Python, and a node without timers would never be.
        while until is None or not until():
            spinner.spin_once(timeout_sec=0.1)
        if until is not None:
            end = time.monotonic() + linger_s
            while time.monotonic() < end:
                spinner.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        _drain(spinner, node, drain_s)
        raise


class _Interrupts:
    """Whether a stop signal must wait (:func:`interrupts_deferred`), and whether one came."""

    depth = 0
    pending = False


def _raise_interrupt(_signum: int, _frame: object) -> None:
    if _Interrupts.depth:
        _Interrupts.pending = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold a stop signal (SIGINT, SIGTERM) of :func:`run_node` back until the block is done.

    For work that must not stop half-way: a record half written into a bag chunk corrupts
    every record after it, a ledger row half written is dropped (and its trial runs again).
    The signal raises KeyboardInterrupt when the outermost such block ends.
    """
    _Interrupts.depth += 1
    try:
        yield
    finally:
        _Interrupts.depth -= 1
        if _Interrupts.depth == 0 and _Interrupts.pending:
            _Interrupts.pending = False
            raise KeyboardInterrupt


def _install_stop_signals() -> dict[int, Any]:
    """SIGINT and SIGTERM raise KeyboardInterrupt; returns the handlers they had.

    SIGINT explicitly too: a process started from a background job (nohup, ``cmd &`` in a
    script, some CI runners) inherits SIGINT ignored, and Python then installs no handler, so
    the node would never stop on SIGINT (seen: a recorder still recording 120 s after it).
    """
    previous: dict[int, Any] = {signum: signal.getsignal(signum)
                                for signum in (signal.SIGINT, signal.SIGTERM)}
    for signum in previous:
        signal.signal(signum, _raise_interrupt)
    return previous


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among the ROS arguments (``--ros-args`` ... ``--``)."""
    words, files, ros = list(args), [], False
    for index, word in enumerate(words):
        if word == "--ros-args":
            ros = True
        elif word == "--":
            ros = False
        elif ros and word == "--params-file" and index + 1 < len(words):
            files.append(words[index + 1])
    return files


def check_params_file(path: str) -> None:
    """Refuse a params file that cannot be read or is not YAML, naming the file and why.

    :raises NodeParameterError: in one line.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise NodeParameterError(f"params file {path}: {error.strerror or error}") from error
    except UnicodeDecodeError as error:
        raise NodeParameterError(f"params file {path}: not UTF-8 text ({error})") from error
    try:
        yaml.safe_load(text)
    except yaml.YAMLError as error:
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise NodeParameterError(f"params file {path}: not valid YAML: {problem}{where}") \
            from error


_RCL_PARAMS_FILE: Final = re.compile(r"Couldn't parse params file: '--params-file (.*)'\. "
                                     r"Error: (.*)")


def _rcl_reason(error: Exception) -> str:
    """rcl's reason for refusing the ROS arguments, without its source locations."""
    text = str(error).removeprefix("failed to initialize rcl: ")
    text = re.sub(r", at /\S+:\d+", "", text).strip()
    match = _RCL_PARAMS_FILE.match(text)
    if match:
        return f"params file {match.group(1)}: {match.group(2)}"
    return f"bad ROS arguments: {text}"


def init_ros(args: Sequence[str] | None) -> None:
    """``rclpy.init`` with the node's arguments; refused arguments are one line.

    Each ``--params-file`` is checked first (readable, YAML); what rcl still refuses (a file
    that is not in the ``ros__parameters`` layout, a bad ``-p`` rule) it also logs to stderr,
    so stderr is held while it parses and that log line dropped when it refuses.

    :raises NodeParameterError: naming the file (or argument) and why.
    """
    words = list(args) if args is not None else list(sys.argv)
    for path in params_files(words):
        check_params_file(path)
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            # rclpy's own SIGINT handler would shut the context down before the node can report
            # what it was doing (an aborted trial); KeyboardInterrupt lets destroy_node() publish.
            rclpy.init(args=words, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError as error:
            raise NodeParameterError(_rcl_reason(error)) from error
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        logged = held.read()
    if logged:
        os.write(2, logged)


def use_dds_profile(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point Fast DDS at :data:`DDS_PROFILE` (call before ``rclpy.init``); True when done.

    Left alone when another RMW is chosen (``RMW_IMPLEMENTATION``) or a profile file is named
    already: a user's own profile wins.
    """
    rmw = environ.get("RMW_IMPLEMENTATION", "")
    if (rmw and not rmw.startswith("rmw_fastrtps")) or not DDS_PROFILE.is_file() \
            or any(environ.get(name) for name in DDS_PROFILE_ENV):
        return False
    for name in DDS_PROFILE_ENV:
        environ[name] = str(DDS_PROFILE)
    return True


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             make_executor: Callable[[], Executor] | None = None,
             until: Callable[[], bool] | None = None, linger_s: float = 0.5,
             fatal_errors: tuple[type[Exception], ...] = (), drain_s: float = 0.0,
             exit_code: Callable[[], int] | None = None,
             parameters: Sequence[ParameterSpec] = (), summary: str = "",
             refusals: tuple[type[Exception], ...] = ()) -> int:
    """Run a node with the Jazzy ``main`` shape; SIGINT and SIGTERM finish it cleanly.

    With ``until``, spinning ends once it returns True (after ``linger_s`` more, so that last
    messages reach their subscribers). With ``drain_s``, a stop signal is followed by up to
    that much more spinning, so that messages already delivered are handled (a recorder
    writes them); a node with a ``drained()`` method stops draining once it returns True (the
    first call tells it that it stops), one with a ``drain_progress()`` counter once it is
    still.
    A :class:`NodeParameterError` or one of ``fatal_errors`` (at start-up or while spinning) is
    printed as one line and gives exit code 2; one of ``refusals`` (a configuration the robot
    refused for good) is printed as one line, the last of the node's output, and gives
    :attr:`ExitCode.CONFIGURATION`, which the campaign's supervisor does not restart; a clean
    stop gives 0.
    ``destroy_node()`` runs in every case, while the context is still valid. ``exit_code()``
    gives the code of a clean stop (default 0). When started by ``pegimp campaign``, the node
    ends when that process dies (:func:`watch_parent`) and exits without interpreter teardown
    (:func:`exit_now_if_child`). With ``-h``/``--help`` before any ``--ros-args``, it prints
    ``summary`` and ``parameters`` and returns 0 without starting ROS or the node.
    """
    early = _help_or_start_ros(args, summary, parameters)
    if early is not None:
        return early
    made: list[Node] = []
    previous = _install_stop_signals()
    watch_parent()
    fatal: tuple[type[Exception], ...] = (NodeParameterError, *fatal_errors)
    code: int | None = None
    refused: Exception | None = None
    try:
        _make_and_spin(make_node, make_executor, until, linger_s, drain_s, made)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except refusals as error:
        refused, code = error, ExitCode.CONFIGURATION
    except fatal as error:
        print(f"{FATAL_LINE_PREFIX}{error}", file=sys.stderr)
        code = 2
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for node in made:
            node.destroy_node()
        rclpy.try_shutdown()
    if refused is not None:
        print(f"{FATAL_LINE_PREFIX}{refused}", file=sys.stderr)
    if code is None:
        code = exit_code() if exit_code is not None else 0
    return exit_now_if_child(code)


def _help_or_start_ros(args: Sequence[str] | None, summary: str,
                       parameters: Sequence[ParameterSpec]) -> int | None:
    """The exit code when the node does not start (``--help``, refused ROS arguments); else
    None, with ROS initialised (Fast DDS pointed at :data:`DDS_PROFILE` first)."""
    if help_requested(args):
        executable = os.path.basename((list(args) if args is not None else sys.argv)[0] or "node")
        sys.stdout.write(format_parameters(executable, summary, parameters))
        return 0
    use_dds_profile()
    try:
        init_ros(args)
    except NodeParameterError as error:
        print(f"{FATAL_LINE_PREFIX}{error}", file=sys.stderr)
        return exit_now_if_child(2)
    return None


def _make_and_spin(make_node: Callable[[], Node], make_executor: Callable[[], Executor] | None,
                   until: Callable[[], bool] | None, linger_s: float, drain_s: float,
                   made: list[Node]) -> None:
    """Make the node (appended to ``made``, for destroying it) and spin it until it ends."""
    node = make_node()
    made.append(node)
    spinner = make_executor() if make_executor is not None else SingleThreadedExecutor()
    spinner.add_node(node)
    try:
        _spin(spinner, node, until, linger_s, drain_s)
    finally:
        spinner.shutdown(timeout_sec=1.0)


def exit_now_if_child(code: int) -> int:
    """End a node process started by ``pegimp campaign`` at once, skipping interpreter teardown.

    Everything is closed by then (bag, results, sockets); unloading large libraries (torch)
    at exit can take seconds on a loaded machine, and the campaign expects nodes to end within
    2 s of SIGINT. Elsewhere (``ros2 run``, tests) it just returns ``code``.
    """
    if os.environ.get(PARENT_PID_ENV, "").isdigit():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
