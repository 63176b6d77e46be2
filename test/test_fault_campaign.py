"""The short fault campaign: every kind of fault once, and every check of the full one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def test_short_fault_campaign_passes_every_check(tmp_path):
    run = subprocess.run([sys.executable, str(REPO / "scripts" / "fault_campaign"), "--short",
                          "--out", str(tmp_path / "faults")], capture_output=True, text=True,
                         timeout=480,
                         env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    report = run.stdout[run.stdout.find("=== fault campaign ==="):]
    assert run.returncode == 0, report + run.stderr[-3000:]
    assert "checks: PASS" in report
    for check in ("every planned trial exactly once", "each outcome equals the fake robot's",
                  "bag results = results.csv", "no orphan process", "1 faults of every kind"):
        assert f"[PASS] {check}" in report, report
