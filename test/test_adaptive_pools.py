"""``pegimp campaign --design adaptive --pool paper|uniform`` through the real graph on the
physics backend: every proposed set is a member of the seeded pool, also after a resume.

Real ``pegimp campaign`` processes (scheduler, physics bridge, recorder) on loopback DDS; a few
physics trials per campaign (``--time-scale 0``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pegimp_ros.campaign.designs import paper_design, uniform_design
from pegimp_ros.campaign.store import RESULTS_FILE, TRIALS_FILE, read_plan, read_results
from pegimp_ros.core.impedance import PEGS
from pegimp_ros.records.campaign_dir import CAMPAIGN_FILE

pytestmark = pytest.mark.slow
ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout, env=ENV)


def physics(out: Path, *extra: str) -> list[str]:
    return ["campaign", "--design", "adaptive", "--backend", "physics", "--time-scale", "0",
            "--no-predictor", "--no-progress", "--out", str(out), *extra]


def proposed(out: Path) -> np.ndarray:
    return np.array([t.parameters.as_tuple() for t in read_plan(out / TRIALS_FILE)])


def ran(out: Path) -> np.ndarray:
    rows = read_results(out / RESULTS_FILE).values()
    return np.array([r.parameters.as_tuple() for r in rows if r.outcome != "ABORTED"])


def members(sets: np.ndarray, pool: np.ndarray) -> list[bool]:
    return [bool(np.isclose(pool, row, rtol=0.0, atol=1e-9).all(axis=1).any())
            for row in sets]


def stored_config(out: Path) -> dict:
    return yaml.safe_load((out / CAMPAIGN_FILE).read_text())["config"]


@pytest.mark.parametrize("pool_options, pool_of", [
    (["--pool", "paper"], lambda seed, peg: paper_design([seed, PEGS.index(peg)])),
    (["--pool", "uniform", "--pool-size", "50"],
     lambda seed, peg: uniform_design(50, [seed, PEGS.index(peg)])),
], ids=["paper", "uniform-50"])
def test_every_proposal_is_a_member_of_the_seeded_pool_also_after_resume(
        tmp_path, pool_options, pool_of):
    out = tmp_path / "campaign"
    first = run_cli(*physics(out, "--peg", "square", "--seed", "5", "--budget", "4",
                             *pool_options))
    assert first.returncode == 0, first.stdout + first.stderr
    config = stored_config(out)
    assert config["pool"] == pool_options[1] and config["seed"] == 5
    assert config["pool_size"] == (50 if "uniform" in pool_options else 0)
    pool = pool_of(5, "square")
    assert len(proposed(out)) == 4 and all(members(proposed(out), pool))
    # Raised budget, seed not given again: the resumed run rebuilds the pool of seed 5.
    resumed = run_cli(*physics(out, "--resume", "--budget", "7"))
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    sets = proposed(out)
    assert len(sets) == 7 and all(members(sets, pool)), members(sets, pool)
    assert len(ran(out)) == 7 and all(members(ran(out), pool))
    assert len({tuple(row) for row in sets}) == 7  # each pool set at most once
    assert not any(members(sets, pool_of(0, "square")))  # not the pool of another seed


def test_pool_size_is_its_default_with_uniform_and_refused_without_it(tmp_path):
    out = tmp_path / "never"
    cases = [
        (physics(out, "--peg", "square", "--budget", "5", "--pool-size", "50"),
         "--pool-size N needs --pool uniform"),
        (physics(out, "--peg", "square", "--budget", "5", "--pool", "paper", "--pool-size",
                 "50"), "--pool-size N needs --pool uniform"),
        (physics(out, "--peg", "square", "--budget", "5", "--pool", "uniform", "--pool-size",
                 "0"), "argument --pool-size: must be within [1, "),
        (physics(out, "--peg", "square", "--budget", "5", "--pool", "replay"),
         "--pool replay needs --backend replay"),
        (["campaign", "--peg", "square", "--design", "paper", "--pool-size", "50",
          "--no-predictor", "--out", str(out)],
         "--pool-size is an option of the adaptive design; add --design adaptive"),
    ]
    for args, message in cases:
        got = run_cli(*args, timeout=60.0)
        assert got.returncode == 2, (args, got.stdout, got.stderr)
        assert message in got.stderr and len(got.stderr.strip().splitlines()) == 1, got.stderr
    assert not out.exists()
    # Without --pool-size, --pool uniform holds as many sets as the paper design.
    default = tmp_path / "default"
    done = run_cli(*physics(default, "--peg", "triangle", "--budget", "2", "--pool",
                            "uniform", "--seed", "1"))
    assert done.returncode == 0, done.stdout + done.stderr
    assert stored_config(default)["pool_size"] == 6561
    assert all(members(proposed(default),
                       uniform_design(6561, [1, PEGS.index("triangle")])))
