"""The supervisor of the launch-free cell with real child processes (small Python scripts): the
restart policies of ``pegimp campaign`` and ``pegimp cell``, the crash-loop rule, the stop
order and the exit codes."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from rosutil import wait_until

from pegimp_ros.campaign.cell import CellProcessError, LocalCell, NodeProcess
from pegimp_ros.campaign.supervisor import (
    CAMPAIGN_POLICY,
    CELL_POLICY,
    CRASH_LOOP,
    ExitCode,
    OnExit,
    Supervisor,
)

#: A child that says so and exits with code 7 at once.
DIES = "print('dying at start', flush=True); raise SystemExit(7)"


class ScriptProcess(NodeProcess):
    """A supervised child that runs a Python snippet instead of a node."""

    code: str = ""

    def command(self) -> list[str]:
        return [sys.executable, "-c", self.code]


def add_script(cell: LocalCell, label: str, code: str) -> ScriptProcess:
    process = ScriptProcess(label, label, "", {}, cell.directory / "params" / f"{label}.yaml",
                            cell.directory / "logs" / f"{label}.log")
    process.code = code
    cell.processes.append(process)
    return process


def pid_of(process: NodeProcess) -> int:
    assert process.process is not None
    return process.process.pid


def ended(process: NodeProcess) -> bool:
    return process.process is not None and process.wait(30.0) is not None


def test_campaign_policy_restarts_a_dying_node_until_its_third_quick_death(tmp_path):
    said: list[str] = []
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, CAMPAIGN_POLICY, say=said.append)
        bridge = supervisor.watch(add_script(cell, "bridge", DIES), note="; its trial is retried")
        cell.start(bridge)
        pids = [pid_of(bridge)]
        for _ in range(CRASH_LOOP.deaths_in_a_row - 1):
            assert ended(bridge)
            supervisor.check()
            pids.append(pid_of(bridge))
        assert len(set(pids)) == 3  # started again after each of the first two deaths
        assert ended(bridge)
        with pytest.raises(CellProcessError, match="bridge exited with code 7") as error:
            supervisor.check()
    assert "dying at start" in str(error.value)  # the log tail says why
    assert said == ["warning: bridge exited with code 7; restarting it; its trial is retried"] * 2


#: A child that prints its one-line reason and a ROS log line after it (not the reason), and
#: exits as a node whose configuration the robot refused.
REFUSED = ("print('[ERROR] the robot refused the shared secret from $X', flush=True); "
           "print('[ERROR] [1.5] [robot_bridge]: a ROS log line', flush=True); "
           f"raise SystemExit({int(ExitCode.CONFIGURATION)})")


@pytest.mark.parametrize("policy", [CAMPAIGN_POLICY, CELL_POLICY], ids=["campaign", "cell"])
def test_a_refused_configuration_is_never_restarted_and_ends_with_its_line(tmp_path, policy):
    said: list[str] = []
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, policy, say=said.append)
        bridge = supervisor.watch(add_script(cell, "bridge", REFUSED))
        cell.start(bridge)
        first = pid_of(bridge)
        assert ended(bridge)
        with pytest.raises(CellProcessError) as error:
            supervisor.check()
        assert pid_of(bridge) == first and not bridge.running  # not started again
    assert str(error.value) == "the robot refused the shared secret from $X"
    assert said == []


def test_a_node_that_ran_long_before_it_died_starts_the_count_again(tmp_path):
    said: list[str] = []
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, CAMPAIGN_POLICY, say=said.append)
        node = supervisor.watch(add_script(cell, "node", DIES))
        cell.start(node)
        for death in range(2 * CRASH_LOOP.deaths_in_a_row):
            assert ended(node)
            # Every third death comes after a long run: never three quick ones in a row.
            ran_s = CRASH_LOOP.quick_death_s + 1.0 if death % 3 == 2 else 0.0
            supervisor.check(now=node.started_at + ran_s)
    assert len(said) == 2 * CRASH_LOOP.deaths_in_a_row


def test_cell_policy_pauses_a_crash_looping_node_and_starts_it_again(tmp_path):
    said: list[str] = []
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, CELL_POLICY, say=said.append)
        node = supervisor.watch(add_script(cell, "robot_bridge", DIES))
        cell.start(node)
        for _ in range(CRASH_LOOP.deaths_in_a_row - 1):
            assert ended(node)
            supervisor.check()
        assert ended(node)
        died = time.monotonic()
        supervisor.check(now=died)  # the third quick death: a pause before the next start
        pid = pid_of(node)
        supervisor.check(now=died + 1.0)
        assert pid_of(node) == pid and not node.running  # not yet
        supervisor.check(now=died + (CELL_POLICY.crash_loop_pause_s or 0.0))
        assert pid_of(node) != pid  # started again after the pause
    assert said[:2] == ["warning: robot_bridge exited with code 7; starting it again"] * 2
    assert said[2] == ("warning: robot_bridge exited with code 7; starting it again in 5 s (it "
                       f"keeps dying at start; see {tmp_path / 'logs' / 'robot_bridge.log'})")
    assert len(said) == 3  # the pause is announced once


def test_fatal_and_tolerated_nodes(tmp_path):
    said: list[str] = []
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, CAMPAIGN_POLICY, say=said.append)
        optional = supervisor.watch(add_script(cell, "predictor", DIES), OnExit.TOLERATE)
        cell.start(optional)
        assert ended(optional)
        supervisor.check()
        supervisor.check()
        assert said == [f"warning: predictor exited with code 7 (see {optional.log_file}); the "
                        "campaign goes on without it"]  # once, and not restarted
        required = supervisor.watch(add_script(cell, "needed", DIES), OnExit.FATAL)
        cell.start(required)
        assert ended(required)
        with pytest.raises(CellProcessError, match="needed exited with code 7"):
            supervisor.check()


def _stopping_child(events: Path, name: str, linger_s: float) -> str:
    """A child that notes its SIGINT and its exit in ``events`` (lingering ``linger_s``)."""
    return (
        "import signal, sys, time\n"
        f"def note(text):\n    open({str(events)!r}, 'a').write(text + '\\n')\n"
        "def on_sigint(*_):\n"
        f"    note('{name} got SIGINT'); time.sleep({linger_s}); note('{name} exits')\n"
        "    sys.exit(0)\n"
        "signal.signal(signal.SIGINT, on_sigint)\n"
        f"note('{name} ready')\n"
        "while True:\n    time.sleep(0.05)\n")


def test_stop_order_the_recorder_gets_sigint_after_the_others_ended(tmp_path):
    events = tmp_path / "events.txt"
    with LocalCell(tmp_path) as cell:
        supervisor = Supervisor(cell, CAMPAIGN_POLICY, say=print)
        recorder = supervisor.watch(add_script(cell, "recorder",
                                               _stopping_child(events, "recorder", 0.0)),
                                    stop_last=True)
        bridges = [supervisor.watch(add_script(cell, f"bridge{i}",
                                               _stopping_child(events, f"bridge{i}", 0.3)))
                   for i in (1, 2)]
        for process in (recorder, *bridges):
            cell.start(process)
        assert wait_until(lambda: events.exists()
                          and events.read_text().count("ready") == 3, 30.0)
        codes = supervisor.stop()
    assert codes == {"recorder": 0, "bridge1": 0, "bridge2": 0}
    lines = events.read_text().splitlines()[3:]
    assert sorted(lines[:4]) == sorted(["bridge1 got SIGINT", "bridge1 exits",
                                        "bridge2 got SIGINT", "bridge2 exits"])
    assert lines[4:] == ["recorder got SIGINT", "recorder exits"]


def test_stop_is_also_the_end_of_the_with_block_and_safe_twice(tmp_path):
    with LocalCell(tmp_path) as cell, Supervisor(cell, CAMPAIGN_POLICY, say=print) as supervisor:
        sleeper = supervisor.watch(add_script(cell, "sleeper", "import time; time.sleep(600)"))
        cell.start(sleeper)
        assert sleeper.running
    assert sleeper.returncode is not None
    assert supervisor.stop() == {"sleeper": sleeper.returncode}


def test_exit_codes_keep_their_numbers():
    from pegimp_ros.nodes.trial_scheduler import EXIT_NOT_RUN

    assert {code.name: int(code) for code in ExitCode} == {
        "OK": 0, "FAILED": 1, "USAGE": 2, "TRIALS_LEFT": 3, "INTERRUPTED": 130,
        "CONFIGURATION": 78}
    assert ExitCode.TRIALS_LEFT == EXIT_NOT_RUN
