"""Foundation: custom messages over real DDS, the set-up script, the cell-PC colcon build."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from rosutil import Collector, Spinner, wait_until

from pegimp_msgs.msg import TrialResult
from pegimp_msgs.srv import PredictSuccess, SuggestImpedance
from pegimp_ros.nodes.common import RELIABLE_QOS

REPO = Path(__file__).resolve().parent.parent
VENV = Path(os.environ.get("PEGIMP_VENV", REPO / ".venv"))


def sample_result(trial_id: int) -> TrialResult:
    result = TrialResult()
    result.campaign_id = "roundtrip"
    result.trial_id = trial_id
    result.attempt = 2
    result.peg = "hexagon"
    result.parameters.k_x = 123.0
    result.parameters.k_c = 81.0
    result.parameters.zeta_r = 0.3
    result.outcome = TrialResult.PARTIAL
    result.detail = "partial: final z -190.0 mm"
    result.duration_s = 21.5
    result.insertion_depth_m = 0.036
    result.peak_wrench.force.z = 54.9
    result.backend = "sim"
    result.final_z_m = -0.19
    return result


def assert_same(received: TrialResult, sent: TrialResult) -> None:
    for name in ("campaign_id", "trial_id", "attempt", "peg", "outcome", "detail", "duration_s",
                 "insertion_depth_m", "backend", "final_z_m"):
        assert getattr(received, name) == getattr(sent, name), name
    assert received.parameters == sent.parameters
    assert received.peak_wrench.force.z == sent.peak_wrench.force.z


def test_interfaces_have_the_documented_fields():
    assert (TrialResult.SUCCESS, TrialResult.PARTIAL, TrialResult.FAILURE, TrialResult.ABORTED,
            TrialResult.REJECTED) == (1, 2, 3, 4, 5)
    request = PredictSuccess.Request()
    assert request.peg == "" and list(request.parameters) == []
    response = PredictSuccess.Response()
    for name in ("probability", "feasible", "error", "model_id"):
        assert hasattr(response, name)
    request = SuggestImpedance.Request()
    assert (request.count, request.min_probability, request.seed) == (0, 0.0, 0)


def test_custom_message_round_trip_between_two_nodes_in_one_process(ros_context):
    import rclpy

    talker = rclpy.create_node("talker", context=ros_context)
    listener = rclpy.create_node("listener", context=ros_context)
    received = Collector(listener, TrialResult, "/roundtrip/result", RELIABLE_QOS)
    publisher = talker.create_publisher(TrialResult, "/roundtrip/result", RELIABLE_QOS)
    with Spinner(ros_context, talker, listener):
        assert wait_until(lambda: publisher.get_subscription_count() > 0)
        sent = [sample_result(i) for i in range(3)]
        for message in sent:
            publisher.publish(message)
        assert received.wait_count(3)
    for got, want in zip(received.messages, sent):
        assert_same(got, want)
    talker.destroy_node()
    listener.destroy_node()


def test_custom_message_round_trip_between_two_processes(ros_context):
    import rclpy

    listener = rclpy.create_node("listener_xp", context=ros_context)
    received = Collector(listener, TrialResult, "/roundtrip/xp", RELIABLE_QOS)
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import rclpy
        from pegimp_ros.nodes.common import RELIABLE_QOS
        from test_foundation import sample_result
        rclpy.init()
        node = rclpy.create_node("talker_xp")
        pub = node.create_publisher(type(sample_result(0)), "/roundtrip/xp", RELIABLE_QOS)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        for i in range(5):
            pub.publish(sample_result(i))
        time.sleep(1.0)
        node.destroy_node()
        rclpy.shutdown()
    """)
    with Spinner(ros_context, listener):
        completed = subprocess.run([sys.executable, "-c", script], capture_output=True,
                                   text=True, timeout=60, env=dict(os.environ))
        assert completed.returncode == 0, completed.stderr
        assert received.wait_count(5, timeout_s=10.0)
    for index, got in enumerate(received.messages):
        assert_same(got, sample_result(index))
    listener.destroy_node()


def _venv_snapshot() -> dict[str, float]:
    """Modification times of what scripts/setup writes."""
    watched = [VENV / ".pegimp-setup", VENV / "lib"]
    snapshot = {}
    for root in watched:
        for path in root.rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts:
                snapshot[str(path)] = path.stat().st_mtime
    return snapshot


@pytest.mark.slow
def test_nodes_use_the_dds_profile_unless_told_otherwise():
    from pegimp_ros.nodes.common import DDS_PROFILE, DDS_PROFILE_ENV, use_dds_profile

    environ: dict[str, str] = {}
    assert use_dds_profile(environ)
    assert [environ[name] for name in DDS_PROFILE_ENV] == [str(DDS_PROFILE)] * 2
    own = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}
    assert not use_dds_profile(own) and own == {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}
    other = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert not use_dds_profile(other) and len(other) == 1
    # Fast DDS takes the profile as it is: a node with a reliable publisher starts without a
    # word from its XML parser (it reports every element it does not know).
    started = subprocess.run(
        [sys.executable, "-c", "import rclpy; from std_msgs.msg import String; rclpy.init(); "
         "node = rclpy.create_node('profile_probe'); node.create_publisher(String, 'x', 10); "
         "print('started')"],
        env=dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE)),
        capture_output=True, text=True, timeout=60)
    assert started.returncode == 0 and "started" in started.stdout, started.stderr
    assert "XMLPARSER" not in started.stdout + started.stderr, started.stdout + started.stderr


def test_setup_twice_second_run_changes_nothing():
    script = REPO / "scripts" / "setup"
    first = subprocess.run([str(script)], capture_output=True, text=True, timeout=1800)
    assert first.returncode == 0, first.stderr
    before = _venv_snapshot()
    second = subprocess.run([str(script)], capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr
    for step in ("requirements up to date", "pegimp_msgs up to date", "pegimp_ros up to date"):
        assert step in second.stdout
    after = _venv_snapshot()
    changed = sorted(path for path in set(before) | set(after)
                     if before.get(path) != after.get(path))
    assert not changed, f"second set-up run changed {changed[:5]}"


def test_setup_names_the_failed_step(tmp_path):
    completed = subprocess.run(
        [str(REPO / "scripts" / "setup")], capture_output=True, text=True, timeout=60,
        env=dict(os.environ, PYTHON=str(tmp_path / "no-such-python"),
                 PEGIMP_VENV=str(tmp_path / "venv")))
    assert completed.returncode != 0
    assert "FAILED" in completed.stderr and "no-such-python" in completed.stderr


@pytest.mark.slow
def test_colcon_builds_both_packages_from_a_clone(tmp_path):
    if shutil.which("colcon", path=str(VENV / "bin")) is None:
        pytest.skip("colcon is not installed in the venv")
    workspace = tmp_path / "ws"
    source = workspace / "src" / "pegimp"
    source.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z", "--cached",
                              "--others", "--exclude-standard"],
                             capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, archive):
        relative = Path(name.decode())
        if not (REPO / relative).is_file():
            continue
        (source / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / relative, source / relative)
    env = dict(os.environ, PATH=f"{VENV / 'bin'}:{os.environ['PATH']}",
               CMAKE_PREFIX_PATH=str(VENV), AMENT_PREFIX_PATH=str(VENV))
    listed = subprocess.run(["colcon", "list", "--names-only", "--base-paths", "src/pegimp",
                             "src/pegimp/pegimp_msgs"], cwd=workspace, env=env,
                            capture_output=True, text=True, timeout=120)
    assert sorted(listed.stdout.split()) == ["pegimp_msgs", "pegimp_ros"], listed.stderr
    built = subprocess.run(
        ["colcon", "build", "--base-paths", "src/pegimp", "src/pegimp/pegimp_msgs",
         "--cmake-args", f"-DPython3_EXECUTABLE={VENV / 'bin' / 'python'}", "-DBUILD_TESTING=OFF"],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=900)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    install = workspace / "install"
    executables = sorted(p.name for p in (install / "pegimp_ros" / "lib" / "pegimp_ros").iterdir())
    assert executables == ["fri_monitor", "live_view", "pegimp", "predictor", "recorder",
                           "robot_bridge", "trial_scheduler"]
    assert (install / "pegimp_ros" / "share" / "ament_index" / "resource_index" / "packages"
            / "pegimp_ros").is_file()
    assert (install / "pegimp_ros" / "share" / "pegimp_ros" / "package.xml").is_file()
    python = f"python{sys.version_info.major}.{sys.version_info.minor}"
    assert (install / "pegimp_ros" / "lib" / python / "site-packages" / "pegimp_ros" / "nodes"
            / "fastdds_profile.xml").is_file()
    site = install / "pegimp_msgs" / "lib" / python / "site-packages"
    probe = subprocess.run(
        [sys.executable, "-c", "import pegimp_msgs.msg, sys; "
         "print(pegimp_msgs.msg.TrialResult.__module__); print(pegimp_msgs.__file__)"],
        env=dict(env, PYTHONPATH=str(site),
                 LD_LIBRARY_PATH=f"{install / 'pegimp_msgs' / 'lib'}:"
                                 f"{os.environ.get('LD_LIBRARY_PATH', '')}"),
        capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    assert str(site) in probe.stdout
