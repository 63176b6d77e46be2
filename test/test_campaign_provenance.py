"""What ran, recorded with the data: ``campaign.yaml`` ``runs``, the bags' custom_data, the report.

Real ``pegimp campaign`` runs (sim backend, ``--time-scale 0`` where timing does not matter,
a ``pegimp fake-sunrise`` server over a real socket), read back with independent readers:
plain YAML, rosbags, and the mcap library for the MCAP files' ``rosbag2`` record.
"""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosutil import pids_of, wait_until

from pegimp_ros.campaign.provenance import NOT_A_CHECKOUT, git_state, software
from pegimp_ros.records.campaign_dir import RESULTS_FILE
from pegimp_ros.records.runs import ENDED_WITHOUT_RECORD
from pegimp_ros.robot.sunrise import protocol as p

ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
SHIPPED_MODEL = Path(__file__).resolve().parent.parent / "pegimp_ros" / "models" / \
    "pegimp_feasibility"
REPO = Path(__file__).resolve().parent.parent


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", *args]


def run_cli(*args: str, env: dict[str, str] | None = None,
            timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout,
                          env=ENV if env is None else env)


def campaign(out: Path, *extra: str) -> list[str]:
    return ["campaign", "--peg", "square", "--design", "uniform", "--seed", "3", "--out",
            str(out), "--no-progress", *extra]


def runs(out: Path) -> list[dict]:
    return yaml.safe_load((out / "campaign.yaml").read_text()).get("runs", [])


def custom_data(bag: Path) -> dict[str, str]:
    """metadata.yaml's custom_data as rosbags reads it (after it read every message)."""
    with Reader(bag) as reader:
        assert sum(1 for _ in reader.messages()) == reader.message_count > 0
        return dict(reader.storage.metadata.custom or {})


def mcap_custom_data(bag: Path) -> dict[str, str]:
    """custom_data of the ``rosbag2`` metadata record in the bag's first MCAP file."""
    with open(bag / f"{bag.name}_0.mcap", "rb") as stream:
        records = [m for m in make_reader(stream).iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 1
    information = yaml.safe_load(records[0].metadata["serialized_metadata"])
    return dict(information["custom_data"] or {})


def result_count(out: Path) -> int:
    path = out / RESULTS_FILE
    return len(path.read_text().splitlines()) - 1 if path.exists() else 0


def tree_sha256(directory: Path) -> str:
    """The model directory's sha256 as docs/campaigns.md defines it, computed here anew."""
    digest = hashlib.sha256()
    for path in sorted(f for f in directory.rglob("*") if f.is_file()):
        content = hashlib.sha256(path.read_bytes()).hexdigest()
        digest.update(f"{path.relative_to(directory).as_posix()}\0{content}\n".encode())
    return digest.hexdigest()


# --- the software --------------------------------------------------------------------------------

def test_the_software_is_this_checkout_or_not_a_checkout(tmp_path):
    here = software(REPO)
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    status = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain",
                             "--untracked-files=no"], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert here["commit"] == commit and here["dirty"] is bool(status)
    assert here["pegimp"] == "0.1.0"
    # A directory inside no checkout, and one inside another repository, are no checkout.
    assert git_state(tmp_path) == {"git": NOT_A_CHECKOUT}
    other = tmp_path / "other"
    subprocess.run(["git", "init", "-q", str(other)], check=True)
    subprocess.run(["git", "-C", str(other), "-c", "user.name=t", "-c", "user.email=t@t",
                    "commit", "-q", "--allow-empty", "-m", "x"], check=True)
    (other / "inner").mkdir()
    assert git_state(tmp_path / "other" / "inner") == {"git": NOT_A_CHECKOUT}


def test_no_git_command_or_a_git_that_hangs_is_said_not_waited_for(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    assert git_state(REPO) == {"git": f"{NOT_A_CHECKOUT} (no git command)"}
    hanging = tmp_path / "hanging"
    hanging.mkdir()
    (hanging / "git").write_text("#!/bin/sh\nexec /bin/sleep 30\n")
    (hanging / "git").chmod(0o755)
    monkeypatch.setenv("PATH", str(hanging))
    assert git_state(REPO, timeout_s=0.5) == {"git": "unknown (git did not answer within 0.5 s)"}


# --- a bag's custom_data ------------------------------------------------------------------------

def test_custom_data_is_added_to_a_finished_bag_and_everything_else_is_kept(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from pegimp_ros.bag.errors import BagError
    from pegimp_ros.bag.metadata import update_custom_data
    from pegimp_ros.bag.writer import BagWriter

    bag = tmp_path / "bag"
    with BagWriter(bag, custom_data={"recorded.by": "hand"}) as writer:
        writer.add_topic("/pegimp/note", "std_msgs/msg/String")
        writer.write("/pegimp/note", serialize_message(String(data="x")), 1_000, 1_000)
    before = yaml.safe_load((bag / "metadata.yaml").read_text())
    update_custom_data(bag, {"pegimp.run": "1", "pegimp.end": "completed"})
    after = yaml.safe_load((bag / "metadata.yaml").read_text())
    information = after["rosbag2_bagfile_information"]
    assert information["version"] == 9
    assert information.pop("custom_data") == {"recorded.by": "hand", "pegimp.run": "1",
                                              "pegimp.end": "completed"}
    del before["rosbag2_bagfile_information"]["custom_data"]
    assert after == before
    assert custom_data(bag)["pegimp.end"] == "completed"  # rosbags reads it, and the message
    assert [name for name in tmp_path.rglob("*") if name.suffix == ".tmp"] == []

    older = yaml.safe_load((bag / "metadata.yaml").read_text())
    older["rosbag2_bagfile_information"]["version"] = 5
    (bag / "metadata.yaml").write_text(yaml.safe_dump(older))
    with pytest.raises(BagError, match="custom_data needs version 6"):
        update_custom_data(bag, {"pegimp.run": "2"})


# --- runs through the real command ----------------------------------------------------------------

@pytest.mark.slow
def test_each_run_is_recorded_in_campaign_yaml_its_bag_and_the_report(tmp_path):
    out = tmp_path / "c"
    first = run_cli(*campaign(out, "--count", "6", "--limit", "3"))
    assert first.returncode == 0, first.stderr
    (run,) = runs(out)
    assert run["run"] == 1 and run["resumed"] is False
    assert run["software"] == software(REPO)
    assert run["host"] == socket.gethostname()
    assert (run["design"], run["seed"], run["backend"]) == ("uniform", 3, "sim")
    assert run["backend_options"] == {"time_scale": 0.0, "wrench_rate_hz": 10.0,
                                      "force_limit_n": 55.0}
    assert run["models"] == {"predictor": {"path": str(SHIPPED_MODEL),
                                           "sha256": tree_sha256(SHIPPED_MODEL)}}
    assert run["cells"] == {"/": {"host": socket.gethostname()}}
    assert run["started_at"] <= run["ended_at"]
    assert (run["end"], run["exit_code"]) == ("stopped at --limit 3", 0)

    data = custom_data(out / "bag")
    assert data["pegimp.run"] == "1" and data["pegimp.campaign_id"] == "c"
    assert data["pegimp.end"] == "stopped at --limit 3" and data["pegimp.exit_code"] == "0"
    assert data["pegimp.software.commit"] == str(run["software"]["commit"])
    assert data["pegimp.models.predictor.sha256"] == tree_sha256(SHIPPED_MODEL)
    assert data["pegimp.backend_options.time_scale"] == "0.0"
    # The MCAP file holds what was known when the recorder started: all but the end.
    recorded = mcap_custom_data(out / "bag")
    assert recorded["pegimp.run"] == "1" and recorded["pegimp.started_at"] == run["started_at"]
    assert "pegimp.end" not in recorded

    second = run_cli("campaign", "--resume", str(out), "--no-progress")
    assert second.returncode == 0, second.stderr
    first_run, resumed = runs(out)
    assert first_run == run
    assert resumed["run"] == 2 and resumed["resumed"] is True
    assert (resumed["end"], resumed["exit_code"]) == ("completed", 0)
    assert custom_data(out / "bag_1")["pegimp.run"] == "2"
    assert custom_data(out / "bag")["pegimp.run"] == "1"

    analysed = run_cli("analyze", str(out), "--out", str(tmp_path / "report"), "--no-figures",
                       "--no-progress", "--repetitions", "10")
    assert analysed.returncode == 0, analysed.stderr
    report = (tmp_path / "report" / "report.md").read_text()
    sections = [line for line in report.splitlines() if line.startswith("## ")]
    assert sections[0] == "## What ran"
    what_ran = report.split("## What ran")[1].split("\n## ")[0]
    assert "2 runs of `pegimp campaign`" in what_ran
    assert f"**run 1**: {run['started_at']} to {run['ended_at']}, stopped at --limit 3" \
        in what_ran
    assert f"**run 2**: {resumed['started_at']} to {resumed['ended_at']}, completed" in what_ran
    assert f"commit {str(run['software']['commit'])[:12]}" in what_ran
    assert f"sha256 {tree_sha256(SHIPPED_MODEL)}" in what_ran


@pytest.mark.slow
def test_a_campaign_yaml_without_runs_resumes_and_gets_them(tmp_path):
    out = tmp_path / "older"
    assert run_cli(*campaign(out, "--count", "4", "--limit", "2", "--no-predictor",
                             "--no-record")).returncode == 0
    document = yaml.safe_load((out / "campaign.yaml").read_text())
    del document["runs"]  # as campaign.yaml was written before runs were recorded
    (out / "campaign.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
    resumed = run_cli("campaign", "--resume", str(out), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    (run,) = runs(out)
    assert run["run"] == 1 and run["resumed"] is True and run["end"] == "completed"
    assert result_count(out) == 4


@pytest.mark.slow
def test_ctrl_c_is_recorded_as_interrupted_and_a_killed_run_as_ended_without_record(tmp_path):
    out = tmp_path / "stopped"
    base = campaign(out, "--count", "40", "--no-predictor", "--time-scale", "0.02")
    process = subprocess.Popen(cli(*base), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env=ENV)
    try:
        assert wait_until(lambda: result_count(out) >= 2, 90.0)
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130
    (interrupted,) = runs(out)
    assert (interrupted["end"], interrupted["exit_code"]) == ("interrupted (Ctrl-C or SIGTERM)",
                                                              130)
    assert custom_data(out / "bag")["pegimp.end"] == "interrupted (Ctrl-C or SIGTERM)"

    before = result_count(out)
    killed = subprocess.Popen(cli("campaign", "--resume", str(out), "--no-progress"),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        assert wait_until(lambda: len(runs(out)) == 2 and result_count(out) > before, 90.0)
        killed.send_signal(signal.SIGKILL)
        killed.wait(timeout=10)
    finally:
        if killed.poll() is None:
            killed.kill()
            killed.wait()
    assert wait_until(lambda: not pids_of(str(out / "params")), 30.0)
    assert "end" not in runs(out)[1]  # killed: nothing could write its end
    finished = run_cli("campaign", "--resume", str(out), "--no-progress", "--time-scale", "0")
    assert finished.returncode == 0, finished.stderr
    first, second, third = runs(out)
    assert first == interrupted
    assert second["end"] == ENDED_WITHOUT_RECORD and "ended_at" not in second
    assert (third["run"], third["end"], third["exit_code"]) == (3, "completed", 0)
    assert third["backend_options"]["time_scale"] == 0.0
    assert result_count(out) == 40


# --- the robot application and the secret -------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _text_files(directory: Path) -> dict[Path, str]:
    texts = {}
    for path in directory.rglob("*"):
        if path.is_file() and path.suffix != ".mcap":
            texts[path] = path.read_bytes().decode("utf-8", errors="replace")
    return texts


def _mcap_payloads(directory: Path) -> list[bytes]:
    """Every message and metadata value of every MCAP file under ``directory``, decompressed."""
    payloads: list[bytes] = []
    for path in directory.rglob("*.mcap"):
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            payloads += [message.data for _, _, message in reader.iter_messages()]
            payloads += [str(m.metadata).encode() for m in reader.iter_metadata()]
    return payloads


@pytest.mark.slow
@pytest.mark.parametrize("source", ["file", "environment"])
def test_a_sunrise_run_records_the_robot_application_and_never_the_secret(tmp_path, source):
    secret = f"provenance-{source}-secret-5f1c9a7e"
    port = _free_port()
    env = {k: v for k, v in ENV.items() if not k.startswith("PEGIMP_SUNRISE_SECRET")}
    server = subprocess.Popen(cli("fake-sunrise", "--port", str(port), "--time-scale", "0"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env={**env, "PEGIMP_SUNRISE_SECRET": secret})
    out = tmp_path / "robot"
    try:
        assert server.stdout is not None and "listening" in server.stdout.readline()
        if source == "file":
            secret_file = tmp_path / "pc.secret"
            secret_file.write_text(secret + "\n")
            extra, run_env = ["--secret-file", str(secret_file)], env
        else:
            extra, run_env = [], {**env, "PEGIMP_SUNRISE_SECRET": secret}
        done = run_cli(*campaign(out, "--count", "3", "--no-predictor", "--backend", "sunrise",
                                 "--port", str(port), *extra), env=run_env)
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=20)
    assert done.returncode == 0, done.stderr
    (run,) = runs(out)
    assert run["cells"]["/"] == {"host": socket.gethostname(),
                                 "robot_application": "PegimpFakeSunrise",
                                 "robot_protocol_version": str(p.PROTOCOL_VERSION)}
    assert run["backend"] == "sunrise" and run["backend_options"]["port"] == port
    data = custom_data(out / "bag")
    assert data["pegimp.cells./.robot_application"] == "PegimpFakeSunrise"
    assert data["pegimp.cells./.robot_protocol_version"] == str(p.PROTOCOL_VERSION)
    report_dir = tmp_path / "report"
    assert run_cli("analyze", str(out), "--out", str(report_dir), "--no-figures",
                   "--no-progress", "--repetitions", "10").returncode == 0
    assert "robot_application PegimpFakeSunrise" in (report_dir / "report.md").read_text()

    texts = {**_text_files(out), **_text_files(report_dir)}
    assert out / "campaign.yaml" in texts and out / "bag" / "metadata.yaml" in texts
    assert [path for path, text in texts.items() if secret in text] == []
    assert [data for data in _mcap_payloads(out) if secret.encode() in data] == []
    assert all(secret not in value for value in data.values())


# --- FRI ------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_an_fri_run_records_the_fri_version_and_send_period(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "fri"
    done = run_cli(*campaign(out, "--count", "3", "--no-predictor", "--fri", "--fri-port",
                             str(port), "--fri-version", "2.5", "--fri-send-period-ms", "10"))
    assert done.returncode == 0, done.stderr
    (run,) = runs(out)
    assert run["cells"]["/"]["fri_version"] == "2.5"
    assert run["cells"]["/"]["fri_send_period_ms"] == "10"
    assert custom_data(out / "bag")["pegimp.cells./.fri_version"] == "2.5"
