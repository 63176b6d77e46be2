"""The short lab-network run: cells in network namespaces, every fault once (root only)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _why_not() -> str:
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2): network namespaces cannot be made"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10)
    if probe.returncode != 0:
        return f"`ip netns` does not work here: {probe.stderr.strip()}"
    return ""


def _our_namespaces() -> list[str]:
    listing = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True,
                             timeout=10).stdout
    return [line.split()[0] for line in listing.splitlines()
            if line.startswith("pgl-")]


def test_netlab_without_ip_or_root_says_so_and_exits_77(tmp_path):
    """Without root (or, as root, without `ip` on PATH) it names the reason and exits 77."""
    env = dict(os.environ)
    if os.geteuid() == 0:
        env["PATH"] = str(tmp_path)  # no `ip` here
    run = subprocess.run([sys.executable, str(REPO / "scripts" / "netlab"), "--short"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert run.returncode == 77, run.stdout + run.stderr
    reason = "no `ip` command" if os.geteuid() == 0 else "network namespaces need root"
    assert reason in run.stdout and "skipped" in run.stdout


def test_short_netlab_survives_partitions_and_kills_exactly_once(tmp_path):
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    netlab = subprocess.Popen([sys.executable, str(REPO / "scripts" / "netlab"), "--short",
                               "--out", str(tmp_path / "lab")], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True,
                              env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    try:
        stdout, stderr = netlab.communicate(timeout=900)
    finally:
        if netlab.poll() is None:
            netlab.kill()
            netlab.communicate()
    run = subprocess.CompletedProcess(netlab.args, netlab.returncode, stdout, stderr)
    report = run.stdout[run.stdout.find("  ["):]
    assert run.returncode == 0, report + run.stderr[-3000:]
    for check in ("every planned trial exactly once", "every outcome is a real outcome",
                  "each outcome equals the fake robot's", "bag results = results.csv",
                  "1 faults of every kind", "campaign complete",
                  "no process left in a namespace"):
        assert f"[PASS] {check}" in report, report
    # Every namespace of this run (named by its pid) is gone; other runs' may exist beside it.
    assert [n for n in _our_namespaces() if n.startswith(f"pgl-{netlab.pid}-")] == []
