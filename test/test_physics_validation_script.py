"""scripts/validate_physics end to end on a tiny sweep: figures, YAML and the doc section."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "validate_physics"


def _run(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--rows", "10", "--pegs", "square", "--processes", "1",
         "--figures", str(tmp_path / "fig"), "--results", str(tmp_path / "out.yaml"),
         "--doc", str(tmp_path / "doc.md"), *extra],
        capture_output=True, text=True, timeout=300.0, cwd=ROOT,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                 PEGIMP_DATA_DIR=str(tmp_path / "no_data")))


@pytest.mark.slow
def test_validate_physics_writes_figures_numbers_and_replaces_its_doc_section(
        tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text("# Title\n\nkept text\n")
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr
    assert "robot data not used" in first.stderr
    for name in ("physics_rates.png", "physics_slopes.png", "physics_timeseries.png"):
        assert (tmp_path / "fig" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    results = yaml.safe_load((tmp_path / "out.yaml").read_text())
    rate = results["rates"]["square"]
    assert rate["n"] == 10 and rate["success"] + rate["partial"] + rate["failure"] == 10
    assert results["robot_slopes"] == {}
    # The sweep's success rows are kept, and the physics-side baselines computed from them.
    transfer = results["transfer"]["square"]
    assert set(transfer["baselines_on_physics"]) >= {"k_z", "k_z_plus_k_C", "n"}
    assert transfer["baselines_on_physics"]["successes"] == len(results["success_rows"]["square"])
    assert "baselines_on_robot" not in transfer
    # A second run replaces the generated section instead of appending another one.
    second = _run(tmp_path)
    assert second.returncode == 0, second.stderr
    text = doc.read_text()
    assert text.startswith("# Title\n\nkept text\n")
    assert text.count("<!-- validate_physics: begin -->") == 1
    assert text.count("<!-- validate_physics: end -->") == 1
    assert "| square | 10 |" in text


def test_validate_physics_rejects_bad_options_in_one_line(tmp_path: Path) -> None:
    bad = _run(tmp_path, "--set", "no_such=1")
    assert bad.returncode != 0 and "unknown parameter 'no_such'" in bad.stderr
    few = subprocess.run([sys.executable, str(SCRIPT), "--rows", "3"], capture_output=True,
                         text=True, timeout=60.0, cwd=ROOT)
    assert few.returncode == 2 and "--rows must be in 10..6561" in few.stderr
