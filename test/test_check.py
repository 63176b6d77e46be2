"""`pegimp check`: one line per check, every FAIL against a real `pegimp fake-sunrise` with the
fault injected, and `pegimp campaign` stopping with the same line.

Real processes, real sockets (TCP and the FRI UDP port), real DDS on loopback.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sunrise_servers import TEST_SECRET

from pegimp_ros.robot.sunrise import protocol as p

ENV = {k: v for k, v in os.environ.items() if not k.startswith("PEGIMP_SUNRISE_SECRET")}
ENV["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", *args]


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture
def secret_file(tmp_path: Path) -> Path:
    path = tmp_path / "sunrise.secret"
    path.write_text(TEST_SECRET + "\n", encoding="ascii")
    path.chmod(0o600)
    return path


class FakeRobot:
    """A `pegimp fake-sunrise` child process on a free port, once it listens."""

    def __init__(self, secret: Path, *args: str) -> None:
        self.port = free_port()
        self.process = subprocess.Popen(
            cli("fake-sunrise", "--port", str(self.port), "--time-scale", "0", *args),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**ENV, p.SECRET_FILE_ENV: str(secret)})
        assert self.process.stdout is not None
        assert "listening" in self.process.stdout.readline()

    def stop(self) -> str:
        self.process.send_signal(signal.SIGINT)
        _, stderr = self.process.communicate(timeout=20)
        return stderr


@pytest.fixture
def robot(secret_file: Path) -> Iterator[list[FakeRobot]]:
    """Start fake robots with ``robots.append(FakeRobot(...))``; all stopped at the end."""
    robots: list[FakeRobot] = []
    yield robots
    for server in robots:
        server.stop()


def check(port: int, *args: str, secret: Path | None = None,
          timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(ENV)
    if secret is not None:
        env[p.SECRET_FILE_ENV] = str(secret)
    return subprocess.run(cli("check", "--port", str(port), *args), capture_output=True,
                          text=True, timeout=timeout, env=env)


def lines(done: subprocess.CompletedProcess[str], status: str) -> list[str]:
    return [line for line in done.stdout.splitlines() if line.startswith(status + " ")]


def test_a_good_cell_passes_every_check(robot, secret_file, tmp_path):
    fri_port = free_port(socket.SOCK_DGRAM)
    robot.append(FakeRobot(secret_file, "--fri-client-ip", "127.0.0.1", "--fri-port",
                           str(fri_port)))
    done = check(robot[0].port, "--fri", "--fri-port", str(fri_port), "--out",
                 str(tmp_path / "campaign"), "--count", "300", secret=secret_file)
    assert done.returncode == 0, done.stdout + done.stderr
    assert lines(done, "FAIL") == [] and lines(done, "warn") == [], done.stdout
    names = [line.split(":")[0].split(None, 1)[1] for line in lines(done, "ok")]
    assert names == ["secret", "secret file", "robot reach", "handshake", "robot state",
                     "heartbeat", "FRI port", "FRI address", "FRI session", "FRI version",
                     "ROS domain", "ROS discovery", "pegimp_msgs", "output", "disk", "model"]
    out = done.stdout
    assert f"ok   secret: found in the file {secret_file} (${p.SECRET_FILE_ENV})" in out
    assert f"protocol {p.PROTOCOL_VERSION} on both sides, application PegimpFakeSunrise" in out
    assert "ok   heartbeat: 20 pings, round trip p50 " in out
    assert f"the robot sends FRI to 127.0.0.1:{fri_port}, an address of this PC" in out
    assert "ok   FRI session: monitoring_ready, quality " in out
    assert "ok   FRI version: FRI 2.7 datagrams from 127.0.0.1" in out
    assert "the bag of 300 trials needs about" in out and "wrench 200 Hz x" in out
    assert out.rstrip().endswith("the cell is ready")
    assert TEST_SECRET not in out + done.stderr


@pytest.mark.parametrize("fault", ["secret", "version", "closed", "halted", "fri_fail",
                                   "fri_address", "fri_lossy"])
def test_each_fault_fails_its_line(robot, secret_file, tmp_path, fault):
    fri_port = free_port(socket.SOCK_DGRAM)
    fri = ["--fri-client-ip", "127.0.0.1", "--fri-port", str(fri_port)]
    server_args = {"secret": [], "version": ["--protocol-version", "3"], "closed": None,
                   "halted": ["--halted", "collision at joint 4"],
                   "fri_fail": [*fri, "--fri-fail", "no FRI licence"],
                   "fri_address": ["--fri-client-ip", "192.0.2.1", "--fri-port",
                                   str(fri_port)],
                   "fri_lossy": [*fri, "--fri-loss", "0.5"]}[fault]
    port = free_port()
    if server_args is not None:
        robot.append(FakeRobot(secret_file, *server_args))
        port = robot[0].port
    secret = secret_file
    if fault == "secret":
        secret = tmp_path / "wrong.secret"
        secret.write_text("the-wrong-secret-0123456789\n", encoding="ascii")
        secret.chmod(0o644)
    extra = ["--fri", "--fri-port", str(fri_port), "--fri-wait-s", "2"] \
        if fault.startswith("fri") else []
    done = check(port, "--no-predictor", *extra, secret=secret)
    assert done.returncode == 1, done.stdout + done.stderr
    failures = lines(done, "FAIL")
    assert len(failures) == 1, done.stdout
    expected = {
        "secret": f"FAIL handshake: the robot refused the shared secret from the file {secret} "
                  f"(${p.SECRET_FILE_ENV}) (the Sunrise app at 127.0.0.1:{port}",
        "version": f"FAIL handshake: the Sunrise app at 127.0.0.1:{port} refused the "
                   "handshake: version: this server speaks pegimp protocol 3 (this PC speaks "
                   f"protocol {p.PROTOCOL_VERSION}",
        "closed": f"FAIL robot reach: refused: nothing listens on 127.0.0.1:{port} -> start "
                  "the application PegimpTrialApp",
        "halted": f"FAIL robot state: halted: the application at 127.0.0.1:{port} refuses "
                  "every trial since a motion error",
        "fri_fail": "FAIL FRI session: opening the FRI session failed on the robot: FRI "
                    "session could not be opened: no FRI licence -> ",
        "fri_address": f"FAIL FRI address: the robot sends FRI to 192.0.2.1:{fri_port}, and "
                       "192.0.2.1 is not an address of this PC -> set process data "
                       "pegimp_fri_client_ip",
        "fri_lossy": "FAIL FRI session: monitoring_wait, quality poor after 2 s (needs "
                     "monitoring_ready with quality good) -> datagrams are lost or late",
    }[fault]
    assert failures[0].startswith(expected), failures[0]
    assert " -> " in failures[0]  # what to do about it
    if fault == "secret":
        assert lines(done, "warn") == [
            f"warn secret file: {secret} has mode 0644: others on this PC can read the secret "
            f"-> chmod 600 {secret} (as its owner, the cell user)"]
        assert "the-wrong-secret" not in done.stdout + done.stderr
    assert " checks: 1 failed, " in done.stdout.splitlines()[-1]


def test_campaign_stops_with_the_same_line(robot, secret_file, tmp_path):
    robot.append(FakeRobot(secret_file, "--protocol-version", "3"))
    port = robot[0].port
    checked = check(port, "--no-predictor", secret=secret_file)
    [line] = lines(checked, "FAIL")
    out = tmp_path / "stopped"
    done = subprocess.run(
        cli("campaign", "--peg", "square", "--design", "uniform", "--count", "3", "--out",
            str(out), "--no-progress", "--no-predictor", "--backend", "sunrise", "--port",
            str(port)), capture_output=True, text=True, timeout=120,
        env={**ENV, p.SECRET_FILE_ENV: str(secret_file)})
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines() == [line]
    assert not (out / "campaign.yaml").exists() and not (out / "bag").exists()


def test_campaign_warns_of_an_fri_address_not_on_this_pc_and_runs(robot, secret_file, tmp_path):
    fri_port = free_port(socket.SOCK_DGRAM)
    robot.append(FakeRobot(secret_file, "--fri-client-ip", "192.0.2.1", "--fri-port",
                           str(fri_port), "--wrench-rate-hz", "10"))
    out = tmp_path / "runs"
    done = subprocess.run(
        cli("campaign", "--peg", "square", "--design", "uniform", "--count", "1", "--out",
            str(out), "--no-progress", "--no-predictor", "--no-record", "--backend", "sunrise",
            "--port", str(robot[0].port), "--fri", "--fri-port", str(fri_port)),
        capture_output=True, text=True, timeout=180,
        env={**ENV, p.SECRET_FILE_ENV: str(secret_file)})
    assert done.returncode == 0, done.stdout + done.stderr
    assert (f"warn FRI address: the robot sends FRI to 192.0.2.1:{fri_port}, and 192.0.2.1 is "
            "not an address of this PC -> ") in done.stderr, done.stderr
    assert "the campaign runs its trials without FRI data" in done.stderr


def test_sim_backend_skips_the_robot_and_refuses_another_campaign_and_a_full_disk(tmp_path):
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "campaign.yaml").write_text("campaign_id: taken\n")
    done = check(free_port(), "--backend", "sim", "--no-predictor", "--out", str(taken))
    assert "--port is an option of the sunrise backend" in done.stderr
    assert done.returncode == 2
    done = subprocess.run(cli("check", "--backend", "sim", "--no-predictor", "--fri",
                              "--fri-port", str(free_port(socket.SOCK_DGRAM)), "--out",
                              str(taken)), capture_output=True, text=True, timeout=60, env=ENV)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "skip robot: --backend sim: the simulated robot runs in the bridge" in done.stdout
    assert lines(done, "FAIL") == [
        f"FAIL output: {taken} holds another campaign (campaign.yaml present) -> choose a new "
        f"--out, or continue it with `pegimp campaign --resume {taken}`"]
    huge = subprocess.run(cli("check", "--backend", "sim", "--no-predictor", "--out",
                              str(tmp_path / "new"), "--count", str(10**12)),
                          capture_output=True, text=True, timeout=60, env=ENV)
    assert huge.returncode == 1
    [disk] = lines(huge, "FAIL")
    assert disk.startswith("FAIL disk: ") and f"the bag of {10**12} trials needs about" in disk


def test_remote_cells_are_discovered_on_the_ros_graph(ros_context):
    import rclpy

    node = rclpy.create_node("robot_bridge", namespace="/cellcheck1", context=ros_context)
    try:
        done = subprocess.run(cli("check", "--backend", "sim", "--no-predictor",
                                  "--remote-cells", "/cellcheck1,/cellcheck2",
                                  "--discovery-wait-s", "3"),
                              capture_output=True, text=True, timeout=60, env=ENV)
    finally:
        node.destroy_node()
    assert done.returncode == 1, done.stdout + done.stderr
    assert "ok   cell /cellcheck1: its robot_bridge is discovered" in done.stdout
    assert lines(done, "FAIL") == [
        "FAIL cell /cellcheck2: no robot_bridge in /cellcheck2 discovered within 3 s -> start "
        "`pegimp cell --namespace /cellcheck2 ...` on its PC; same ROS_DOMAIN_ID, discovery "
        "range/static peers and open UDP ports (docs/deployment.md)"]


@pytest.mark.parametrize(("design", "count", "repeats"), [("paper", 0, 1), ("paper", 40, 2),
                                                          ("uniform", 30, 3)])
def test_the_bag_estimate_counts_the_planned_trials(design, count, repeats, tmp_path):
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.plan import build_plan
    from pegimp_ros.campaign.preflight import planned_trials

    config = CampaignConfig(campaign_id="c", pegs=("triangle", "square"), design=design,
                            output_dir=str(tmp_path), count=count, repeats=repeats)
    assert planned_trials(config) == len(build_plan(config))


def test_a_missing_pegimp_msgs_names_the_colcon_trap_and_a_bad_domain_fails(tmp_path):
    """A PC where pegimp_msgs was not built (a plain `colcon build`): its import fails."""
    shadow = tmp_path / "site"
    (shadow / "pegimp_msgs").mkdir(parents=True)
    (shadow / "pegimp_msgs" / "__init__.py").write_text("")   # no msg module: not built
    root = str(Path(__file__).resolve().parent.parent)
    done = subprocess.run(cli("check", "--backend", "sim", "--no-predictor"), capture_output=True,
                          text=True, timeout=60,
                          env={**ENV, "PYTHONPATH": f"{shadow}{os.pathsep}{root}",
                               "ROS_DOMAIN_ID": "250"})
    assert done.returncode == 1, done.stdout + done.stderr
    assert lines(done, "FAIL") == [
        "FAIL ROS domain: ROS_DOMAIN_ID=250 is not a usable domain -> export ROS_DOMAIN_ID=N "
        "with N in 0..101, the same on every PC",
        "FAIL pegimp_msgs: not importable (No module named 'pegimp_msgs.msg') -> build both "
        "packages: colcon build --base-paths src/pegimp src/pegimp/pegimp_msgs, then `source "
        "install/setup.bash` (a plain `colcon build` silently skips the nested pegimp_msgs; "
        "docs/deployment.md)"]
