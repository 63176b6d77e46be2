"""How the Sunrise client maps what the robot side says to trial outcomes (real sockets).

A scripted robot side on 127.0.0.1 answers the handshake and heartbeats like the Java app and
answers each ``RUN`` with a given script: an ERROR after ACCEPTED (the trial ran: ABORTED with
the robot's reason), an ERROR before it (never started: REJECTED), a RESULT whose sample count
disagrees with the samples sent, or silence after an abort.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable

import pytest

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest, WrenchSample
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import SunriseBackend

PARAMS = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)
Script = Callable[[p.RunTrial], list[p.Message]]


def sample(index: int) -> WrenchSample:
    return WrenchSample(index * 0.01, (0.1, 0.2, -3.0), (0.0, 0.01, 0.0))


class ScriptedRobot:
    """One-client Sunrise stand-in whose answer to RUN is ``script(run)``."""

    def __init__(self, script: Script) -> None:
        self.script = script
        self.runs: list[p.RunTrial] = []
        self.aborts = 0
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.1)
        self.port = int(self.listener.getsockname()[1])
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except TimeoutError:
                continue
            with client:
                self._session(client)

    def _session(self, client: socket.socket) -> None:
        client.settimeout(0.1)
        reader = p.LineReader()
        while not self._stop.is_set():
            try:
                data = client.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            reader.feed(data)
            while (line := reader.next_line()) is not None:
                message = p.decode(line)
                replies: list[p.Message] = []
                if isinstance(message, p.Hello):
                    replies = [p.Welcome("ScriptedRobot")]
                elif isinstance(message, p.Ping):
                    replies = [p.Pong(message.request_id)]
                elif isinstance(message, p.RunTrial):
                    self.runs.append(message)
                    replies = self.script(message)
                elif isinstance(message, p.Abort):
                    self.aborts += 1
                    replies = [p.Ok(message.request_id)]
                try:
                    client.sendall(b"".join(p.encode(m) for m in replies))
                except OSError:
                    return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.listener.close()


@pytest.fixture
def robot_with():
    opened: list[tuple[ScriptedRobot, SunriseBackend]] = []

    def make(script: Script) -> tuple[ScriptedRobot, SunriseBackend]:
        robot = ScriptedRobot(script)
        backend = SunriseBackend(port=robot.port, connect_timeout_s=2.0, read_timeout_s=1.0,
                                 heartbeat_period_s=0.3, reconnect_backoff_s=(0.05, 0.2))
        opened.append((robot, backend))
        return robot, backend

    yield make
    for robot, backend in opened:
        backend.close()
        robot.close()


def result(run: p.RunTrial, samples: int, outcome: str = "success") -> p.Result:
    return p.Result(run.request_id, outcome, 0.021, -0.201, 3.5, samples, "fixed", "none")


def test_error_after_accepted_is_aborted_with_the_robots_reason(robot_with):
    robot, backend = robot_with(lambda run: [
        p.Accepted(run.request_id, run.trial_id),
        *(p.Wrench(run.request_id, sample(i)) for i in range(5)),
        p.Error(run.request_id, "internal", "motion failed: joint 4 limit reached")])
    report = backend.run_trial(TrialRequest(7, "square", PARAMS, 10.0))
    assert report.outcome is Outcome.ABORTED  # it ran: never REJECTED ("never started")
    assert "internal" in report.detail and "joint 4 limit reached" in report.detail
    assert report.started and report.wrench_samples == 5
    assert len(robot.runs) == 1


def test_error_before_accepted_is_rejected_as_never_started(robot_with):
    _, backend = robot_with(lambda run: [
        p.Error(run.request_id, "invalid_parameters", "k_z 500 above the cell's limit")])
    report = backend.run_trial(TrialRequest(8, "square", PARAMS, 10.0))
    assert report.outcome is Outcome.REJECTED and not report.started and report.invalid
    assert "invalid_parameters" in report.detail


def test_busy_error_before_accepted_is_rejected_but_not_invalid(robot_with):
    _, backend = robot_with(lambda run: [p.Error(run.request_id, "busy", "a trial runs")])
    report = backend.run_trial(TrialRequest(9, "square", PARAMS, 10.0))
    assert report.outcome is Outcome.REJECTED and not report.started and not report.invalid


def test_missing_wrench_samples_are_reported_expected_and_received(robot_with):
    _, backend = robot_with(lambda run: [
        p.Accepted(run.request_id, run.trial_id),
        *(p.Wrench(run.request_id, sample(i)) for i in range(7)),
        result(run, samples=10)])
    report = backend.run_trial(TrialRequest(10, "square", PARAMS, 10.0))
    assert report.outcome is Outcome.SUCCESS
    assert (report.wrench_samples, report.expected_samples) == (7, 10)
    assert not report.samples_complete and "7 of 10" in report.detail


def test_complete_samples_agree(robot_with):
    _, backend = robot_with(lambda run: [
        p.Accepted(run.request_id, run.trial_id),
        *(p.Wrench(run.request_id, sample(i)) for i in range(4)), result(run, samples=4)])
    report = backend.run_trial(TrialRequest(11, "square", PARAMS, 10.0))
    assert report.samples_complete and report.expected_samples == 4


def test_abort_without_result_ends_as_aborted_after_the_read_timeout(robot_with):
    # The robot accepts, answers heartbeats and the ABORT, but never sends a RESULT.
    robot, backend = robot_with(lambda run: [p.Accepted(run.request_id, run.trial_id)])
    timer = threading.Timer(0.5, backend.abort)
    timer.start()
    started = time.monotonic()
    try:
        report = backend.run_trial(TrialRequest(12, "square", PARAMS, 30.0))
    finally:
        timer.cancel()
    elapsed = time.monotonic() - started
    assert report.outcome is Outcome.ABORTED and report.started
    assert report.detail.startswith("aborted; no RESULT from") and "within 1 s" in report.detail
    assert robot.aborts == 1 and elapsed < 10.0


def test_unreachable_robot_is_aborted_and_never_started():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    with SunriseBackend(port=port, connect_timeout_s=0.5, read_timeout_s=1.0,
                        heartbeat_period_s=0.3, reconnect_backoff_s=(0.05, 0.2)) as backend:
        report = backend.run_trial(TrialRequest(13, "square", PARAMS, 10.0))
    assert report.outcome is Outcome.ABORTED and not report.started
    assert "unreachable" in report.detail and f"127.0.0.1:{port}" in report.detail
    assert math.isnan(report.final_z_m)
