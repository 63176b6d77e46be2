"""Both robot-side servers of the Sunrise channel, started the same way for one test suite.

``java``: the Java ``TrialServer`` with its motion-free ``DryRunExecutor`` in a child JVM (the
classes are compiled against ``sunrise/stubs``). ``fake``: :class:`FakeSunriseServer` driven by
the sim, either in-process or as a ``pegimp fake-sunrise`` child process. A :class:`LineClient`
speaks raw lines to either over a real loopback socket.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pegimp_ros.robot.sunrise import protocol as p

SUNRISE = Path(__file__).resolve().parent.parent / "sunrise"
SOURCES = sorted((SUNRISE / "src").rglob("*.java"))
#: The secret every test server and client uses (conftest exports it as PEGIMP_SUNRISE_SECRET).
TEST_SECRET = "pegimp-test-secret-0123456789"
HAVE_JAVA = shutil.which("javac") is not None and shutil.which("java") is not None
VALID_VALUES = "350.0 350.0 500.0 20.0 35.0 35.0 0.7 0.7"


def compile_java(out: Path) -> Path:
    """Compile ``sunrise/src`` against the stubs into ``out``; returns ``out``."""
    done = subprocess.run(
        ["javac", "--release", "7", "-Xlint:all,-options", "-Werror", "-encoding", "US-ASCII",
         "-d", str(out), "-sourcepath", str(SUNRISE / "stubs"), *map(str, SOURCES)],
        capture_output=True, text=True, timeout=240)
    if done.returncode != 0:
        raise AssertionError(done.stderr)
    return out


@dataclass
class ServerOptions:
    """Knobs both servers share (times in seconds)."""

    duration_s: float = 0.1          # dry-run trial length (java); the sim decides for fake
    time_scale: float = 0.0
    wrench_rate_hz: float = 1.0      # fake: samples per simulated second
    client_timeout_s: float = 5.0
    handshake_timeout_s: float = 10.0
    write_timeout_s: float = 2.0
    secret: str | None = TEST_SECRET
    env: dict[str, str] = field(default_factory=dict)
    #: FRI monitoring session to 127.0.0.1:fri_port (None: FRI not configured). The Java dry
    #: run simulates the session (ready after fri_ready_after_s); the fake runs a fake FRI
    #: controller sending there.
    fri_port: int | None = None
    fri_period_ms: int = 5
    #: Opening the FRI session fails with this message.
    fri_fail: str | None = None
    fri_ready_after_s: float = 0.5
    #: Start halted with this reason, as the robot application is after a motion error.
    halted: str | None = None
    #: Play the operator's resume this long after each halt (None: never).
    resume_after_s: float | None = None


def halt_args(options: ServerOptions) -> list[str]:
    """Command-line options of both server programs for ``options``' halted state."""
    args = ["--halted", options.halted] if options.halted is not None else []
    if options.resume_after_s is not None:
        args += ["--resume-after-s", repr(options.resume_after_s)]
    return args


def fri_args(options: ServerOptions) -> list[str]:
    """Command-line options of both server programs for ``options``' FRI session."""
    if options.fri_port is None:
        return []
    args = ["--fri-client-ip", "127.0.0.1", "--fri-port", str(options.fri_port),
            "--fri-send-period-ms", str(options.fri_period_ms)]
    return args + (["--fri-fail", options.fri_fail] if options.fri_fail else [])


class Server:
    """A running server under test: ``kind``, ``port``, ``stop()``, ``kill()`` (processes)."""

    kind: str
    port: int
    process: subprocess.Popen | None = None

    def stop(self) -> None:
        raise NotImplementedError

    def kill(self) -> None:
        """SIGKILL the server process (only for process servers)."""
        assert self.process is not None, "in-process server cannot be killed"
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=20)


def _drain(process: subprocess.Popen) -> list[str]:
    """Read a child's stdout and stderr in the background (a full pipe would block it)."""
    lines: list[str] = []

    def pump(stream) -> None:  # type: ignore[no-untyped-def]
        for line in stream:
            lines.append(line)

    for stream in (process.stdout, process.stderr):
        threading.Thread(target=pump, args=(stream,), daemon=True).start()
    return lines


def _secret_env(options: ServerOptions) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PEGIMP_SUNRISE_SECRET", "PEGIMP_SUNRISE_SECRET_FILE")}
    if options.secret is not None:
        env["PEGIMP_SUNRISE_SECRET"] = options.secret
    env.update(options.env)
    return env


class JavaServer(Server):
    """``pegimp.sunrise.DryRunExecutor`` in a child JVM on 127.0.0.1, port chosen by the OS."""

    kind = "java"

    def __init__(self, classes: Path, options: ServerOptions, extra: tuple[str, ...] = ()) -> None:
        args = ["java", "-cp", str(classes), "pegimp.sunrise.DryRunExecutor",
                "--port", "0", "--bind", "127.0.0.1",
                "--duration", repr(options.duration_s), "--time-scale", repr(options.time_scale),
                "--client-timeout", repr(options.client_timeout_s),
                "--handshake-timeout", repr(options.handshake_timeout_s),
                "--write-timeout", repr(options.write_timeout_s), *fri_args(options),
                "--fri-ready-after-s", repr(options.fri_ready_after_s), *halt_args(options),
                *extra]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, env=_secret_env(options))
        assert self.process.stdout is not None
        before: list[str] = []   # the FRI session may log before the server listens
        match = None
        while match is None and len(before) < 20:
            line = self.process.stdout.readline()
            before.append(line)
            match = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
            if not line:
                break
        if not match:
            self.process.kill()
            _, err = self.process.communicate(timeout=20)
            raise AssertionError(f"java server did not start: {before!r} {err}")
        self.port = int(match.group(1))
        self.log = _drain(self.process)
        self.log[0:0] = before

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(timeout=20)


class FakeServer(Server):
    """:class:`FakeSunriseServer` in this process."""

    kind = "fake"

    def __init__(self, options: ServerOptions) -> None:
        from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer
        from pegimp_ros.robot.sunrise.fri_session import FriSessionOptions

        fri = None if options.fri_port is None else FriSessionOptions(
            "127.0.0.1", options.fri_port, options.fri_period_ms, fail=options.fri_fail)
        self.server = FakeSunriseServer(
            seed=7, time_scale=options.time_scale, wrench_rate_hz=options.wrench_rate_hz,
            client_timeout_s=options.client_timeout_s,
            handshake_timeout_s=options.handshake_timeout_s,
            write_timeout_s=options.write_timeout_s,
            secret=options.secret, fri=fri, halted=options.halted,
            resume_after_s=options.resume_after_s).start()
        self.port = self.server.port

    def stop(self) -> None:
        self.server.stop()


class FakeProcessServer(Server):
    """``pegimp fake-sunrise`` as a child process (for kill tests)."""

    kind = "fake"

    def __init__(self, options: ServerOptions) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise", "--port", "0",
             "--time-scale", repr(options.time_scale),
             "--wrench-rate-hz", repr(options.wrench_rate_hz),
             "--client-timeout-s", repr(options.client_timeout_s), *fri_args(options),
             *halt_args(options)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_secret_env(options))
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        match = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
        if not match:
            self.process.kill()
            _, err = self.process.communicate(timeout=20)
            raise AssertionError(f"fake-sunrise did not start: {line!r} {err}")
        self.port = int(match.group(1))
        self.log = _drain(self.process)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=20)


class VersionRefusingServer:
    """A robot side of another protocol version: answers every HELLO with ``ERROR 0 version``."""

    def __init__(self, version: int) -> None:
        self.answer = f"ERROR 0 version this server speaks pegimp protocol {version}\n".encode()
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.1)
        self.port = int(self.listener.getsockname()[1])
        self.connections = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except TimeoutError:
                continue
            self.connections += 1
            with client:
                client.settimeout(2.0)
                with contextlib.suppress(OSError):
                    client.recv(1024)
                    client.sendall(self.answer)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.listener.close()


def start_server(kind: str, classes: Path | None, options: ServerOptions | None = None,
                 process: bool = False) -> Server:
    options = options or ServerOptions()
    if kind == "java":
        assert classes is not None
        return JavaServer(classes, options)
    return FakeProcessServer(options) if process else FakeServer(options)


class LineClient:
    """Raw protocol lines over a loopback socket, with a reassembling reader."""

    def __init__(self, port: int, rcvbuf: int | None = None, timeout_s: float = 10.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(timeout_s)
        self.sock.connect(("127.0.0.1", port))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.reader = p.LineReader()
        self.closed_by_peer = False

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def hello(self, secret: str | None = TEST_SECRET) -> str:
        """Send HELLO and return the answer line."""
        line = f"HELLO {p.CLIENT_APP} {p.PROTOCOL_VERSION}"
        if secret is not None:
            line += f" {secret}"
        self.send(line.encode() + b"\n")
        answer = self.line()
        assert answer is not None, "server closed during the handshake"
        return answer

    def line(self, timeout_s: float = 10.0) -> str | None:
        """The next line, or None when the peer closed. Raises TimeoutError when none came."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                item = self.reader.next_line()
            except p.MalformedLineError as error:
                return f"<malformed: {error}>"
            if item is not None:
                return item
            if self.closed_by_peer:
                return None
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no line in time")
            self.sock.settimeout(remaining)
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                raise TimeoutError("no line in time") from None
            except ConnectionResetError:
                data = b""
            if not data:
                self.closed_by_peer = True
            else:
                self.reader.feed(data)

    def wait_closed(self, timeout_s: float) -> float:
        """Read (and drop) everything until the peer closes; return the time it took."""
        started = time.monotonic()
        deadline = started + timeout_s
        self.sock.settimeout(0.2)
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except (ConnectionResetError, BrokenPipeError):
                data = b""
            if not data:
                self.closed_by_peer = True
                return time.monotonic() - started
        raise TimeoutError(f"peer still open after {timeout_s} s")

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> LineClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def greeted(port: int, within_s: float = 3.0) -> LineClient:
    """A client past the handshake; retries while the previous session is still closing (the
    server answers ``busy`` until it has seen the old client go)."""
    deadline = time.monotonic() + within_s
    while True:
        client = LineClient(port)
        answer = client.hello()
        if answer.startswith("WELCOME "):
            return client
        client.close()
        if not answer.startswith("ERROR 0 busy") or time.monotonic() > deadline:
            raise AssertionError(f"not greeted: {answer}")
        time.sleep(0.02)


def run_line(rid: int, trial: int = 1, values: str = VALID_VALUES, timeout_s: str = "60.0",
             peg: str = "square") -> bytes:
    return f"RUN {rid} {trial} {peg} {timeout_s} {values}\n".encode()


def answer_key(line: str) -> tuple[str, ...]:
    """What must be identical between the servers: verb, id and code (not the free text)."""
    fields = line.split(" ")
    if fields[0] == "ERROR":
        return tuple(fields[:3])
    if fields[0] == "WELCOME":
        return ("WELCOME", fields[2])
    if fields[0] == "STATUS":
        return tuple(fields[:3])
    if fields[0] in ("PONG", "OK", "ACCEPTED"):
        return tuple(fields[:3])
    if fields[0] == "RESULT":
        return ("RESULT", fields[1])
    return (fields[0],)


def wait_until(predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()
