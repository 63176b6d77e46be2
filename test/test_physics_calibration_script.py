"""scripts/calibrate_physics: the per-peg fit bisection keeps a measured factor, the closest
to the published rate; the sensitivity mode varies parameters without moving the start."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
import yaml

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "calibrate_physics"


def _module() -> ModuleType:
    loader = importlib.machinery.SourceFileLoader("calibrate_physics", str(SCRIPT))
    spec = importlib.util.spec_from_loader("calibrate_physics", loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def test_closest_fits_keeps_per_peg_the_step_nearest_the_published_rate() -> None:
    calibrate = _module()
    # Published: square 9.85 %, triangle 1.54 %. Log-ratio distance decides, per peg.
    history = [{"square": {"fit_factor": 1.0, "rate": 0.065},
                "triangle": {"fit_factor": 1.0, "rate": 0.08}},
               {"square": {"fit_factor": 0.5, "rate": 0.20},
                "triangle": {"fit_factor": 2.0, "rate": 0.015}},
               {"square": {"fit_factor": 0.71, "rate": 0.11},
                "triangle": {"fit_factor": 1.41, "rate": 0.03}}]
    assert calibrate.closest_fits(history, 200) == {"square": 2, "triangle": 1}
    assert calibrate.closest_fits([], 200) == {}


def _run(tmp_path: Path, *extra: str) -> dict:
    out = tmp_path / "cal.yaml"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--trials", "3", "--pegs", "square", "--processes", "1",
         "--out", str(out), *extra],
        capture_output=True, text=True, timeout=300.0, cwd=ROOT,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert done.returncode == 0, done.stderr
    return yaml.safe_load(out.read_text())


@pytest.mark.slow
def test_fit_per_peg_chooses_a_measured_factor_and_sensitivity_keeps_the_start(
        tmp_path: Path) -> None:
    fitted = _run(tmp_path, "--parameters", "", "--fit-per-peg", "2")
    measured = [step["square"]["fit_factor"] for step in fitted["fit_per_peg"]]
    assert measured[0] == 1.0 and measured[1] in (0.5, 2.0)
    assert fitted["chosen"]["fit_factor_square"] in measured
    chosen_step = measured.index(fitted["chosen"]["fit_factor_square"])
    assert fitted["final"]["square"]["rate"] == fitted["fit_per_peg"][chosen_step]["square"]["rate"]
    varied = _run(tmp_path, "--parameters", "load_moment_nm", "--grid",
                  "load_moment_nm=0,1.5", "--sensitivity-only", "--start", "load_moment_nm=0.3")
    assert varied["chosen"]["load_moment_nm"] == 0.3
    assert set(varied["sensitivity"]["load_moment_nm"]) == {"0.0", "1.5"}
