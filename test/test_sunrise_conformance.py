"""Conformance suite of the robot side: the Java ``TrialServer`` (dry-run executor) and
``FakeSunriseServer`` answer the same raw lines over real loopback sockets, one test body for both.

Covers the one-trial slot under RUN hammering, the line-based watchdog (trickle, silence,
connect-and-hang), bounded sends (a PC that stops reading), the shared secret, concurrent
connections, identical answers to a 2,000-line fuzz and a server killed mid-trial.
"""

from __future__ import annotations

import logging
import os
import random
import re
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sunrise_servers import (
    HAVE_JAVA,
    TEST_SECRET,
    VALID_VALUES,
    FakeServer,
    LineClient,
    Server,
    ServerOptions,
    answer_key,
    compile_java,
    greeted,
    run_line,
    start_server,
    wait_until,
)

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.errors import RobotConfigurationError
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import SunriseBackend

PARAMS = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)

KINDS = [pytest.param("java", marks=pytest.mark.skipif(not HAVE_JAVA, reason="no JDK")), "fake"]


@pytest.fixture(scope="module")
def classes(tmp_path_factory: pytest.TempPathFactory) -> Path | None:
    return compile_java(tmp_path_factory.mktemp("conformance-classes")) if HAVE_JAVA else None


@pytest.fixture(params=KINDS)
def kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def serve(kind: str, classes: Path | None, **options: object) -> Server:
    return start_server(kind, classes, ServerOptions(**options))  # type: ignore[arg-type]


@pytest.fixture
def server(kind: str, classes: Path | None) -> Iterator[Server]:
    running = serve(kind, classes)
    yield running
    running.stop()


# --- one trial slot -----------------------------------------------------------------------------
HAMMER_TRIES = 10_000


def test_hammering_run_right_after_result_never_runs_two_trials(server: Server) -> None:
    """After every RESULT two RUNs arrive in one segment: at most one trial may be open."""
    with LineClient(server.port) as client:
        assert client.hello().startswith("WELCOME ")
        rid = 0
        open_trials: set[int] = set()
        concurrent = accepted = busy = 0
        foreign_samples = 0
        inside = 0   # the Java dry run's own count of trials in execute() at once
        rid += 1
        client.send(run_line(rid))
        pending = {rid}
        for _ in range(HAMMER_TRIES):
            # Read until every RUN sent so far is answered and no trial is open.
            while pending or open_trials:
                line = client.line()
                assert line is not None, "server closed the connection"
                verb, line_rid = line.split(" ", 2)[:2]
                number = int(line_rid)
                if verb == "ACCEPTED":
                    accepted += 1
                    if open_trials:
                        concurrent += 1
                    open_trials.add(number)
                    pending.discard(number)
                elif verb == "W":
                    if number not in open_trials or len(open_trials) > 1:
                        foreign_samples += 1
                elif verb == "RESULT":
                    open_trials.discard(number)
                    counted = re.search(r"; max concurrent trials: (\d+);", line)
                    inside = max(inside, int(counted.group(1))) if counted else inside
                elif verb == "ERROR":
                    assert line.split(" ")[2] == "busy", line
                    busy += 1
                    pending.discard(number)
                else:
                    raise AssertionError(f"unexpected line {line!r}")
            client.send(run_line(rid + 1) + run_line(rid + 2))
            pending = {rid + 1, rid + 2}
            rid += 2
    print(f"\n[{server.kind}] hammering: {HAMMER_TRIES} tries, {accepted} trials accepted, "
          f"{busy} busy, {concurrent} concurrent, {foreign_samples} foreign samples")
    assert concurrent == 0 and foreign_samples == 0, (concurrent, foreign_samples)
    # Seen from inside as well: never two trial threads.
    if isinstance(server, FakeServer):
        assert server.server.max_concurrent_trials == 1
    else:
        assert inside == 1, inside
    # Both paths ran: trials were accepted and the second RUN of a pair was refused busy.
    assert accepted >= HAMMER_TRIES and busy > 0, (accepted, busy)


# --- handshake and secret -----------------------------------------------------------------------
@pytest.mark.parametrize("hello, code", [
    (f"HELLO pegimp {p.PROTOCOL_VERSION} wrong-secret-0123456789", "auth"),
    (f"HELLO pegimp {p.PROTOCOL_VERSION}", "auth"),
    (f"HELLO pegimp {p.PROTOCOL_VERSION} {TEST_SECRET[:-1]}", "auth"),
    (f"HELLO pegimp 1 {TEST_SECRET}", "version"),
    (f"HELLO other {p.PROTOCOL_VERSION} {TEST_SECRET}", "version"),
    (f"RUN 1 1 square 60.0 {VALID_VALUES}", "handshake"),
    (f"HELLO pegimp {p.PROTOCOL_VERSION} {TEST_SECRET} extra", "handshake"),
    (f"HELLO pegimp {p.PROTOCOL_VERSION} {TEST_SECRET}\x01", "handshake"),
])
def test_a_refused_handshake_gets_one_error_line_and_nothing_runs(
        server: Server, hello: str, code: str) -> None:
    with LineClient(server.port) as client:
        # The RUN behind the refused HELLO must never start a trial.
        client.send(hello.encode() + b"\n" + run_line(1))
        assert (client.line() or "").startswith(f"ERROR 0 {code}")
        assert client.line() is None, "closed after exactly one line"
    with greeted(server.port) as client:
        client.send(run_line(2))
        assert client.line() == "ACCEPTED 2 1", "the slot was free: nothing ran before"


def _refusals(server: Server) -> int:
    """Handshakes the server refused for the secret, by its own count or log."""
    if isinstance(server, FakeServer):
        return server.server.refused_handshakes
    log = server.log  # type: ignore[attr-defined]
    return sum("refused client" in line and "wrong or missing secret" in line for line in log)


def test_pc_side_with_a_wrong_secret_stops_at_once_naming_the_source_not_the_secret(
        server: Server, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """A refused secret is final, not an outage: one handshake, no retry however short the
    back-off, every trial refused with the one line naming where the secret came from."""
    wrong = "not-the-secret-0123456789"
    monkeypatch.setenv("PEGIMP_SUNRISE_SECRET", wrong)
    caplog.set_level(logging.INFO)
    with SunriseBackend(port=server.port, connect_timeout_s=5.0,
                        reconnect_backoff_s=(0.05, 0.05)) as backend:
        with pytest.raises(RobotConfigurationError) as info:
            backend.connect(timeout_s=5.0)
        assert str(info.value).startswith(
            "the robot refused the shared secret from $PEGIMP_SUNRISE_SECRET (the Sunrise app "
            f"at 127.0.0.1:{server.port}"), str(info.value)
        assert wrong not in str(info.value) and TEST_SECRET not in str(info.value)
        # Twenty back-offs later still one refused handshake: the backend does not retry.
        assert not wait_until(lambda: _refusals(server) > 1, 1.0), _refusals(server)
        with pytest.raises(RobotConfigurationError, match="refused the shared secret"):
            backend.run_trial(TrialRequest(1, "square", PARAMS))
    assert _refusals(server) == 1
    assert wrong not in caplog.text and TEST_SECRET not in caplog.text
    if isinstance(server, FakeServer):
        # The fake logs the refusal: one warning, the client's address and the reason.
        refused = [r.getMessage() for r in caplog.records
                   if r.name.endswith("fake_server") and r.levelno >= logging.WARNING]
        assert len(refused) == 1 and refused[0].startswith(
            "refused the handshake of 127.0.0.1:") and "auth" in refused[0], refused


# --- concurrent connections, connect-and-hang ---------------------------------------------------
def test_concurrent_connections_get_one_session_and_busy_for_the_rest(server: Server) -> None:
    clients = [LineClient(server.port) for _ in range(8)]
    try:
        answers = []
        for client in clients:
            client.send(f"HELLO pegimp {p.PROTOCOL_VERSION} {TEST_SECRET}\n".encode())
        for client in clients:
            answers.append(client.line() or "")
        welcomed = [a for a in answers if a.startswith("WELCOME ")]
        busy = [a for a in answers if a.startswith("ERROR 0 busy")]
        assert len(welcomed) == 1 and len(busy) == 7, answers
    finally:
        for client in clients:
            client.close()


def test_connect_and_hang_is_closed_after_the_handshake_timeout(
        kind: str, classes: Path | None) -> None:
    running = serve(kind, classes, handshake_timeout_s=1.5)
    try:
        with LineClient(running.port) as client:
            started = time.monotonic()
            refusal = client.line(timeout_s=10.0) or ""
            assert refusal.startswith("ERROR 0 handshake no HELLO within "), refusal
            assert client.line() is None
            waited = time.monotonic() - started
        assert 1.4 < waited < generous(1.5), waited
        with greeted(running.port):  # the next client is served
            pass
    finally:
        running.stop()


# --- watchdog: a trickle is silence ---------------------------------------------------------------
def generous(timeout_s: float) -> float:
    """An upper time bound for what ``timeout_s`` ends: three times it plus 2 s (a loaded
    machine), still far below what a watchdog that never fires would take."""
    return 3.0 * timeout_s + 2.0


def _trickle(client: LineClient, stop: threading.Event, data: bytes = b"P",
             period_s: float = 0.05) -> None:
    """Send ``data`` every ``period_s`` (one byte and no newline: a trickle)."""
    while not stop.is_set():
        try:
            if data:
                client.send(data)
        except OSError:
            return
        stop.wait(period_s)


def test_a_trickle_before_hello_does_not_hold_the_server(kind: str, classes: Path | None) -> None:
    running = serve(kind, classes, handshake_timeout_s=2.0)
    stop = threading.Event()
    try:
        with LineClient(running.port) as client:
            started = time.monotonic()
            feeder = threading.Thread(target=_trickle, args=(client, stop), daemon=True)
            feeder.start()
            refusal = client.line(timeout_s=15.0) or ""
            assert refusal.startswith("ERROR 0 handshake no HELLO within "), refusal
            client.wait_closed(5.0)
            closed_after = time.monotonic() - started
            print(f"\n[{kind}] trickle before HELLO: closed after {closed_after:.2f} s "
                  f"(handshake timeout 2 s)")
            assert closed_after < generous(2.0)
    finally:
        stop.set()
        running.stop()


def _slot_free_after(port: int, started: float, limit_s: float) -> float:
    """Poll with new clients until a RUN is accepted; return the seconds since ``started``."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        with LineClient(port) as probe:
            if probe.hello().startswith("WELCOME "):
                probe.send(run_line(99))
                if probe.line() == "ACCEPTED 99 1":
                    elapsed = time.monotonic() - started
                    probe.send(b"ABORT 100 99\n")
                    return elapsed
        time.sleep(0.1)
    raise AssertionError(f"slot still busy after {limit_s} s")


LONG_TRIAL = dict(duration_s=60.0, time_scale=1.0, wrench_rate_hz=200.0)


@pytest.mark.parametrize("pc_sends", ["trickle", "nothing", "garbage"])
def test_a_pc_without_valid_lines_during_a_trial_is_dropped_within_the_client_timeout(
        kind: str, classes: Path | None, pc_sends: str) -> None:
    """One byte per 50 ms, silence, or complete but malformed lines: all count as silence."""
    data = {"trickle": b"P", "nothing": b"", "garbage": b"PING x\n"}[pc_sends]
    running = serve(kind, classes, client_timeout_s=2.0, **LONG_TRIAL)
    stop = threading.Event()
    try:
        with LineClient(running.port) as client:
            assert client.hello().startswith("WELCOME ")
            client.send(run_line(1))
            assert client.line() == "ACCEPTED 1 1"
            started = time.monotonic()
            feeder = threading.Thread(target=_trickle, args=(client, stop, data), daemon=True)
            feeder.start()
            client.wait_closed(15.0)
            closed = time.monotonic() - started
            lines = []
            while (line := client.reader.next_line()) is not None:
                lines.append(line)
            assert not any(line.startswith("RESULT") for line in lines), "no RESULT: aborted"
        free = _slot_free_after(running.port, started, 15.0)
        print(f"\n[{kind}] PC sends {pc_sends} during a trial: connection closed after "
              f"{closed:.2f} s, "
              f"slot free after {free:.2f} s (client timeout 2 s)")
        # The client timeout (2 s) ended it, not the 60 s trial.
        assert closed < generous(2.0) and free < generous(2.0) + 1.0
    finally:
        stop.set()
        running.stop()


# --- bounded sends: a PC that keeps pinging but stops reading -------------------------------------
def test_a_pc_that_stops_reading_gets_its_trial_aborted_and_the_slot_freed(
        kind: str, classes: Path | None) -> None:
    running = serve(kind, classes, write_timeout_s=2.0, **LONG_TRIAL)
    stop = threading.Event()
    try:
        client = LineClient(running.port, rcvbuf=4096)
        assert client.hello().startswith("WELCOME ")
        client.send(run_line(1))
        assert client.line() == "ACCEPTED 1 1"
        started = time.monotonic()  # from here on nothing is read

        def keep_pinging() -> None:
            rid = 10
            while not stop.is_set():
                try:
                    client.send(f"PING {rid}\n".encode())
                except OSError:
                    return
                rid += 1
                stop.wait(0.3)

        threading.Thread(target=keep_pinging, daemon=True).start()
        free = _slot_free_after(running.port, started, 40.0)
        print(f"\n[{kind}] PC stopped reading: slot free after {free:.2f} s "
              f"(buffers fill at the stream rate, then the 2 s write timeout)")
        assert free < generous(2.0) + 2.0  # buffers, then the 2 s write timeout; trial: 60 s
        stop.set()
        client.close()
    finally:
        stop.set()
        running.stop()


# --- a server killed mid-trial: the PC never reports success ------------------------------------
def test_server_killed_mid_trial_is_reported_aborted(kind: str, classes: Path | None) -> None:
    options = ServerOptions(duration_s=60.0, time_scale=1.0, wrench_rate_hz=100.0)
    running = start_server(kind, classes, options, process=True)
    try:
        with SunriseBackend(port=running.port, connect_timeout_s=5.0, read_timeout_s=1.0,
                            heartbeat_period_s=0.25, reconnect_backoff_s=(5.0, 5.0)) as backend:
            first = threading.Event()
            box: list = []
            thread = threading.Thread(target=lambda: box.append(backend.run_trial(
                TrialRequest(1, "square", PARAMS), lambda sample: first.set())), daemon=True)
            thread.start()
            assert first.wait(20.0)
            running.kill()
            killed = time.monotonic()
            thread.join(20.0)
            assert box and box[0].outcome is Outcome.ABORTED, box
            assert box[0].detail.startswith("connection lost: "), box[0].detail
            assert time.monotonic() - killed < generous(1.0)  # read timeout 1 s; trial: 60 s
    finally:
        if running.process is not None and running.process.poll() is None:
            running.stop()


# --- the same answer to every line: a 2,000-line fuzz against both servers ----------------------
FUZZ_LINES = 2000
SPECIAL_NUMBERS = ("NaN", "nan", "inf", "-inf", "Infinity", "1e308", "1e309", "-1e308", "1e-320",
                   "0", "-0.0", "-350", "-0.5", "0x1p3", "1,5", "350.", ".5", "+350", "3.5e2",
                   "1000.0000000001", "1000.000001", "0.9000000001", "49.99999999995", "4.9",
                   "200", "0.1", "0.9", "1000", "50", "5", "00350", "3600", "3600.0001", "0.0")
VERBS = ("RUN", "PING", "PONG", "ABORT", "HELLO", "WELCOME", "W", "RESULT", "ERROR", "OK",
         "ACCEPTED", "run", "Ping", "STOP", "", "RUN\t", "QUIT", "STATUS", "status")


def _valid_run_fields(rng: random.Random) -> list[str]:
    values = [f"{rng.uniform(50, 1000):.6g}" for _ in range(3)]
    values += [f"{rng.uniform(5, 200):.6g}" for _ in range(3)]
    values += [f"{rng.uniform(0.1, 0.9):.4g}" for _ in range(2)]
    return ["RUN", str(rng.randint(1, 2**31 - 1)), str(rng.randint(0, 10**6)),
            rng.choice(("triangle", "square", "hexagon", "cylinder")),
            f"{rng.uniform(1, 3600):.4g}", *values]


def _fuzz_line(rng: random.Random) -> tuple[str, bytes]:
    kind = rng.choice(("valid", "mutated", "mutated", "special", "special", "negative", "count",
                       "verb", "bytes", "long", "short"))
    fields = _valid_run_fields(rng)
    if kind == "valid":
        return kind, " ".join(fields).encode() + b"\n"
    if kind == "mutated":
        i = rng.randrange(len(fields))
        op = rng.choice(("drop", "dup", "swap", "char", "space", "case"))
        if op == "drop":
            del fields[i]
        elif op == "dup":
            fields.insert(i, fields[i])
        elif op == "swap":
            j = rng.randrange(len(fields))
            fields[i], fields[j] = fields[j], fields[i]
        elif op == "char":
            text = list(fields[i] or "x")
            text[rng.randrange(len(text))] = chr(rng.randrange(0x20, 0x7f))
            fields[i] = "".join(text)
        elif op == "space":
            fields[i] = fields[i] + rng.choice(("", " ", "  "))
        else:
            fields[i] = fields[i].swapcase()
        return kind, " ".join(fields).encode() + b"\n"
    if kind == "special":
        for _ in range(rng.randint(1, 3)):
            fields[rng.randrange(4, 13)] = rng.choice(SPECIAL_NUMBERS)
        return kind, " ".join(fields).encode() + b"\n"
    if kind == "negative":
        fields[rng.randrange(1, 13)] = "-" + fields[rng.randrange(1, 13)].lstrip("-+")
        return kind, " ".join(fields).encode() + b"\n"
    if kind == "count":
        verb = rng.choice(("RUN", "PING", "PONG", "ABORT", "STATUS"))
        count = rng.randint(0, 15)
        parts = [verb] + [str(rng.randint(0, 99)) for _ in range(count)]
        return kind, " ".join(parts).encode() + b"\n"
    if kind == "verb":
        parts = [rng.choice(VERBS)] + [str(rng.randint(0, 2**31)) for _ in range(rng.randint(0, 3))]
        return kind, " ".join(parts).encode() + rng.choice((b"\n", b"\r\n", b"\r\r\n"))
    if kind == "bytes":
        data = bytes(rng.randrange(256) for _ in range(rng.randint(0, 60)))
        return kind, data.replace(b"\n", b"") + b"\n"
    if kind == "long":
        size = rng.choice((1022, 1023, 1024, 1025, rng.randint(1000, 5000)))
        head = f"PING {rng.randint(1, 99)} ".encode()
        return kind, (head + b"9" * size)[:size] + b"\n"
    return kind, rng.choice((b"PING 1\n", b"PING 0\n", b"PING 2147483647\n", b"PING 2147483648\n",
                             b"ABORT 4 7\n", b"ABORT 4 0\n", b"PONG 3\n", b"PING 007\n",
                             b"PING 99999999999999999999\n", b"\n", b" \n", b"PING  1\n",
                             b"STATUS 5\n", b"STATUS 5 none - 0 -\n", b"STATUS 0\n"))


def _is_valid_run(line: bytes) -> bool:
    """An independent check of a RUN line: grammar, peg, timeout and parameter ranges."""
    import re as _re

    from pegimp_ros.core.impedance import PARAMETER_NAMES, RENDERABLE_LIMITS

    try:
        text = line.decode("ascii").rstrip("\n")
    except UnicodeDecodeError:
        return False
    if text.endswith("\r"):
        text = text[:-1]
    fields = text.split(" ")
    number = _re.compile(r"[-+]?[0-9]+(\.[0-9]+)?([eE][-+]?[0-9]+)?\Z")
    integer = _re.compile(r"(0|[1-9][0-9]*)\Z")
    if len(fields) != 13 or fields[0] != "RUN" or not integer.match(fields[1]) \
            or not integer.match(fields[2]):
        return False
    if not 1 <= int(fields[1]) <= 2**31 - 1 or int(fields[2]) > 2**63 - 1:
        return False
    if fields[3] not in ("triangle", "square", "hexagon", "cylinder"):
        return False
    if not all(number.match(f) for f in fields[4:]):
        return False
    if not 0.0 < float(fields[4]) <= 3600.0:
        return False
    for name, token in zip(PARAMETER_NAMES, fields[5:]):
        limits = RENDERABLE_LIMITS[name]
        tolerance = 1e-9 * max(1.0, limits.high)
        if not limits.low - tolerance <= float(token) <= limits.high + tolerance:
            return False
    return True


def _answers(client: LineClient, data: bytes, sentinel: int) -> list[tuple[str, ...]]:
    """Send one fuzz line and a sentinel PING; return the answer keys (W lines left out)."""
    client.send(data + f"PING {sentinel}\n".encode())
    keys: list[tuple[str, ...]] = []
    open_trials: set[str] = set()
    seen_sentinel = False
    while not seen_sentinel or open_trials:
        line = client.line()
        assert line is not None, f"server closed after {data[:80]!r}"
        fields = line.split(" ")
        if fields[0] == "PONG" and fields[1] == str(sentinel):
            seen_sentinel = True
            continue
        if fields[0] == "W":
            continue
        if fields[0] == "ACCEPTED":
            open_trials.add(fields[1])
        if fields[0] == "RESULT":
            open_trials.discard(fields[1])
        keys.append(answer_key(line))
    return keys


@pytest.mark.skipif(not HAVE_JAVA, reason="no JDK: the fuzz compares the Java and fake servers")
def test_both_servers_answer_a_2000_line_fuzz_identically_and_run_no_invalid_set(
        classes: Path | None) -> None:
    rng = random.Random(20261216)
    lines = [_fuzz_line(rng) for _ in range(FUZZ_LINES)]
    servers = [serve("java", classes, duration_s=0.05), serve("fake", classes)]
    results: dict[str, list[list[tuple[str, ...]]]] = {}
    try:
        for running in servers:
            with LineClient(running.port) as client:
                assert client.hello().startswith("WELCOME ")
                results[running.kind] = [_answers(client, data, 2_000_000_000 + i)
                                         for i, (_, data) in enumerate(lines)]
        # Partial lines, then close: nothing runs, the next client is served.
        for running in servers:
            for i in range(20):
                with greeted(running.port) as client:
                    client.send(lines[i][1][:-1][:rng.randint(0, 40)])
            with greeted(running.port) as client:
                client.send(run_line(5))
                assert client.line() == "ACCEPTED 5 1"
    finally:
        for running in servers:
            running.stop()
    java, fake = results["java"], results["fake"]
    differing = [(lines[i][1][:100], java[i], fake[i]) for i in range(FUZZ_LINES)
                 if java[i] != fake[i]]
    ran_invalid = [lines[i][1] for i in range(FUZZ_LINES)
                   if any(key[0] == "ACCEPTED" for key in java[i] + fake[i])
                   and not _is_valid_run(lines[i][1])]
    accepted = sum(1 for i in range(FUZZ_LINES) if any(k[0] == "ACCEPTED" for k in java[i]))
    refused = sum(1 for i in range(FUZZ_LINES) if lines[i][1].startswith(b"RUN ")
                  and any(k[0] == "ERROR" for k in java[i]))
    codes = {key[2] for answer in java for key in answer if key[0] == "ERROR"}
    print(f"\nfuzz: {FUZZ_LINES} lines, {FUZZ_LINES - len(differing)} identical answers, "
          f"{accepted} trials run (all valid: {not ran_invalid}), {refused} RUN lines refused, "
          f"error codes {sorted(codes)}")
    assert not differing, differing[:5]
    assert not ran_invalid, ran_invalid[:5]
    # Both the valid and the invalid paths were taken, with every kind of refusal.
    assert accepted > 50 and refused > 500, (accepted, refused)
    assert {"bad_request", "invalid_parameters", "line_too_long"} <= codes, codes


# --- the configured address only ------------------------------------------------------------------
def test_server_listens_only_on_its_configured_address(server: Server) -> None:
    """Bound to 127.0.0.1, the server is not reachable on another address of the host
    (127.0.0.2 is another loopback address on Linux)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=5.0):
        pass
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.2", server.port), timeout=5.0).close()


@pytest.mark.skipif(not HAVE_JAVA, reason="no JDK")
@pytest.mark.parametrize("address", ["0.0.0.0", "::", " "])
def test_java_server_refuses_a_wildcard_bind_address(classes: Path | None, address: str) -> None:
    done = subprocess.run(["java", "-cp", str(classes), "pegimp.sunrise.DryRunExecutor",
                           "--port", "0", "--bind", address],
                          capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PEGIMP_SUNRISE_SECRET=TEST_SECRET))
    assert done.returncode != 0
    assert "bind address must be the controller's own interface address" in done.stderr
    assert "listening" not in done.stdout


@pytest.mark.skipif(not HAVE_JAVA, reason="no JDK")
@pytest.mark.parametrize("secret", [None, "short"])
def test_java_server_does_not_start_without_a_usable_secret(
        classes: Path | None, secret: str | None) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PEGIMP_SUNRISE_SECRET")}
    if secret is not None:
        env["PEGIMP_SUNRISE_SECRET"] = secret
    done = subprocess.run(["java", "-cp", str(classes), "pegimp.sunrise.DryRunExecutor",
                           "--port", "0"], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode != 0 and "pegimp secret:" in done.stderr
    assert "listening" not in done.stdout
    if secret:
        assert secret not in done.stderr


# --- halted after a motion error (protocol section 4.4) -----------------------------------------
HALT_REASON = "motion error in trial 7: collision at the hole"


def _status_state(client: LineClient, rid: int) -> str:
    client.send(f"STATUS {rid}\n".encode())
    while True:
        line = client.line() or ""
        if line.startswith(f"STATUS {rid} "):
            return line.split(" ")[2]


def test_a_halted_robot_refuses_every_run_and_says_so(kind: str, classes: Path | None) -> None:
    server = serve(kind, classes, halted=HALT_REASON)
    try:
        with LineClient(server.port) as client:
            welcome = client.hello()
            assert welcome.split(" ")[3] == "halted", welcome
            for rid in (1, 2):
                client.send(run_line(rid))
                assert client.line() == f"ERROR {rid} halted {HALT_REASON}"
            assert _status_state(client, 3) == "halted"
            client.send(b"PING 4\n")
            assert client.line() == "PONG 4"   # the channel itself goes on
    finally:
        server.stop()


def test_after_the_operators_resume_trials_run_again(kind: str, classes: Path | None) -> None:
    server = serve(kind, classes, halted=HALT_REASON, resume_after_s=0.5)
    try:
        with LineClient(server.port) as client:
            assert client.hello().startswith("WELCOME ")
            deadline = time.monotonic() + 15.0
            rid = 1
            while _status_state(client, rid) == "halted":
                assert time.monotonic() < deadline, "never resumed"
                time.sleep(0.05)
                rid += 1
            client.send(run_line(rid + 1))
            assert client.line() == f"ACCEPTED {rid + 1} 1"
    finally:
        server.stop()


def test_the_pc_reports_a_halted_robot_as_an_outage_never_as_success(
        kind: str, classes: Path | None, caplog: pytest.LogCaptureFixture) -> None:
    server = serve(kind, classes, halted=HALT_REASON)
    try:
        with caplog.at_level("WARNING"), \
                SunriseBackend(port=server.port, connect_timeout_s=10.0) as backend:
            for trial_id in (1, 2):
                report = backend.run_trial(TrialRequest(trial_id, "square", PARAMS))
                assert report.outcome is Outcome.ABORTED, report
                assert not report.started   # the campaign keeps the trial and waits
                assert f"robot halted: {HALT_REASON}" in report.detail, report.detail
            assert backend.robot_state == "halted"
        logged = [r.getMessage() for r in caplog.records
                  if r.name.endswith("backend") and "robot halted" in r.getMessage()]
        assert len(logged) == 1 and HALT_REASON in logged[0], logged   # once, not per trial
    finally:
        server.stop()


def test_a_campaign_waits_for_a_halted_robot_and_max_outage_applies(tmp_path: Path) -> None:
    """The backend's report of a halted robot, fed to the campaign state machine the way the
    bridge reports it: the trial stays pending, the cell waits with the reason in the status,
    and --max-outage ends the run."""
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.notices import NoticeKind
    from pegimp_ros.campaign.plan import build_plan
    from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun
    from pegimp_ros.campaign.store import CampaignStore

    cfg = CampaignConfig(campaign_id="h", pegs=("square",), design="uniform", count=2,
                         output_dir=str(tmp_path / "campaign"), seed=4)
    now = [0.0]
    server = FakeServer(ServerOptions(halted=HALT_REASON))
    try:
        with SunriseBackend(port=server.port, connect_timeout_s=10.0) as backend, \
                CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
            run = CampaignRun(store, ("",), 10.0, max_retries=0, clock=lambda: now[0],
                              max_outage_s=60.0, wall_clock=lambda: 1e9 + now[0])
            while not run.stopped_by_outage:
                (dispatch,) = run.next_dispatches_for(("",))
                report = backend.run_trial(TrialRequest(dispatch.trial.trial_id, "square",
                                                        dispatch.trial.parameters))
                run.on_result("", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                                report.outcome, report.detail,
                                                started=report.started))
                (waiting,) = run.waiting()
                assert f"robot halted: {HALT_REASON}" in waiting.reason, waiting
                now[0] += waiting.retry_in_s + 0.01
                run.on_tick()
            assert not store.finished   # nothing recorded, least of all a success
            assert any(notice.kind is NoticeKind.OUTAGE_STOP and "--max-outage" in notice.text()
                           for notice in run.notices), run.notices
    finally:
        server.stop()
