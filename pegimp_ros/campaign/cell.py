"""The launch-free cell: the campaign's nodes as child processes, started and stopped cleanly.

Each node runs as ``python -m pegimp_ros.cli.main run <node> --ros-args --params-file F``, the
same way ``ros2 run pegimp_ros <node>`` starts it, with its parameters in
``<campaign>/params/<node>.yaml`` (``ros__parameters`` format) and its log in
``<campaign>/logs/<node>.log``. What happens when a node ends (restarts, the crash-loop rule,
the stop order) is :mod:`pegimp_ros.campaign.supervisor`.

No node outlives the command that started it: each child gets SIGTERM from the kernel when its
parent dies (Linux ``PR_SET_PDEATHSIG``) and, as a second line, watches the parent PID given in
``$PEGIMP_PARENT_PID`` (see :func:`pegimp_ros.nodes.common.run_node`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Final

import yaml

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.processes import die_with_parent

_STOP_TIMEOUT_S: Final = 15.0
#: How long a node may take to end after SIGINT before it counts as not stopping in time.
STOP_GOAL_S: Final = 2.0
#: Environment variable naming the PID whose death ends a node.
PARENT_PID_ENV: Final = "PEGIMP_PARENT_PID"
#: How a node prints the one-line error it ends with (``nodes.common.run_node``).
FATAL_LINE_PREFIX: Final = "[ERROR] "


class CellProcessError(PegimpError, RuntimeError):
    """A node process of the cell failed to start or died."""


@dataclass
class NodeProcess:
    """One node process of the cell."""

    label: str
    node: str
    namespace: str
    parameters: Mapping[str, Any]
    params_file: Path
    log_file: Path
    process: subprocess.Popen[bytes] | None = None
    #: Descriptors the child inherits (the campaign lock for the scheduler) and extra env.
    pass_fds: tuple[int, ...] = ()
    extra_env: Mapping[str, str] = field(default_factory=dict)
    #: Seconds from SIGINT to exit at the last stop (None: not stopped that way).
    stop_seconds: float | None = None
    #: True when the last stop needed SIGKILL.
    killed: bool = False
    #: ``time.monotonic()`` of the last start.
    started_at: float = 0.0
    _log: BinaryIO | None = field(default=None, repr=False)

    def command(self) -> list[str]:
        """The child's command line: the node with its parameter file (written here)."""
        fqn = f"{self.namespace.rstrip('/')}/{self.node}" if self.namespace else f"/{self.node}"
        document = {fqn: {"ros__parameters": dict(self.parameters)}}
        self.params_file.parent.mkdir(parents=True, exist_ok=True)
        self.params_file.write_text(yaml.safe_dump(document, sort_keys=False))
        command = [sys.executable, "-m", "pegimp_ros.cli.main", "run", self.node, "--ros-args",
                   "--params-file", str(self.params_file)]
        if self.namespace:
            command += ["-r", f"__ns:={self.namespace}"]
        return command

    def start(self, env: Mapping[str, str]) -> None:
        """Start the child (:meth:`command`), its output appended to :attr:`log_file`."""
        command = self.command()
        self.log_file.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_file, "ab")  # noqa: SIM115 - closed in wait()/stop()
        parent = os.getpid()
        child_env = {**env, **self.extra_env, PARENT_PID_ENV: str(parent)}
        self.stop_seconds, self.killed = None, False
        self.started_at = time.monotonic()
        self.process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, env=child_env,
                                        start_new_session=True, pass_fds=self.pass_fds,
                                        preexec_fn=lambda: die_with_parent(parent))

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.process is None else self.process.poll()

    def signal(self, signum: int) -> None:
        if self.running and self.process is not None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signum)

    def wait(self, timeout_s: float) -> int | None:
        """Wait for the process to end; returns its exit code, or None on timeout."""
        if self.process is None:
            return None
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        self._close_log()
        return code

    def stop(self, timeout_s: float = _STOP_TIMEOUT_S,
             signalled_at: float | None = None) -> int | None:
        """SIGINT (unless sent at ``signalled_at``), then SIGKILL after ``timeout_s``.

        Records :attr:`stop_seconds` and :attr:`killed`. Safe to call twice.
        """
        if self.process is None:
            return None
        if self.running:
            if signalled_at is None:
                signalled_at = time.monotonic()
                self.signal(signal.SIGINT)
            if self.wait(timeout_s) is None:
                self.killed = True
                self.process.kill()
                self.process.wait(timeout=5.0)
            self.stop_seconds = time.monotonic() - signalled_at
        self._close_log()
        return self.process.returncode

    def fatal_line(self) -> str:
        """The last one-line error the node printed (:data:`FATAL_LINE_PREFIX` removed; a
        ROS log line is not one); empty when there is none."""
        try:
            text = self.log_file.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        for line in reversed(text):
            if line.startswith(FATAL_LINE_PREFIX) and not line.startswith(FATAL_LINE_PREFIX + "["):
                return line[len(FATAL_LINE_PREFIX):].strip()
        return ""

    def log_tail(self, lines: int = 15) -> str:
        try:
            text = self.log_file.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])

    def _close_log(self) -> None:
        log, self._log = self._log, None
        if log is not None:
            log.close()


class LocalCell:
    """Owns the node processes of one campaign run; stops all of them exactly once."""

    def __init__(self, directory: Path, env: Mapping[str, str] | None = None) -> None:
        self.directory = directory
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.processes: list[NodeProcess] = []
        self._stopped = False

    def add(self, label: str, node: str, parameters: Mapping[str, Any],
            namespace: str = "", pass_fds: tuple[int, ...] = (),
            extra_env: Mapping[str, str] | None = None) -> NodeProcess:
        process = NodeProcess(label, node, namespace, parameters,
                              self.directory / "params" / f"{label}.yaml",
                              self.directory / "logs" / f"{label}.log",
                              pass_fds=pass_fds, extra_env=dict(extra_env or {}))
        self.processes.append(process)
        return process

    def start(self, process: NodeProcess) -> None:
        process.start(self.env)

    def restart(self, process: NodeProcess) -> None:
        """Start a process that has ended again, with the same parameters and log file."""
        if process.running:
            raise CellProcessError(f"{process.label} is still running")
        process.stop()
        process.start(self.env)

    def check_alive(self, *processes: NodeProcess) -> None:
        """Raise with the log tail if one of ``processes`` has died."""
        for process in processes:
            code = process.returncode
            if process.process is not None and code is not None:
                raise CellProcessError(
                    f"{process.label} exited with code {code}; its log ({process.log_file}) "
                    f"ends with:\n{process.log_tail()}")

    def stop(self, timeout_s: float = _STOP_TIMEOUT_S,
             last: tuple[NodeProcess, ...] = ()) -> dict[str, int | None]:
        """Stop every process still running (SIGINT to all, then wait); safe to call twice.

        The processes in ``last`` (the recorder) get SIGINT only after the others ended, so
        that they receive everything the others sent.
        """
        if self._stopped:
            return {p.label: p.returncode for p in self.processes}
        self._stopped = True
        codes = {}
        groups = [[p for p in self.processes if p not in last], [p for p in self.processes
                                                                 if p in last]]
        for group in groups:
            signalled = {}
            for process in group:
                if process.running:
                    signalled[process.label] = time.monotonic()
                    process.signal(signal.SIGINT)
            deadline = time.monotonic() + timeout_s
            for process in group:
                codes[process.label] = process.stop(max(0.1, deadline - time.monotonic()),
                                                    signalled.get(process.label))
        return codes

    def stop_times(self) -> dict[str, float]:
        """Seconds each process took to end after SIGINT at the last stop."""
        return {p.label: p.stop_seconds for p in self.processes if p.stop_seconds is not None}

    def slow_stops(self, goal_s: float = STOP_GOAL_S) -> dict[str, float]:
        """Processes that took longer than ``goal_s`` to end at the last stop (or were killed)."""
        return {p.label: (p.stop_seconds or 0.0) for p in self.processes
                if p.killed or (p.stop_seconds is not None and p.stop_seconds > goal_s)}

    def __enter__(self) -> LocalCell:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
