"""``pegimp campaign --fri``: fri_monitor + fake FRI controller per cell, recorded in the bag.

The bag is read back with rosbags (independent of the project's own bag reader).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosutil import wait_until

pytestmark = pytest.mark.slow

JOINTS = [f"lbr_A{i}" for i in range(1, 8)]
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _free_udp_ports(count: int) -> int:
    """A base port with ``count`` consecutive free UDP ports."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        if base + count > 65535:
            continue
        try:
            holders = []
            for port in range(base, base + count):
                holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                holders.append(holder)
                holder.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for holder in holders:
                holder.close()
    raise RuntimeError("no free UDP port range")


def _campaign(out: Path, port: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", "campaign", "--peg", "square",
            "--design", "uniform", "--out", str(out), "--no-progress", "--no-predictor",
            "--seed", "3", "--fri", "--fri-port", str(port), *extra]


def _read_bag(bag: Path) -> dict[str, list]:
    topics: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            topics.setdefault(connection.topic, []).append((timestamp, message))
    return topics


def _run_with_bag(out: Path, port: int, *extra: str
                  ) -> tuple[subprocess.CompletedProcess[str], dict[str, list]]:
    """Run a FRI campaign that must succeed; its output and its bag's messages by topic."""
    done = subprocess.run(_campaign(out, port, *extra), capture_output=True, text=True,
                          timeout=300, env=ENV)
    assert done.returncode == 0, done.stderr + done.stdout
    return done, _read_bag(out / "bag")


def _pids_with(*fragments: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if all(f in command for f in fragments):
                pids.append(int(entry.name))
    return pids


def test_campaign_fri_records_joint_motion_in_step_with_the_trials(tmp_path: Path) -> None:
    out = tmp_path / "fri"
    port = _free_udp_ports(1)
    done, topics = _run_with_bag(out, port, "--count", "3", "--time-scale", "0.1",
                                 "--wrench-rate-hz", "20")
    joints = topics.get("/pegimp/joint_states", [])
    external = topics.get("/pegimp/fri/external_torque", [])
    wrench = topics.get("/pegimp/fri/wrench", [])
    assert joints and external and wrench and topics.get("/pegimp/fri/state"), sorted(topics)
    first = joints[0][1]
    assert list(first.name) == JOINTS and len(first.position) == 7 and len(first.effort) == 7
    # The summary states what the bag holds (counted here by an independent reader).
    assert f"{len(joints)} messages on /pegimp/joint_states" in done.stdout, done.stdout
    # At 5 ms the stream runs at ~200 Hz over the whole campaign (3 trials of ~2.2 s).
    span_s = (joints[-1][0] - joints[0][0]) / 1e9
    assert len(joints) > 100 * span_s > 300, (len(joints), span_s)
    # Joint motion happens during the trials (between each command and its result) and the
    # FRI 2.7 measured wrench presses down while the peg is in contact.
    commands = [t for t, _ in topics["/pegimp/trial_command"]]
    results = [t for t, _ in topics["/pegimp/trial_result"]]
    assert len(commands) == len(results) == 3
    for start, end in zip(commands, results):
        during = [m for t, m in joints if start <= t <= end]
        a4 = [m.position[3] for m in during]
        assert len(during) > 200 and max(a4) - min(a4) > 0.05, (len(during), a4[:3])
        pressed = [m.wrench.force.z for t, m in wrench if start <= t <= end]
        assert max(abs(f) for f in pressed) > 5.0
    # Between trials (after the last result) the arm holds still without contact.
    after = [m for t, m in joints if t > results[-1] + 0.2e9]
    if len(after) > 2:
        assert max(m.position[3] for m in after) - min(m.position[3] for m in after) < 1e-9
    assert all(abs(v) < 1e-9 for _, m in external[-3:] for v in m.effort)
    _check_bag_info_and_trial_plot(out, len(joints))


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=120,
                          env=dict(ENV, MPLBACKEND="Agg"))


def _check_bag_info_and_trial_plot(out: Path, joints: int) -> None:
    info = _cli("bag", "info", str(out / "bag"))
    assert info.returncode == 0, info.stderr
    fri = info.stdout.split("FRI streams:")[1]
    line = next(x for x in fri.splitlines() if x.strip().startswith("/pegimp/joint_states"))
    rate = float(line.split("|")[2].split("Hz")[0])
    assert f"{joints} messages" in line and 150.0 < rate < 230.0, line
    plot = _cli("analyze", str(out), "--trial", "1", "--out", str(out / "trial"))
    assert plot.returncode == 0, plot.stderr
    png = out / "trial" / "trial_1.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    counts = plot.stdout.split(":")[1]
    assert int(counts.split()[0]) > 200, plot.stdout   # external torques within the trial
    missing = _cli("analyze", str(out), "--trial", "99", "--out", str(out / "trial"))
    assert missing.returncode != 0 and "trial 99: no TrialResult" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_campaign_fri_two_cells_one_port_each(tmp_path: Path) -> None:
    out = tmp_path / "fri2"
    port = _free_udp_ports(2)
    done, topics = _run_with_bag(out, port, "--count", "4", "--cells", "2",
                                 "--time-scale", "0.05")
    for cell in ("/cell1", "/cell2"):
        joints = topics.get(f"{cell}/pegimp/joint_states", [])
        assert len(joints) > 100, (cell, sorted(topics))
        assert f"FRI recorded {cell}: {len(joints)} messages" in done.stdout
    assert (out / "logs" / "fake_fri_cell1.log").is_file()
    assert "127.0.0.1:" + str(port + 1) in (out / "logs" / "fri_monitor_cell2.log").read_text()


def test_killed_fri_processes_restart_and_nothing_outlives_the_campaign(tmp_path: Path) -> None:
    out = tmp_path / "fri_kill"
    port = _free_udp_ports(1)
    process = subprocess.Popen(_campaign(out, port, "--count", "6", "--time-scale", "0.1"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=ENV)
    try:
        fake = ("fake-fri", f"--client-port {port} ")
        assert wait_until(lambda: len(_pids_with(*fake)) == 1, 60.0)
        monitor = (str(out / "params" / "fri_monitor.yaml"),)
        assert wait_until(lambda: len(_pids_with(*monitor)) == 1, 60.0)
        assert wait_until(lambda: (out / "results.csv").is_file(), 60.0)
        # The first controller is sending (it waits for the monitor's streams first): killed
        # before that, it leaves no line of its own and the restart could not be told apart.
        log = out / "logs" / "fake_fri.log"
        banner = "fake FRI 2.7 controller"
        assert wait_until(lambda: log.read_text().count(banner) == 1, 60.0)
        (fake_pid,) = _pids_with(*fake)
        os.kill(fake_pid, signal.SIGKILL)
        (monitor_pid,) = _pids_with(*monitor)
        os.kill(monitor_pid, signal.SIGKILL)
        # Both come back (new processes), and the campaign goes on.
        assert wait_until(lambda: _pids_with(*fake) not in ([], [fake_pid]), 30.0)
        assert wait_until(lambda: _pids_with(*monitor) not in ([], [monitor_pid]), 30.0)
        assert wait_until(lambda: log.read_text().count(banner) == 2, 30.0), \
            log.read_text()[-3000:]
        # Then the campaign command itself is SIGKILLed: every child ends with it.
        process.send_signal(signal.SIGKILL)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert wait_until(lambda: not _pids_with(*fake) and not _pids_with(str(out / "params")),
                      20.0), (_pids_with(*fake), _pids_with(str(out / "params")))
    assert "fake_fri exited with code -9; restarting it" in stderr, stderr
    assert "fri_monitor exited with code -9; restarting it" in stderr, stderr


def test_fri_port_in_use_is_a_one_line_error_before_anything_starts(tmp_path: Path) -> None:
    out = tmp_path / "busy"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        done = subprocess.run(_campaign(out, port, "--count", "2"), capture_output=True,
                              text=True, timeout=120, env=ENV)
    assert done.returncode == 2   # a usage error, like other bad campaign options
    assert f"UDP port {port} is in use" in done.stderr and "Traceback" not in done.stderr
    assert not (out / "logs").exists()   # no node was started


def test_bag_holds_every_fri_sample_the_monitor_received(tmp_path: Path) -> None:
    """No sample is lost before the recorder subscribes (or after): the bag's joint states are
    exactly the monitoring messages the monitor received (its last FriState's ``received``)."""
    out = tmp_path / "fri_all"
    port = _free_udp_ports(1)
    _, topics = _run_with_bag(out, port, "--count", "2", "--time-scale", "0.05",
                              "--wrench-rate-hz", "20")
    joints = topics.get("/pegimp/joint_states", [])
    states = topics.get("/pegimp/fri/state", [])
    assert joints and states, sorted(topics)
    received = states[-1][1].received
    print(f"\nbag: {len(joints)} joint states, monitor received {received}")
    assert len(joints) == received, (len(joints), received)
    assert len(topics.get("/pegimp/fri/external_torque", [])) == received
