"""The robot-side Java application: compiles against the Sunrise API stubs, its limits equal the
PC's, its protocol server (run on this PC with the dry-run executor) interoperates with the Python
client, and its trial sequence (the same ``TrialSequence`` the robot runs) keeps the step order,
stops the sampler and bounds the lift whatever step an abort, a motion error or a force limit
hits.

What this proves: the Java sources compile against ``sunrise/stubs`` (compile-only copies of the
Sunrise 1.x signatures used, checked against public Sunrise applications: sunrise/README.md) and
the plain-Java part of the application behaves as documented. It has not run on a robot.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from sunrise_servers import (
    HAVE_JAVA,
    SUNRISE,
    JavaServer,
    LineClient,
    ServerOptions,
    compile_java,
    run_line,
)

from pegimp_ros.core.impedance import PARAMETER_NAMES, RENDERABLE_LIMITS, ImpedanceParameters
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.base import TrialRequest, WrenchSample
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import SunriseBackend

PARAMS = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)
JAVA_SRC = SUNRISE / "src" / "pegimp" / "sunrise"
STEPS = ("ptp", "approach", "contact", "align", "insert", "hold")

needs_java = pytest.mark.skipif(not HAVE_JAVA, reason="javac/java not found: a JDK (17 or "
                                                      "newer) is needed to compile sunrise/")


@pytest.fixture(scope="module")
def classes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not HAVE_JAVA:
        pytest.skip("javac/java not found")
    return compile_java(tmp_path_factory.mktemp("sunrise-classes"))


@needs_java
def test_application_compiles_against_the_stubs_without_warnings(classes: Path) -> None:
    for name in ("PegimpTrialApp", "TrialServer", "TrialSequence", "RobotLimits"):
        assert (classes / "pegimp" / "sunrise" / f"{name}.class").is_file()


#: The Eclipse compiler (Debian package ``ecj``), as Sunrise Workbench compiles; scripts/setup
#: installs it. In CI a missing ecj is a failure, not a skip.
ECJ = shutil.which("ecj")


@pytest.mark.skipif(ECJ is None and not os.environ.get("CI"),
                    reason="ecj not found (apt-get install ecj; scripts/setup installs it)")
def test_the_eclipse_compiler_builds_the_application_at_java_7(tmp_path: Path) -> None:
    """Workbench compiles with the Eclipse compiler: source and target 1.7 against the stubs,
    every warning an error."""
    assert ECJ is not None, "ecj not found: scripts/setup installs it (apt-get install ecj)"
    done = subprocess.run(
        [ECJ, "-1.7", "-proc:none", "-encoding", "US-ASCII", "-failOnWarning",
         "-d", str(tmp_path), "-sourcepath", str(SUNRISE / "stubs"),
         *(str(source) for source in sorted((SUNRISE / "src").rglob("*.java")))],
        capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "pegimp" / "sunrise" / "PegimpTrialApp.class").is_file()


def _java_constants(name: str) -> dict[str, float]:
    text = (JAVA_SRC / name).read_text()
    return {key: float(value) for key, value in re.findall(
        r"static final (?:double|long|int) (\w+) = ([0-9.]+);", text)}


def test_java_limits_equal_the_python_limits() -> None:
    text = (JAVA_SRC / "Protocol.java").read_text()
    constants = _java_constants("Protocol.java")
    for prefix, names in (("TRANSLATIONAL_STIFFNESS", ("k_x", "k_y", "k_z")),
                          ("ROTATIONAL_STIFFNESS", ("k_a", "k_b", "k_c")),
                          ("DAMPING_RATIO", ("zeta_t", "zeta_r"))):
        for name in names:
            assert constants[f"{prefix}_MIN"] == RENDERABLE_LIMITS[name].low
            assert constants[f"{prefix}_MAX"] == RENDERABLE_LIMITS[name].high
    assert f'MAX_LINE_BYTES = {p.MAX_LINE_BYTES};' in text
    assert f'VERSION = {p.PROTOCOL_VERSION};' in text
    names = re.search(r"PARAMETER_NAMES = \{([^}]*)\}", text)
    assert names and tuple(re.findall(r'"(\w+)"', names.group(1))) == PARAMETER_NAMES


def test_robot_limits_are_stated_once_and_equal_the_pc_values() -> None:
    robot = _java_constants("RobotLimits.java")
    assert robot == dict(p.ROBOT_LIMITS)
    # Nowhere else in the application is one of these limits given a number.
    for source in JAVA_SRC.glob("*.java"):
        if source.name != "RobotLimits.java":
            for name in robot:
                assert not re.search(rf"static final \w+ {name} = [0-9]", source.read_text()), \
                    (source.name, name)
    assert "RobotLimits.check();" in (JAVA_SRC / "PegimpTrialApp.java").read_text()


@pytest.fixture
def java_server(classes: Path) -> Iterator[JavaServer]:
    server = JavaServer(classes, ServerOptions(duration_s=1.0))
    yield server
    server.stop()


@needs_java
def test_python_client_runs_trials_against_the_java_server(java_server: JavaServer) -> None:
    with SunriseBackend(port=java_server.port, connect_timeout_s=10.0) as backend:
        for trial_id in range(3):
            samples: list[WrenchSample] = []
            report = backend.run_trial(TrialRequest(trial_id, "square", PARAMS), samples.append)
            # Dry-run geometry: start pose z -150 mm, 20 + 2 + 6 mm down, 20 mm insertion.
            assert report.outcome is Outcome.PARTIAL, report.detail
            assert "rot_damping=fixed" in report.detail and "missing" not in report.detail
            assert report.final_z_m == pytest.approx(-0.198)
            assert report.insertion_depth_m == pytest.approx(0.020)
            # 1 s of motions plus the 200 ms contact pause at 200 Hz.
            assert len(samples) == 241
            times = [s.t_s for s in samples]
            assert all(b > a for a, b in zip(times, times[1:]))
            assert len(samples) / report.duration_s >= 100.0
            assert ("ptp approach contact align insert hold lift=48.0 sampler_stopped"
                    in report.detail), report.detail
        assert backend.server_app == "PegimpDryRun"
        assert backend.protocol_errors == 0


@needs_java
def test_java_server_rechecks_parameters_and_rejects_bad_lines(java_server: JavaServer) -> None:
    with LineClient(java_server.port) as client:
        assert client.hello() == f"WELCOME PegimpDryRun {p.PROTOCOL_VERSION} ready none - 0 -"
        for values, name in (("350 350 500 20 35 35 0.7 1.5", "zeta_r"),
                             ("350 350 500 20 35 35 0.7 NaN", "zeta_r"),
                             ("350 350 5000 20 35 35 0.7 0.7", "k_z"),
                             ("350 350 500 4.9 35 35 0.7 0.7", "k_a")):
            client.send(run_line(5, values=values))
            error = p.decode(client.line() or "")
            assert isinstance(error, p.Error) and error.request_id == 5, error
            assert error.code == "invalid_parameters" and name in error.text
        client.send(run_line(6, peg="star"))
        assert client.line() == "ERROR 6 invalid_parameters unknown peg 'star'"
        client.send(b"RUN 7 1 square 60.0 350 350 500 20 35 35 0.7\n")
        assert (client.line() or "").startswith("ERROR 7 bad_request RUN needs 12")
        client.send(b"JUNK 1\n" + b"z" * 5000 + b"\nPING 8\n")
        assert (client.line() or "").startswith("ERROR 0 bad_request")
        assert (client.line() or "").startswith("ERROR 0 line_too_long")
        assert client.line() == "PONG 8"
        with LineClient(java_server.port) as second:
            assert (second.line() or "").startswith("ERROR 0 busy")


@needs_java
def test_abort_reaches_the_java_server(classes: Path) -> None:
    server = JavaServer(classes, ServerOptions(duration_s=30.0, time_scale=1.0))
    try:
        with SunriseBackend(port=server.port, connect_timeout_s=10.0) as backend:
            first = threading.Event()
            box: list = []
            thread = threading.Thread(target=lambda: box.append(backend.run_trial(
                TrialRequest(1, "square", PARAMS), lambda sample: first.set())), daemon=True)
            thread.start()
            assert first.wait(20.0)
            backend.abort()
            thread.join(20.0)
            assert box and box[0].outcome is Outcome.ABORTED
            assert "break=abort" in box[0].detail, box[0].detail
            assert math.isnan(box[0].final_z_m)
    finally:
        server.stop()


# --- the trial sequence: order of motions, sampler, lift bound --------------------------------
def _one_trial(classes: Path, *extra: str) -> tuple[list[str], str]:
    """Run one dry-run trial with fault options; return its W lines and the RESULT line."""
    server = JavaServer(classes, ServerOptions(duration_s=1.0), extra=extra)
    try:
        with LineClient(server.port) as client:
            assert client.hello().startswith("WELCOME ")
            client.send(run_line(1))
            assert client.line() == "ACCEPTED 1 1"
            samples: list[str] = []
            while True:
                line = client.line()
                assert line is not None
                if line.startswith("RESULT "):
                    break
                samples.append(line)
            # The sampler stopped: nothing of this trial follows its RESULT.
            client.send(b"PING 2\n")
            assert client.line() == "PONG 2"
            return samples, line
    finally:
        server.stop()


def _journal(result: str) -> list[str]:
    match = re.search(r".*dry run: (.*)$", result)
    assert match, result
    return match.group(1).split()


@needs_java
@pytest.mark.parametrize("fault", ["abort", "fail", "force"])
@pytest.mark.parametrize("step", STEPS)
def test_a_fault_at_any_step_stops_there_stops_the_sampler_and_bounds_the_lift(
        classes: Path, fault: str, step: str) -> None:
    samples, result = _one_trial(classes, f"--{fault}-at", step)
    journal = _journal(result)
    index = STEPS.index(step)
    # The motions ran in order up to the faulty step, which is marked and ends the motions.
    assert journal[:index + 1] == [*STEPS[:index], step + "!"], journal
    assert journal[-1] == "sampler_stopped"
    expected_break = {"abort": "abort", "fail": "motion_error", "force": "limit_force"}[fault]
    fields = result.split(" ")
    assert fields[2] == "aborted" and fields[8] == expected_break, result
    assert int(fields[6]) == len(samples)  # every sample sent before RESULT is counted
    lift = journal[index + 1]
    z = [float(line.split(" ")[9]) for line in samples]
    start_z = -0.150
    if fault == "fail":
        assert lift == "lift=skipped"  # a controller fault: the arm holds where it stopped
    elif step == "ptp" or lift == "lift=0":
        # The start pose was not reached: nothing to lift.
        assert lift == "lift=0" and step in ("ptp", "approach")
    else:
        down_mm = (start_z - min(z)) * 1000.0
        lifted = float(lift.split("=")[1])
        assert 0.0 <= lifted <= p.ROBOT_LIMITS["MAX_LIFT_MM"]
        assert lifted == pytest.approx(down_mm, abs=0.11)
        assert lifted <= down_mm + 0.11, (lifted, down_mm)
        assert z[-1] == pytest.approx(start_z, abs=1e-4), "back at the start height, no higher"


@needs_java
def test_a_trial_without_faults_runs_every_step_once_in_order(classes: Path) -> None:
    samples, result = _one_trial(classes)
    journal = _journal(result)
    assert journal[:6] == list(STEPS) and journal[-1] == "sampler_stopped"
    assert journal[6] == "lift=48.0"  # 20 + 2 + 6 + 20 mm moved down, moved back up
    assert result.split(" ")[2] == "partial"
    z = [float(line.split(" ")[9]) for line in samples]
    assert z[-1] == pytest.approx(-0.150, abs=1e-4)
