"""Where a campaign's data lands: nothing before validation, all bags analysed together.

Real ``pegimp campaign`` processes on the fake robot (loopback DDS), real bags read back.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pegimp_ros.campaign.store import RESULTS_FILE, read_results
from pegimp_ros.core.impedance import PARAMETER_NAMES, renderable_bounds

pytestmark = pytest.mark.slow


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))


def write_design(path: Path, rows: int, bad_row: int | None = None,
                 encoding: str = "utf-8") -> Path:
    low, high = renderable_bounds()
    with open(path, "w", encoding=encoding, newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(PARAMETER_NAMES)
        for index in range(rows):
            row = list(low + (high - low) * (index + 1) / (rows + 1))
            if index == bad_row:
                row[2] = high[2] * 10  # k_z far beyond what the robot can render
            writer.writerow(row)
    return path


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(directory.rglob("*"))}


def test_bad_design_creates_nothing_and_a_rerun_records_into_bag(tmp_path: Path) -> None:
    bad = write_design(tmp_path / "bad.csv", 4, bad_row=2)
    good = write_design(tmp_path / "good.csv", 4, encoding="utf-8-sig")  # as Excel saves it
    out = tmp_path / "new_campaign"
    base = ["campaign", "--peg", "square", "--design", "file", "--out", str(out),
            "--no-progress", "--no-predictor"]
    refused = run_cli(*base, "--design-file", str(bad), timeout=120.0)
    assert refused.returncode == 2, refused.stderr
    assert "design row 3 for square is not renderable" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert not out.exists()

    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("cell 2, new gripper\n")
    before = snapshot(existing)
    refused = run_cli("campaign", "--peg", "square", "--design", "file", "--out", str(existing),
                      "--no-progress", "--no-predictor", "--design-file", str(bad),
                      timeout=120.0)
    assert refused.returncode == 2 and "not renderable" in refused.stderr
    assert snapshot(existing) == before

    completed = run_cli(*base, "--design-file", str(good))
    assert completed.returncode == 0, completed.stderr
    assert sorted(p.name for p in out.iterdir() if p.name.startswith("bag")) == ["bag"]
    assert sorted(read_results(out / RESULTS_FILE)) == [0, 1, 2, 3]
    assert "bag check: every trial of this run is in the bag (4 results)" in completed.stdout


def test_analyze_campaign_directory_uses_every_bag(tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    base = ["campaign", "--peg", "cylinder", "--design", "uniform", "--count", "12",
            "--out", str(out), "--no-progress", "--no-predictor"]
    first = run_cli(*base, "--limit", "5")
    assert first.returncode == 0, first.stderr
    second = run_cli(*base, "--resume")
    assert second.returncode == 0, second.stderr
    assert sorted(p.name for p in out.iterdir() if p.name.startswith("bag")) == ["bag", "bag_1"]
    assert f"all data: {out} (results.csv and 2 bags: bag, bag_1)" in second.stdout
    assert "(this run)" in second.stdout
    ledger = read_results(out / RESULTS_FILE)
    assert sorted(ledger) == list(range(12))

    analysed = run_cli("analyze", str(out), "--out", str(tmp_path / "all"), "--no-figures",
                       "--no-progress", "--repetitions", "2")
    assert analysed.returncode == 0, analysed.stderr
    assert "warning" not in analysed.stderr
    assert (f"data: {out / RESULTS_FILE} (12 trials, the campaign's ledger); checked against "
            "2 bags (bag, bag_1): 12 trials, every result in them") in analysed.stdout
    numbers = json.loads((tmp_path / "all" / "results.json").read_text())
    kept = sum(1 for row in ledger.values() if row.outcome in ("SUCCESS", "PARTIAL", "FAILURE"))
    assert numbers["success_rate"]["all"]["trials"] == kept
    assert "bags bag, bag_1 hold the same results" in (tmp_path / "all" / "report.md").read_text()

    # One bag alone is only part of the campaign: the user is told where the rest is.
    part = run_cli("analyze", str(out / "bag"), "--out", str(tmp_path / "part"), "--no-figures",
                   "--no-progress", "--repetitions", "2")
    assert part.returncode == 0, part.stderr
    assert "is one of 2 bags of the campaign" in part.stderr
    assert f"pegimp analyze {out} --out DIR" in part.stderr

    # A bag that went missing: the ledger is still analysed, with a clear warning.
    shutil.move(str(out / "bag_1"), str(tmp_path / "bag_1_elsewhere"))
    lost = run_cli("analyze", str(out), "--out", str(tmp_path / "lost"), "--no-figures",
                   "--no-progress", "--repetitions", "2")
    assert lost.returncode == 0, lost.stderr
    assert "warning: the bags (bag: 5 trials) do not match results.csv (12 trials)" \
        in lost.stderr
    assert "7 recorded trials have no such result in the bag" in lost.stderr
    assert "the analysis uses results.csv" in lost.stderr
    assert json.loads((tmp_path / "lost" / "results.json").read_text())[
        "success_rate"]["all"]["trials"] == kept
