"""fri_monitor, the recorder and ``pegimp fake-fri`` stop on SIGINT however they were started:
also with SIGINT ignored on entry, as for a process started from a background job (``nohup``,
``cmd &`` in a script), where Python installs no SIGINT handler of its own. The recorder then
finishes its bag (read back with rosbags)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosutil import wait_until

REPO = Path(__file__).resolve().parent.parent
PEGIMP = [sys.executable, "-m", "pegimp_ros.cli.main"]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _start(*args: str, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([*PEGIMP, *args], cwd=REPO, preexec_fn=_ignore_sigint,
                            env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                                     PYTHONUNBUFFERED="1"),
                            stdout=log.open("wb"), stderr=subprocess.STDOUT)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_nodes_started_with_sigint_ignored_still_stop_on_sigint(tmp_path: Path) -> None:
    namespace = f"/stop_{os.getpid()}"
    port = _free_udp_port()
    bag = tmp_path / "bag"
    monitor = _start("run", "fri_monitor", "--ros-args", "-p", f"port:={port}", "-r",
                     f"__ns:={namespace}", log=tmp_path / "monitor.log")
    recorder = _start("run", "recorder", "--ros-args", "-p", f"output_dir:={bag}", "-p",
                      "discovery_period_s:=0.2", "-p", f"topics:=['{namespace}/pegimp/**']",
                      log=tmp_path / "recorder.log")
    fake = _start("fake-fri", "--client-port", str(port), "--send-period-ms", "10",
                  log=tmp_path / "fake.log")
    processes = {"fake-fri": fake, "fri_monitor": monitor, "recorder": recorder}
    try:
        assert wait_until(lambda: (tmp_path / "recorder.log").read_text().count(
            f"recording {namespace}/pegimp/") >= 4, 60.0), (tmp_path / "recorder.log").read_text()
        time.sleep(1.0)
        for name, process in processes.items():   # the order a campaign stops them in
            assert process.poll() is None, name
            started = time.monotonic()
            process.send_signal(signal.SIGINT)
            code = process.wait(timeout=15.0)
            print(f"\n{name} (SIGINT ignored on entry) ended {time.monotonic() - started:.2f} s "
                  f"after SIGINT, code {code}")
            assert code == 0, (name, (tmp_path / f"{name}.log"))
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait(10.0)
    assert (bag / "metadata.yaml").is_file()   # finished, not killed
    with AnyReader([bag]) as reader:
        joints = sum(1 for c, _, _ in reader.messages() if c.topic.endswith("joint_states"))
    assert joints > 10
