"""The robot application on the paths the real Sunrise API takes, which the dry run and the stubs
must model the same way: an interrupt arrives as Sunrise's unchecked exception, a failed motion
container says so before its error handler runs, a motion error halts the trials, every spelling
of the wildcard address is refused, a missing secret or frame is one line, a project without the
FRI option builds, and the stubs refuse what the real API refuses.

The Java parts run in child JVMs against ``sunrise/stubs`` (and, for a few scenarios, the test
doubles of ``test/java/pegimp/sunrise/ApiHarness.java``). What only a controller can confirm is
listed in sunrise/README.md.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from sunrise_servers import (
    HAVE_JAVA,
    SOURCES,
    SUNRISE,
    TEST_SECRET,
    JavaServer,
    LineClient,
    ServerOptions,
    run_line,
    wait_until,
)

HARNESS = sorted((Path(__file__).resolve().parent / "java").rglob("*.java"))
STEPS = ("ptp", "approach", "contact", "align", "insert", "hold")

pytestmark = pytest.mark.skipif(not HAVE_JAVA, reason="javac/java not found: a JDK (17 or "
                                                      "newer) is needed to compile sunrise/")


def _javac(out: Path, sources: list[Path], stubs: Path = SUNRISE / "stubs") -> \
        subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["javac", "--release", "7", "-Xlint:all,-options", "-Werror", "-encoding", "US-ASCII",
         "-d", str(out), "-sourcepath", str(stubs), *map(str, sources)],
        capture_output=True, text=True, timeout=240)


@pytest.fixture(scope="module")
def classes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """sunrise/src and the test doubles, compiled against the stubs."""
    out = tmp_path_factory.mktemp("sunrise-harness")
    done = _javac(out, [*SOURCES, *HARNESS])
    assert done.returncode == 0, done.stderr
    return out


def _harness(classes: Path, *args: str) -> list[str]:
    done = subprocess.run(["java", "-cp", str(classes), "pegimp.sunrise.ApiHarness", *args],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def _dry_run(classes: Path, *args: str, env: dict[str, str] | None = None) -> \
        subprocess.CompletedProcess[str]:
    """The dry run started with ``args`` that is expected to refuse to start."""
    environment = {k: v for k, v in os.environ.items()
                   if k not in ("PEGIMP_SUNRISE_SECRET", "PEGIMP_SUNRISE_SECRET_FILE")}
    environment.update(env if env is not None else {"PEGIMP_SUNRISE_SECRET": TEST_SECRET})
    return subprocess.run(["java", "-cp", str(classes), "pegimp.sunrise.DryRunExecutor",
                           "--port", "0", *args], capture_output=True, text=True, timeout=20,
                          env=environment)


def _one_line_refusal(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pegimp dry run: "), done.stderr
    assert "Exception" not in lines[0] and "listening" not in done.stdout
    return lines[0]


def _trial(classes: Path, *extra: str, time_scale: float = 0.0) -> str:
    """One dry-run trial with the fault options ``extra``; its RESULT line."""
    server = JavaServer(classes, ServerOptions(duration_s=1.0, time_scale=time_scale),
                        extra=extra)
    try:
        with LineClient(server.port) as client:
            assert client.hello().startswith("WELCOME ")
            client.send(run_line(1))
            answer = client.line()
            assert answer == "ACCEPTED 1 1", answer
            while True:
                line = client.line(timeout_s=30.0)
                assert line is not None
                if not line.startswith("W "):
                    return line
    finally:
        server.stop()


# --- 1. an interrupt while a motion is queued -----------------------------------------------------
@pytest.mark.parametrize(("step", "time_scale"), [
    *((step, scale) for step in STEPS for scale in (0.0, 0.2)),
    ("pause", 0.2),   # the contact pause is a real sleep: it runs once, at a non-zero scale
])
def test_an_interrupt_cancels_the_queued_motion_and_queues_nothing_after_it(
        classes: Path, step: str, time_scale: float) -> None:
    """Sunrise's sleep turns an interrupt into an unchecked exception (the stub does the same,
    and the dry-run arm sleeps through it): the motion is cancelled, no lift is queued."""
    result = _trial(classes, "--interrupt-at", step, time_scale=time_scale)
    fields = result.split(" ")
    assert fields[0] == "RESULT" and fields[2] == "aborted" and fields[8] == "abort", result
    where = "the contact pause" if step == "pause" else step
    assert f"interrupted during {where}" in result, result
    assert "motions left running: none" in result, result
    journal = result.split("dry run: ")[1].split()
    stopped = "contact" if step == "pause" else step
    index = STEPS.index(stopped)
    assert journal[:index + 1] == [*STEPS[:index], stopped + "!"], journal
    lift = journal[index + 1]
    # Nothing new is queued while the thread is interrupted (no lift after the ptp either).
    assert lift == ("lift=0" if step == "ptp" else "lift=skipped"), journal
    assert journal[-1] == "sampler_stopped"


# --- 2. a failed container is failed before its error handler ran ------------------------------
def test_a_failed_container_stops_the_trial_before_the_error_handler_ran(classes: Path) -> None:
    out = dict(line.split(" ", 1) for line in _harness(classes, "container-error"))
    assert out["break"] == "motion_error", out
    assert "align failed: collision detected" in out["detail"], out
    # The insertion is never queued after the failed alignment, and nothing is lifted.
    assert out["queued"] == "[ptp, approach, contact, align]", out
    assert out["journal"] == "ptp approach contact align! lift=skipped sampler_stopped", out


# --- 3. a motion error halts the trials until an operator resumes them --------------------------
def _run_until_result(client: LineClient, rid: int) -> str:
    client.send(run_line(rid, trial=rid))
    while True:
        line = client.line(timeout_s=30.0)
        assert line is not None
        if line.startswith(("RESULT ", "ERROR ")):
            return line


def _state(client: LineClient, rid: int) -> str:
    client.send(f"STATUS {rid}\n".encode())
    while True:
        line = client.line() or ""
        if line.startswith(f"STATUS {rid} "):
            return line.split(" ")[2]


def test_a_motion_error_halts_every_later_trial_until_the_operator_resumes(
        classes: Path) -> None:
    server = JavaServer(classes, ServerOptions(), extra=("--fail-at", "align"))
    try:
        with LineClient(server.port) as client:
            assert " ready " in client.hello()
            first = _run_until_result(client, 1)
            assert first.split(" ")[8] == "motion_error", first
            for rid in (2, 3):
                refused = _run_until_result(client, rid)
                assert refused.startswith(f"ERROR {rid} halted motion error in trial 1: "), \
                    refused
            assert _state(client, 4) == "halted"
        welcome = ""
        def next_client_greeted() -> bool:   # the old session may still be closing: busy
            nonlocal welcome
            with LineClient(server.port) as again:
                welcome = again.hello()
            return welcome.startswith("WELCOME ")
        assert wait_until(next_client_greeted, 10.0, step_s=0.1), welcome
        assert " halted " in welcome, welcome   # also for the next client
    finally:
        server.stop()


def test_the_dry_run_plays_the_operators_resume(classes: Path) -> None:
    server = JavaServer(classes, ServerOptions(),
                        extra=("--fail-at", "align", "--resume-after-s", "0.3"))
    try:
        with LineClient(server.port) as client:
            client.hello()
            assert _run_until_result(client, 1).split(" ")[8] == "motion_error"
            assert wait_until(lambda: _state(client, 2) == "ready", 10.0)
            assert _run_until_result(client, 3).startswith("RESULT 3 aborted")
        assert any("operator resumes" in line for line in server.log), server.log
    finally:
        server.stop()


def test_continuing_after_a_motion_error_is_an_explicit_option(classes: Path) -> None:
    server = JavaServer(classes, ServerOptions(),
                        extra=("--fail-at", "align", "--on-motion-error", "continue"))
    try:
        with LineClient(server.port) as client:
            client.hello()
            assert _run_until_result(client, 1).split(" ")[8] == "motion_error"
            assert _state(client, 2) == "ready"
            assert _run_until_result(client, 3).startswith("RESULT 3 ")
    finally:
        server.stop()


# --- 4. every spelling of the wildcard address is refused -----------------------------------------
@pytest.mark.parametrize("address", ["0.0.0.0", "0", "0.0", "::", "[::]", "::0",
                                     "0:0:0:0:0:0:0:0", "000.000.000.000", "::ffff:0.0.0.0",
                                     "224.0.0.1", "ff02::1", "*", ""])
def test_a_bind_address_that_listens_on_every_interface_is_refused(
        classes: Path, address: str) -> None:
    line = _one_line_refusal(_dry_run(classes, "--bind", address))
    assert "bind address" in line, line


def test_the_resolved_bind_address_is_logged(classes: Path) -> None:
    process = subprocess.Popen(
        ["java", "-cp", str(classes), "pegimp.sunrise.DryRunExecutor", "--port", "0", "--bind",
         "localhost"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert process.stdout is not None
        first = process.stdout.readline()   # the dry run's first line is the listening line
    finally:
        process.kill()
        process.wait(timeout=20)
    assert re.fullmatch(r"pegimp trial server listening on 127\.0\.0\.1:\d+\n", first), first


# --- 5. no or a bad secret: one line, exit 2 --------------------------------------------------
@pytest.mark.parametrize("env", [{}, {"PEGIMP_SUNRISE_SECRET": "short"},
                                 {"PEGIMP_SUNRISE_SECRET_FILE": "/nonexistent/secret"}])
def test_the_dry_run_without_a_usable_secret_says_so_in_one_line(
        classes: Path, env: dict[str, str]) -> None:
    line = _one_line_refusal(_dry_run(classes, env=env))
    assert "secret" in line, line
    assert "short" not in line   # never the value


def test_a_bad_option_is_one_line(classes: Path) -> None:
    assert "unknown option" in _one_line_refusal(_dry_run(classes, "--frobnicate", "1"))
    assert "INSERTION" in _one_line_refusal(_dry_run(classes, "--fail-at", "insertion"))


# --- 6. a project without the FRI option builds -----------------------------------------------
def test_a_project_without_the_fri_option_builds_and_reports_fri_as_error(
        tmp_path: Path) -> None:
    stubs = tmp_path / "stubs"
    shutil.copytree(SUNRISE / "stubs", stubs,
                    ignore=shutil.ignore_patterns("fastRobotInterface"))
    assert not (stubs / "com" / "kuka" / "connectivity" / "fastRobotInterface").exists()
    without_fri = [s for s in SOURCES if s.name != "FriMonitoringSession.java"]
    out = tmp_path / "classes"
    done = _javac(out, [*without_fri, *HARNESS], stubs)
    assert done.returncode == 0, done.stderr
    failed = _harness(out, "fri-missing")
    assert failed[-1].startswith("failed IllegalStateException: FRI monitoring is not built "
                                 "into this application"), failed


# --- 7. missing frames refuse the start ---------------------------------------------------------
@pytest.mark.parametrize("missing, frame", [("target", "/p_ori_fin_des"), ("tcp", "/TCP")])
def test_a_missing_frame_refuses_the_start_naming_it(classes: Path, missing: str,
                                                     frame: str) -> None:
    out = _harness(classes, "frames", missing)
    assert out[-1].startswith(f"refused IllegalStateException: frame {frame} missing"), out


def test_the_motions_move_the_frame_the_limits_are_read_in() -> None:
    text = (SUNRISE / "src" / "pegimp" / "sunrise" / "PegimpTrialApp.java").read_text()
    assert "tcp.moveAsync(motion)" in text and "adapter.moveAsync" not in text
    assert "getDefaultMotionFrame" not in text   # breaks, limits and depth all use /TCP


# --- 8. the stubs refuse what the real API refuses ------------------------------------------------
PROBE = """package probe;
import com.kuka.roboticsAPI.motionModel.*;
import com.kuka.roboticsAPI.motionModel.controlModeModel.*;
import com.kuka.roboticsAPI.deviceModel.*;
import com.kuka.roboticsAPI.geometricModel.*;
import com.kuka.roboticsAPI.applicationModel.*;
import com.kuka.connectivity.fastRobotInterface.*;
import java.util.concurrent.TimeUnit;
public class Probe {
    static void probe(LBR lbr, Tool tool, IApplicationData data, IMotionContainer container,
                      JointImpedanceControlMode mode) {
        %s
    }
}
"""
#: Statements the real 1.15 API refuses (checked with javap) and the old stubs accepted.
REFUSED = {
    "velocity on a position hold": "BasicMotions.positionHold(mode, 1, TimeUnit.SECONDS)"
                                   ".setJointVelocityRel(0.1);",
    "the placeholder type ProcessData": "com.kuka.roboticsAPI.applicationModel.ProcessData p = "
                                        "data.getProcessData(\"x\");",
    "a trial motion moved by the robot's own device type": "Device d = tool;",
}
#: Statements the real API accepts and the old stubs refused.
ACCEPTED = {
    "hasError on the container": "boolean failed = container.hasError();",
    "EndApplication": "ErrorHandlingAction a = ErrorHandlingAction.EndApplication;",
    "an FRI configuration for any device": "FRIConfiguration.createRemoteConfiguration("
                                           "(Device) lbr, \"10.0.0.5\");",
    "LBR is a Robot is a Device": "Robot r = lbr; Device d = r; PhysicalObject o = d;",
    "Tool is a PhysicalObject": "PhysicalObject o = tool; o.moveAsync(BasicMotions.ptp("
                                "new JointPosition(0, 0, 0, 0, 0, 0, 0)));",
    "a frame can be moved": "tool.getFrame(\"/TCP\").moveAsync(BasicMotions.linRel(0, 0, 1, "
                            "World.Current.getRootFrame()));",
    "tryGetFrame": "ObjectFrame f = data.tryGetFrame(\"/p\");",
    "ThreadInterruptedException": "try { com.kuka.common.ThreadUtil.milliSleep(1); } "
                                  "catch (com.kuka.common.ThreadInterruptedException e) { }",
}


def _probe(tmp_path: Path, statement: str) -> subprocess.CompletedProcess[str]:
    source = tmp_path / "probe" / "Probe.java"
    source.parent.mkdir(parents=True, exist_ok=True)
    source.write_text(PROBE % statement)
    return _javac(tmp_path / "out", [source])


@pytest.mark.parametrize("what", sorted(REFUSED))
def test_the_stubs_refuse_what_the_real_api_refuses(tmp_path: Path, what: str) -> None:
    assert _probe(tmp_path, REFUSED[what]).returncode != 0, what


@pytest.mark.parametrize("what", sorted(ACCEPTED))
def test_the_stubs_accept_what_the_real_api_accepts(tmp_path: Path, what: str) -> None:
    done = _probe(tmp_path, ACCEPTED[what])
    assert done.returncode == 0, (what, done.stderr)


def test_the_stubs_stay_free_of_kuka_files() -> None:
    for path in (SUNRISE / "stubs").rglob("*"):
        assert path.suffix in ("", ".java", ".md"), path   # sources only, no jars or classes
        if path.suffix == ".java":
            assert not re.search(r"Copyright.*KUKA", path.read_text(), re.IGNORECASE), path


# --- the sequence's other branches and its limits, in the dry run ---------------------------------
def _fields(result: str) -> tuple[list[str], list[str]]:
    assert result.startswith("RESULT "), result
    return result.split(" "), result.split("dry run: ")[1].split()


@pytest.mark.parametrize("force, stopped", [(80.0, False), (80.1, True)])
def test_the_force_limit_is_above_80_n_not_at_it(classes: Path, force: float,
                                                 stopped: bool) -> None:
    fields, journal = _fields(_trial(classes, "--force-at", "insert", "--force-n", repr(force)))
    if stopped:
        assert fields[2] == "aborted" and fields[8] == "limit_force", fields
        # Stopped half way down the 20 mm insertion: 20 + 2 + 6 + 10 mm moved down, lifted back.
        assert "insert!" in journal and journal[journal.index("insert!") + 1] == "lift=38.0"
    else:
        assert fields[2] != "aborted" and "insert!" not in journal, fields


@pytest.mark.parametrize("step", ["approach", "insert"])
def test_leaving_the_workspace_box_stops_the_motion_and_the_lift(classes: Path,
                                                                step: str) -> None:
    result = _trial(classes, "--drift-at", step)
    fields, journal = _fields(result)
    assert fields[2] == "aborted" and fields[8] == "limit_workspace", result
    assert f"{step}!" in journal, journal
    # The lift starts outside the box too: it is stopped at once by the same limit.
    assert "lift stopped: TCP outside the workspace box" in result, result
    assert "motions left running: none" in result


def test_the_lift_never_exceeds_max_lift_mm(classes: Path) -> None:
    fields, journal = _fields(_trial(classes, "--insert-depth-mm", "150"))
    # 20 + 2 + 6 + 150 mm = 178 mm down, inside the 200 mm box: the lift stops at 175 mm.
    assert "lift=175.0" in journal, journal
    assert fields[2] in ("success", "partial", "failure"), fields


def test_a_short_run_timeout_ends_the_trial_as_timeout(classes: Path) -> None:
    server = JavaServer(classes, ServerOptions(duration_s=1.0))
    try:
        with LineClient(server.port) as client:
            client.hello()
            client.send(run_line(1, timeout_s="0.3"))
            assert client.line() == "ACCEPTED 1 1"
            result = ""
            while not result.startswith("RESULT "):
                result = client.line(timeout_s=30.0) or ""
    finally:
        server.stop()
    fields, journal = _fields(result)
    assert fields[2] == "aborted" and fields[8] == "timeout", result
    assert any(entry.endswith("!") for entry in journal), journal
    assert "motions left running: none" in result


def test_a_failing_lift_is_reported_and_cancelled(classes: Path) -> None:
    result = _trial(classes, "--lift-throws", "true")
    fields, _ = _fields(result)
    # The motions ended; the lift failed: the trial is aborted with break "lift".
    assert fields[2] == "aborted" and fields[8] == "lift", result
    assert "lift failed: java.lang.IllegalStateException: dry run: force sensor failed" in result
    assert "motions left running: none" in result   # the failed lift was cancelled
