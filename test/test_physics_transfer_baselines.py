"""scripts/validate_physics: the transfer figures carry baselines that fit nothing (k_z alone,
standardised k_z + k_C), scored on the same rows; ``--rescore`` adds them without simulating."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import yaml
from sklearn.metrics import roc_auc_score
from sklearn.preprocessing import StandardScaler

from pegimp_ros.core.impedance import PEG_FILE_STEMS, PEGS
from pegimp_ros.core.paper_data import write_paper_file

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "validate_physics"
NAMES = ("k_x", "k_y", "k_z", "k_A", "k_B", "k_C", "damp_t", "damp_r")


def _module() -> ModuleType:
    loader = importlib.machinery.SourceFileLoader("validate_physics", str(SCRIPT))
    spec = importlib.util.spec_from_loader("validate_physics", loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def _table() -> tuple[np.ndarray, np.ndarray]:
    """Six trials: the successes have middling k_z and high k_C. k_z alone ranks them at
    chance (0.5), the raw sum k_z + k_C (k_z's range dominates) at 0.625, the sum of the
    standardised columns perfectly (1.0)."""
    x = np.zeros((6, 8))
    x[:, 2] = [400, 600, 1000, 200, 700, 100]
    x[:, 5] = [190, 170, 5, 100, 20, 50]
    return x, np.array([1, 1, 0, 0, 0, 0], dtype=bool)


def test_standardised_k_z_plus_k_c_score_gives_sklearns_roc_auc() -> None:
    validate = _module()
    x, y = _table()
    got = validate.baselines(x, y)
    scaled = StandardScaler().fit_transform(x[:, [2, 5]])
    assert got["k_z_plus_k_C"] == roc_auc_score(y, scaled.sum(axis=1)) == 1.0
    assert got["k_z"] == roc_auc_score(y, x[:, 2]) == 0.5
    assert (got["n"], got["successes"]) == (6, 2)
    # Hanley-McNeil at AUC 0.5, 2 positives, 4 negatives: sqrt((0.25 + 1 (1/3 - 1/4)
    # + 3 (1/3 - 1/4)) / 8).
    assert abs(got["k_z_stderr"] - np.sqrt((0.25 + 4 * (1 / 3 - 0.25)) / 8)) < 1e-12
    assert validate.baselines(x, np.zeros(6, dtype=bool))["k_z"] is None


def _robot_dir(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(5)
    robot = {}
    for peg in PEGS:
        x = np.column_stack([rng.uniform(50, 1000, (40, 3)), rng.uniform(5, 200, (40, 3)),
                             rng.uniform(0.1, 0.9, (40, 2))])
        success = x[:, 2] / 1000 + x[:, 5] / 200 + rng.normal(0, 0.3, 40) > 1.0
        write_paper_file(root / f"parameters_{PEG_FILE_STEMS[peg]}.txt", x, success,
                         np.zeros(40, dtype=bool))
        robot[peg] = (x, success)
    return robot


def test_rescore_writes_the_baselines_beside_each_transfer_figure(tmp_path: Path) -> None:
    from pegimp_ros.campaign.designs import paper_design
    from pegimp_ros.robot.physics.sweep import subsample_rows

    data = tmp_path / "data"
    data.mkdir()
    robot = _robot_dir(data)
    rows = subsample_rows(20, 0)
    kept = [int(r) for r in rows[[1, 4, 7, 15]]]
    flat = {name: {"slope": 0.1, "p": 0.5, "r2": 0.1} for name in NAMES}
    results = {
        "rates": {"square": {"n": 20, "success": 4, "partial": 0, "failure": 16, "rate": 0.2,
                             "interval": [0.1, 0.4], "published": 0.0985,
                             "within_factor_2": False, "wall_s_per_trial": 0.3}},
        "slopes": {"square": flat}, "robot_slopes": {"square": flat},
        "vaf3": {"square": 90.0}, "robot_vaf3": {"square": 95.0},
        "transfer": {"square": {"shipped_model": "m", "shipped_on_physics": 0.7,
                                "physics_trained_on_robot": 0.8}},
        "success_rows": {"square": kept}, "physics": {}, "date": "2026-01-01",
        "wall_s": 1.0, "trials": 20, "processes": 1, "rows_per_peg": 20, "seed": 0,
        "command": "scripts/validate_physics --rows 20"}
    out = tmp_path / "results.yaml"
    out.write_text(yaml.safe_dump(results))
    doc = tmp_path / "doc.md"
    doc.write_text("# Doc\n")
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--rescore", "--results", str(out), "--data", str(data),
         "--doc", str(doc)], capture_output=True, text=True, timeout=120.0, cwd=ROOT,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert done.returncode == 0, done.stderr
    transfer = yaml.safe_load(out.read_text())["transfer"]["square"]
    x, y = robot["square"]
    scaled = StandardScaler().fit_transform(x[:, [2, 5]]).sum(axis=1)
    assert transfer["baselines_on_robot"]["k_z_plus_k_C"] == roc_auc_score(y, scaled)
    assert transfer["baselines_on_robot"]["k_z"] == roc_auc_score(y, x[:, 2])
    design = paper_design(0)[rows]
    physics_success = np.isin(rows, kept)
    scaled = StandardScaler().fit_transform(design[:, [2, 5]]).sum(axis=1)
    assert transfer["baselines_on_physics"]["k_z_plus_k_C"] == roc_auc_score(
        physics_success, scaled)
    assert transfer["physics_trained_on_robot"] == 0.8
    line = next(ln for ln in doc.read_text().splitlines() if ln.startswith("| square | 0.800"))
    assert f"{transfer['baselines_on_robot']['k_z_plus_k_C']:.3f} ±" in line


def test_rescore_needs_an_existing_results_file(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(SCRIPT), "--rescore", "--results",
                           str(tmp_path / "none.yaml")], capture_output=True, text=True,
                          timeout=60.0, cwd=ROOT)
    assert done.returncode == 2 and "--rescore needs an existing --results file" in done.stderr
