"""Conformance suite of the robot side: the Java ``TrialServer`` (dry-run executor) and
``FakeSunriseServer`` answer the same raw lines over real loopback sockets, one test body for both.

Covers the one-trial slot under RUN hammering, the line-based watchdog (trickle, silence,
connect-and-hang), bounded sends (a PC that stops reading), the shared secret, concurrent
connections, identical answers to a 2,000-line fuzz and a server killed mid-trial.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

from sunrise_servers import (
    HAVE_JAVA,
    LineClient,
    Server,
    ServerOptions,
    compile_java,
    run_line,
    start_server,
)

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
                elif verb == "ERROR":
                    assert line.split(" ")[2] == "busy", line
                    busy += 1
                    pending.discard(number)
                else:
                    raise AssertionError(f"unexpected line {line!r}")
            client.send(run_line(rid + 1) + run_line(rid + 2))
            pending = {rid + 1, rid + 2}
            rid += 2
    assert concurrent == 0 and foreign_samples == 0, (concurrent, foreign_samples)
    # Both paths ran: trials were accepted and the second RUN of a pair was refused busy.
    assert accepted >= HAMMER_TRIES and busy > 0, (accepted, busy)
