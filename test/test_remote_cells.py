"""Cells on other PCs: `pegimp cell` beside `pegimp campaign --remote-cells` (loopback DDS).

The lab half waits for the named bridges (CampaignStatus lists them as waiting), dispatches
to each as it appears and completes exactly once; `pegimp cell` restarts a killed bridge and
leaves nothing behind on SIGTERM. The clock and presence bookkeeping is tested without DDS.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosutil import Collector, Spinner, pids_of, wait_until

from pegimp_msgs.msg import CampaignStatus
from pegimp_ros.campaign.notices import NoticeKind
from pegimp_ros.campaign.remote import CellPresence, ClockSkew
from pegimp_ros.campaign.store import RESULTS_FILE, read_results
from pegimp_ros.nodes.common import LATCHED_QOS
from pegimp_ros.records.runs import read_runs

ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def pegimp(*args: str) -> list[str]:
    return [sys.executable, "-m", "pegimp_ros.cli.main", *args]


def stop(process: subprocess.Popen[str]) -> tuple[str, str]:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        return process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


# --- without DDS -------------------------------------------------------------------------------
def test_clock_skew_warns_for_a_cell_ahead_or_behind_and_not_for_delays():
    skew = ClockSkew(warn_s=0.5)
    lines = [skew.add("/cell1", 100.0 + i + 2.0, 100.0 + i + 0.01) for i in range(5)]
    assert any("ahead of" in line for line in lines)  # stamps 2 s in the future
    assert abs(skew.offset("/cell1") - 1.99) < 1e-6
    # A burst of queued messages after a network cut: late, but the fresh ones are on time.
    lines = [skew.add("/cell2", 200.0 + i, 200.0 + i + 0.01) for i in range(3)]
    lines += [skew.add("/cell2", 200.0 + i, 230.0) for i in range(10)]
    assert not any(lines)
    lines = [skew.add("/cell3", 300.0 + i, 300.0 + i + 1.5) for i in range(5)]
    assert any("behind" in line for line in lines)
    assert ClockSkew(warn_s=0.0).add("/cell1", 1.0, 100.0) == ""


def test_presence_reports_found_gone_and_back():
    presence = CellPresence(("/cell1", "/cell2"))
    assert presence.absent() == ["/cell1", "/cell2"]
    (found,) = presence.update({"/cell1"}, 0.0)
    assert (found.kind, found.cell) == (NoticeKind.BRIDGE_FOUND, "/cell1")
    assert found.text() == "cell /cell1: robot bridge found; it gets trials"
    (gone,) = presence.update(set(), 1.0)
    assert gone.kind is NoticeKind.BRIDGE_GONE
    assert gone.text() == ("cell /cell1: robot bridge gone (cell PC down or network cut); "
                           "waiting for it")
    assert presence.reason("/cell1").startswith("robot bridge gone")
    assert presence.reason("/cell2") == "waiting for its robot bridge"
    (back,) = presence.update({"/cell1"}, 2.0)
    assert back.kind is NoticeKind.BRIDGE_BACK
    assert back.text() == "cell /cell1: robot bridge back; it gets trials"


def test_result_held_across_a_partition_counts_once_and_a_replaced_bridge_frees_its_cell(
        tmp_path):
    """A cell cut off past the result timeout: its trial runs again on the other cell; the
    result its bridge kept arrives later and is a late duplicate, counted once."""
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.plan import build_plan
    from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun, flight_timeout
    from pegimp_ros.campaign.store import CampaignStore
    from pegimp_ros.core.outcome import Outcome

    cfg = CampaignConfig(campaign_id="cut", pegs=("square",), design="uniform", count=4,
                         output_dir=str(tmp_path / "cut"), seed=4)
    now = [0.0]
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("/a", "/b"), 1.0, 2, clock=lambda: now[0])
        first = {d.cell: d for d in run.next_dispatches_for(("/a", "/b"))}
        run.on_result("/b", AttemptResult(first["/b"].trial.trial_id, 1, Outcome.FAILURE))
        now[0] += flight_timeout(1.0) + 0.1  # /a is cut off: its attempt times out
        run.on_tick()
        assert not run.in_flight("/a")
        (retry,) = run.next_dispatches_for(("/b",))
        cut_off = first["/a"].trial.trial_id
        assert retry.trial.trial_id == cut_off and retry.attempt == 2
        run.on_result("/b", AttemptResult(cut_off, 2, Outcome.PARTIAL))
        assert run.is_late_duplicate("/a", cut_off, 1)  # kept by /a's bridge, arrives late
        assert run.on_result("/a", AttemptResult(cut_off, 1, Outcome.PARTIAL)) is None
        assert [row.outcome for row in store.finished.values()].count("PARTIAL") == 1
        (sent,) = run.next_dispatches_for(("/a",))
        run.abandon("/a", "bridge replaced")  # the cell PC restarted: no result will come
        assert not run.in_flight("/a") and sent.trial.trial_id not in store.finished
        now[0] += 60.0
        (again,) = run.next_dispatches_for(("/a",))
        assert again.trial.trial_id == sent.trial.trial_id and again.attempt == 2


def test_bad_remote_cells_are_one_line_errors(tmp_path):
    for value, message in (("cell1", "not a namespace list"), ("/a,/a", "named twice")):
        run = subprocess.run(pegimp("campaign", "--peg", "square", "--design", "uniform",
                                    "--count", "3", "--out", str(tmp_path / "x"),
                                    "--remote-cells", value),
                             capture_output=True, text=True, timeout=60, env=ENV)
        assert run.returncode == 2 and message in run.stderr, run.stderr
    run = subprocess.run(pegimp("cell", "--namespace", "cell1"), capture_output=True,
                         text=True, timeout=60, env=ENV)
    assert run.returncode == 2 and "--namespace must look like /cell1" in run.stderr


# --- real processes ------------------------------------------------------------------------------
def cell_command(namespace: str, log_dir: Path) -> list[str]:
    return pegimp("cell", "--namespace", namespace, "--backend", "sim", "--time-scale", "0.02",
                  "--wrench-rate-hz", "10", "--seed", "5", "--log-dir", str(log_dir))


@pytest.mark.slow
def test_campaign_waits_for_remote_cells_and_uses_each_as_it_appears(tmp_path, ros_context):
    out = tmp_path / "remote"
    campaign = subprocess.Popen(
        pegimp("campaign", "--peg", "square", "--design", "uniform", "--count", "60",
               "--seed", "5", "--out", str(out), "--no-progress", "--no-predictor",
               "--remote-cells", "/rc1,/rc2", "--trial-timeout", "5"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    cells: list[subprocess.Popen[str]] = []
    import rclpy

    watcher = rclpy.create_node("remote_cells_watcher", context=ros_context)
    statuses = Collector(watcher, CampaignStatus, "/pegimp/campaign_status", LATCHED_QOS)
    try:
        with Spinner(ros_context, watcher):
            assert statuses.wait_for(lambda m: any(
                set(s.waiting_cells) == {"/rc1", "/rc2"} for s in m), 60.0)
            assert not out.joinpath(RESULTS_FILE).exists() or not read_results(out / RESULTS_FILE)
            cells.append(subprocess.Popen(cell_command("/rc1", tmp_path / "rc1"),
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True, env=ENV))
            assert wait_until(lambda: out.joinpath(RESULTS_FILE).exists()
                              and len(read_results(out / RESULTS_FILE)) >= 3, 90.0)
            assert {r.cell for r in read_results(out / RESULTS_FILE).values()} == {"/rc1"}
            assert statuses.wait_for(lambda m: m[-1].waiting_cells == ["/rc2"], 10.0)
            _publish_skewed_diagnostics(watcher, "/rc2", ahead_s=3.0)
            cells.append(subprocess.Popen(cell_command("/rc2", tmp_path / "rc2"),
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True, env=ENV))
            stdout, stderr = campaign.communicate(timeout=180)
    finally:
        outputs = [stop(cell) for cell in cells]
        if campaign.poll() is None:
            campaign.kill()
            campaign.wait()
    assert campaign.returncode == 0, stderr
    rows = read_results(out / RESULTS_FILE)
    assert sorted(rows) == list(range(60))
    assert {row.cell for row in rows.values()} == {"/rc1", "/rc2"}
    assert "bag check: every trial of this run is in the bag" in stdout
    log = (out / "logs" / "trial_scheduler.log").read_text()
    assert "cell /rc1: robot bridge found" in log and "cell /rc2: robot bridge found" in log
    assert "cell /rc2: its clock is about 3.0" in log and "s ahead of this PC's" in log
    assert "cell /rc1: its clock" not in log  # its real stamps agree with this PC's clock
    assert all("stopped" in out_text for out_text, _ in outputs)
    assert pids_of(str(tmp_path)) == []
    # What ran names each cell PC's host, as its bridge reported it.
    (run,) = read_runs(out)
    assert run["backend"] == "on the cell PCs (pegimp cell)"
    assert run["cells"] == {cell: {"host": socket.gethostname()} for cell in ("/rc1", "/rc2")}


def _publish_skewed_diagnostics(node, cell: str, ahead_s: float) -> None:
    """/diagnostics as the cell's bridge sends them, stamped by a clock ``ahead_s`` ahead."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.time import Time

    publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    # The scheduler and the recorder listen to /diagnostics.
    wait_until(lambda: publisher.get_subscription_count() >= 2, 10.0)
    for _ in range(20):
        now = node.get_clock().now().nanoseconds
        array = DiagnosticArray(status=[DiagnosticStatus(name=f"{cell}/robot_bridge: robot "
                                                              "connection")])
        array.header.stamp = Time(nanoseconds=now + int(ahead_s * 1e9)).to_msg()
        publisher.publish(array)
        time.sleep(0.1)
    node.destroy_publisher(publisher)


@pytest.mark.slow
def test_cell_restarts_its_killed_bridge_and_stops_everything_on_sigterm(tmp_path):
    cell = subprocess.Popen(cell_command("/rk1", tmp_path / "rk1") + ["--fri", "--fri-port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    params = str(tmp_path / "rk1" / "params" / "robot_bridge.yaml")
    fri = str(tmp_path / "rk1" / "params" / "fri_monitor.yaml")
    try:
        assert wait_until(lambda: len(pids_of(params)) == 1, 30.0)
        assert wait_until(lambda: len(pids_of(fri)) == 1, 30.0)  # --fri: the FRI monitor too
        (first,) = pids_of(params)
        os.kill(first, signal.SIGKILL)
        assert wait_until(lambda: len(pids_of(params)) == 1 and pids_of(params) != [first], 30.0)
        time.sleep(1.0)
    finally:
        stdout, stderr = stop(cell)
    assert cell.returncode == 0, stderr
    assert "robot_bridge exited with code -9; starting it again" in stdout
    assert pids_of(str(tmp_path)) == []


@pytest.mark.slow
def test_remote_bridge_that_keeps_no_results_still_runs_with_a_warning(tmp_path):
    """A bridge started without result_history (volatile results) is used too: the scheduler
    subscribes to it as it offers, and says what is lost that way."""
    out = tmp_path / "volatile"
    bridge = subprocess.Popen(
        pegimp("run", "robot_bridge", "--ros-args", "-r", "__ns:=/rv1", "-p", "backend:=sim",
               "-p", "time_scale:=0.01", "-p", "wrench_rate_hz:=10.0"),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    try:
        run = subprocess.run(
            pegimp("campaign", "--peg", "square", "--design", "uniform", "--count", "8",
                   "--out", str(out), "--no-progress", "--no-predictor",
                   "--remote-cells", "/rv1", "--trial-timeout", "5"),
            capture_output=True, text=True, timeout=180, env=ENV)
    finally:
        stop(bridge)  # type: ignore[arg-type]
    assert run.returncode == 0, run.stderr
    assert sorted(read_results(out / RESULTS_FILE)) == list(range(8))
    assert "its bridge keeps no results" in (out / "logs" / "trial_scheduler.log").read_text()
