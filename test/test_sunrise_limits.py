"""The robot side's own range check against the PC's, value for value at the limits.

Two independent implementations hold the renderable limits: ``core/impedance.py`` on the PC and
``Protocol.checkParameter`` in the Java robot application (``FakeSunriseServer`` re-checks with
the Python one). The same near-limit ``RUN`` lines go to the Java dry-run server and to the fake
server over real loopback sockets, bypassing the PC's encoder (which would refuse them); each
server must refuse exactly the sets the Python validation refuses, naming the same first field,
and run all the others.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import bounds, just_inside, just_outside, near_limit_cases
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sunrise_servers import (
    HAVE_JAVA,
    LineClient,
    Server,
    ServerOptions,
    compile_java,
    start_server,
)

from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceError, ImpedanceParameters

GOOD = (350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)
KINDS = [pytest.param("java", marks=pytest.mark.skipif(not HAVE_JAVA, reason="no JDK")), "fake"]


@pytest.fixture(scope="module")
def classes(tmp_path_factory: pytest.TempPathFactory) -> Path | None:
    return compile_java(tmp_path_factory.mktemp("limits-classes")) if HAVE_JAVA else None


@pytest.fixture(params=KINDS)
def server(request: pytest.FixtureRequest, classes: Path | None) -> Iterator[Server]:
    running = start_server(str(request.param), classes, ServerOptions(duration_s=0.02))
    yield running
    running.stop()


def python_verdict(values: list[float]) -> str | None:
    """None if the PC accepts ``values``, else the field its validation names first."""
    try:
        ImpedanceParameters.from_sequence(values)
    except ImpedanceError as error:
        return str(error).split(" ")[0]
    return None


class Robot:
    """One greeted connection; :meth:`verdict` sends a raw ``RUN`` and reads the server's answer."""

    def __init__(self, port: int) -> None:
        self.client = LineClient(port)
        assert self.client.hello().startswith("WELCOME ")
        self.rid = 0

    def verdict(self, values: list[float]) -> str | None:
        """None if the server ran the trial to its RESULT, else the field its refusal names."""
        self.rid += 1
        # repr() is the shortest text that parses back to the same double, in Java as well.
        self.client.send(f"RUN {self.rid} 1 square 60.0 {' '.join(map(repr, values))}\n".encode())
        answer = self.client.line() or ""
        if answer == f"ACCEPTED {self.rid} 1":
            while not (line := self.client.line() or "RESULT (closed)").startswith("RESULT "):
                assert line.startswith(f"W {self.rid} "), line
            assert line.startswith(f"RESULT {self.rid} "), line
            return None
        head = f"ERROR {self.rid} invalid_parameters "
        assert answer.startswith(head), (values, answer)
        return answer[len(head):].split(" ")[0]

    def close(self) -> None:
        self.client.close()


def test_each_bound_of_each_field_is_held_by_the_robot_side_as_on_the_pc(server: Server) -> None:
    robot = Robot(server.port)
    counts = {"ran": 0, "refused": 0}
    try:
        for name, value, valid in near_limit_cases():
            values = list(GOOD)
            values[PARAMETER_NAMES.index(name)] = value
            expected = None if valid else name
            assert python_verdict(values) == expected, (name, value)
            assert robot.verdict(values) == expected, (server.kind, name, value)
            counts["ran" if valid else "refused"] += 1
    finally:
        robot.close()
    print(f"\n[{server.kind}] near-limit cases: {counts}")
    assert counts == {"ran": 48, "refused": 48}, counts  # 6 each per field, both paths


@st.composite
def near_limit_sets(draw: st.DrawFn) -> list[float]:
    """A set near the limits: every field on, just inside or anywhere within its range, then 0-3
    fields just outside or within 0.1 % on either side of a bound (the float tolerance there
    decides, and both sides must decide alike)."""
    values = [draw(st.one_of(just_inside(n), st.floats(*bounds(n)))) for n in PARAMETER_NAMES]
    for index in draw(st.lists(st.integers(0, 7), max_size=3)):
        name = PARAMETER_NAMES[index]
        low, high = bounds(name)
        values[index] = draw(st.one_of(just_outside(name), st.floats(high, high * 1.001),
                                       st.floats(low * 0.999, low)))
    return values


def test_random_near_limit_sets_get_the_pcs_verdict_from_the_robot_side(server: Server) -> None:
    robot = Robot(server.port)
    counts = {"ran": 0, "refused": 0}

    @settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(values=near_limit_sets())
    def check(values: list[float]) -> None:
        expected = python_verdict(values)
        assert robot.verdict(values) == expected, (server.kind, values)
        counts["ran" if expected is None else "refused"] += 1

    try:
        check()
    finally:
        robot.close()
    print(f"\n[{server.kind}] random near-limit sets: {counts}")
    assert counts["ran"] >= 40 and counts["refused"] >= 40, counts  # both paths taken
