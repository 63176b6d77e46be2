"""``pegimp fake-sunrise`` as a process: prints its port, serves trials, stops on SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest
from pegimp_ros.robot.sunrise.backend import SunriseBackend


def test_fake_sunrise_command_serves_a_trial_and_stops_cleanly() -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise", "--port", "0",
         "--time-scale", "0", "--seed", "3", "--garbage-every", "500"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        first = process.stdout.readline()
        match = re.fullmatch(r"fake Sunrise server listening on 127\.0\.0\.1:(\d+)\n", first)
        assert match, first
        with SunriseBackend(port=int(match.group(1)), connect_timeout_s=5.0) as backend:
            report = backend.run_trial(TrialRequest(1, "square", ImpedanceParameters(
                350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)))
            assert report.outcome in (Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)
            assert backend.protocol_errors > 0  # the garbage option reached the client
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=20)
        assert process.returncode == 0, err
        assert "served 1 trials (0 invalid" in err
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=10)


def test_fake_sunrise_command_reports_a_busy_port_without_traceback() -> None:
    import socket

    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        done = subprocess.run(
            [sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise", "--port", str(port)],
            capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert f"cannot listen on 127.0.0.1:{port}" in done.stderr
    assert "Traceback" not in done.stderr


def test_fake_sunrise_takes_the_secret_from_a_file_and_refuses_without_one(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import os

    secret = "file-secret-0123456789abcdef"
    secret_file = tmp_path / "secret"
    secret_file.write_text(secret + "\n", encoding="ascii")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PEGIMP_SUNRISE_SECRET", "PEGIMP_SUNRISE_SECRET_FILE")}
    done = subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise",
                           "--port", "0"], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 2 and "no Sunrise secret" in done.stderr
    assert "Traceback" not in done.stderr
    process = subprocess.Popen(
        [sys.executable, "-m", "pegimp_ros.cli.main", "fake-sunrise", "--port", "0",
         "--time-scale", "0", "--secret-file", str(secret_file)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert process.stdout is not None
        match = re.search(r"127\.0\.0\.1:(\d+)", process.stdout.readline())
        assert match
        with SunriseBackend(port=int(match.group(1)), secret_file=str(secret_file)) as backend:
            report = backend.run_trial(TrialRequest(1, "square", ImpedanceParameters(
                350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)))
            assert report.outcome in (Outcome.SUCCESS, Outcome.PARTIAL, Outcome.FAILURE)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=20)
        assert secret not in err
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=10)
