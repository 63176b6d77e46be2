"""The ``replay`` backend: recorded outcomes, turns, resolution, rejection, series, sources."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.core.impedance import ImpedanceParameters
from pegimp_ros.core.outcome import Z_PARTIAL_M, Z_SUCCESS_M, Outcome
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.robot.base import TrialRequest, WrenchSample
from pegimp_ros.robot.registry import backend_class, open_backend
from pegimp_ros.robot.replay.backend import NOT_IN_DATA, ReplayBackend
from pegimp_ros.robot.replay.data import ReplayData, ReplayDataError

ROWS = np.array([
    [100, 120, 900, 6, 8, 150, 0.2, 0.8],   # success, then failure (recorded twice)
    [350, 350, 500, 20, 35, 35, 0.7, 0.7],  # partial
    [100, 120, 900, 6, 8, 150, 0.2, 0.8],
    [1000, 50, 50, 200, 5, 10, 0.9, 0.1],   # failure
], dtype=float)
SUCCESS = np.array([True, False, False, False])
PARTIAL = np.array([True, True, False, False])


@pytest.fixture
def authors_dir(tmp_path: Path) -> Path:
    write_paper_file(tmp_path / "parameters_square.txt", ROWS, SUCCESS, PARTIAL)
    return tmp_path


def request(trial_id: int, values, peg: str = "square") -> TrialRequest:
    return TrialRequest(trial_id, peg, ImpedanceParameters.from_sequence(values))


def test_registry_opens_replay_by_name(authors_dir: Path) -> None:
    assert backend_class("replay") is ReplayBackend
    with open_backend("replay", replay_data=str(authors_dir)) as backend:
        assert backend.name == "replay"
        assert backend.run_trial(request(0, ROWS[3])).backend == "replay"


def test_recorded_outcomes_and_several_trials_of_one_set_in_turn(authors_dir: Path) -> None:
    with ReplayBackend(authors_dir) as backend:
        outcomes = [backend.run_trial(request(i, ROWS[0])).outcome for i in range(5)]
        assert outcomes == [Outcome.SUCCESS, Outcome.FAILURE, Outcome.SUCCESS, Outcome.FAILURE,
                            Outcome.SUCCESS]
        partial = backend.run_trial(request(9, ROWS[1]))
        assert partial.outcome is Outcome.PARTIAL
        assert Z_SUCCESS_M < partial.final_z_m < Z_PARTIAL_M
        first = backend.run_trial(request(10, ROWS[0]))
        assert "recorded trial 2 of 2" in first.detail


def test_sets_compared_at_the_datas_resolution(authors_dir: Path) -> None:
    data = ReplayData.load(authors_dir)
    assert data.decimals == (0, 0, 0, 0, 0, 0, 1, 1)
    with ReplayBackend(data) as backend:
        near = ROWS[1] + np.array([0.3, -0.4, 0.2, 0.1, 0.4, -0.2, -0.04, 0.03])
        assert backend.run_trial(request(0, near)).outcome is Outcome.PARTIAL
        off = ROWS[1] + np.array([0.0, 1.0, 0, 0, 0, 0, 0, 0])
        assert backend.run_trial(request(1, off)).outcome is Outcome.REJECTED


def test_set_not_in_the_data_is_rejected_without_running(authors_dir: Path) -> None:
    samples: list[WrenchSample] = []
    with ReplayBackend(authors_dir, time_scale=1.0) as backend:
        started = time.monotonic()
        report = backend.run_trial(request(0, [500, 500, 500, 50, 50, 50, 0.5, 0.5]),
                                   samples.append)
        elapsed = time.monotonic() - started
        assert report.outcome is Outcome.REJECTED and not report.started
        assert report.detail.startswith(NOT_IN_DATA)
        assert report.wrench_samples == 0 and samples == []
        assert elapsed < 22.0 / 2, "a refusal does not play a 22 s trial at time scale 1"
        # Another peg's data does not answer either.
        other = backend.run_trial(request(1, ROWS[0], peg="triangle"))
        assert other.outcome is Outcome.REJECTED


def test_series_is_deterministic_and_ends_where_the_outcome_says(authors_dir: Path) -> None:
    def run() -> tuple[object, list[WrenchSample]]:
        samples: list[WrenchSample] = []
        with ReplayBackend(authors_dir, seed=4, wrench_rate_hz=100.0) as backend:
            return backend.run_trial(request(3, ROWS[0]), samples.append), samples

    first, series = run()
    second, again = run()
    assert first.outcome is Outcome.SUCCESS and first.final_z_m < Z_SUCCESS_M
    assert series == again and len(series) == first.wrench_samples > 1000
    assert min(s.tcp_z_m for s in series) == pytest.approx(first.final_z_m)
    assert first.peak_force[2] > 0.0


def test_time_scale_paces_like_sim(authors_dir: Path) -> None:
    with ReplayBackend(authors_dir, time_scale=0.05, wrench_rate_hz=0.0) as backend:
        started = time.monotonic()
        report = backend.run_trial(request(0, ROWS[3]))
        elapsed = time.monotonic() - started
    assert report.outcome is Outcome.FAILURE
    assert elapsed >= 0.05 * report.duration_s * 0.95


def test_aborted_trial_does_not_use_up_its_recorded_answer(authors_dir: Path) -> None:
    with ReplayBackend(authors_dir, time_scale=1.0) as backend:
        box: list = []
        thread = threading.Thread(target=lambda: box.append(backend.run_trial(request(0, ROWS[0]))))
        thread.start()
        time.sleep(0.3)
        backend.abort()
        thread.join(10.0)
        assert box and box[0].outcome is Outcome.ABORTED
        backend.time_scale = 0.0
        assert backend.run_trial(request(1, ROWS[0])).outcome is Outcome.SUCCESS


def test_campaign_directory_gives_outcome_and_recorded_depth(tmp_path: Path) -> None:
    from pegimp_ros.campaign.store import RESULT_COLUMNS, RESULTS_FILE, ResultRow

    rows = [ResultRow(i, "hexagon", ImpedanceParameters.from_sequence(ROWS[i]), outcome, 1,
                      20.0, depth, -0.154 - depth, "sim", "cell0", "", 0.0)
            for i, (outcome, depth) in enumerate([("SUCCESS", 0.058), ("PARTIAL", 0.035),
                                                  ("REJECTED", math.nan)])]
    with open(tmp_path / RESULTS_FILE, "w", encoding="utf-8") as handle:
        handle.write(",".join(RESULT_COLUMNS) + "\n")
        for row in rows:
            handle.write(",".join(row.as_csv_row()) + "\n")
    data = ReplayData.load(tmp_path)
    assert len(data) == 2, "a REJECTED row is no recorded trial"
    with ReplayBackend(data) as backend:
        report = backend.run_trial(request(0, ROWS[0], peg="hexagon"))
        assert report.outcome is Outcome.SUCCESS
        assert report.final_z_m == pytest.approx(-0.154 - 0.058)
        assert report.insertion_depth_m == pytest.approx(0.058)
        assert backend.run_trial(request(1, ROWS[3], peg="hexagon")).outcome is Outcome.REJECTED


def test_bad_sources_fail_with_the_path(tmp_path: Path) -> None:
    with pytest.raises(ReplayDataError, match="does not exist"):
        ReplayData.load(tmp_path / "missing")
    with pytest.raises(ReplayDataError, match=str(tmp_path)):
        ReplayData.load(tmp_path)  # empty directory
    (tmp_path / "parameters_square.txt").write_text("not the authors' format\r\n")
    with pytest.raises(ReplayDataError, match="header"):
        ReplayData.load(tmp_path)


def test_authors_data_replays_every_recorded_outcome(paper_data_dir: Path) -> None:
    from pegimp_ros.core.paper_data import read_paper_file

    trials = read_paper_file(paper_data_dir / "parameters_hex.txt")
    rng = np.random.default_rng(0)
    picks = np.concatenate([rng.choice(np.flatnonzero(trials.success), 5, replace=False),
                            rng.choice(np.flatnonzero(~trials.partial), 5, replace=False)])
    with ReplayBackend(paper_data_dir, wrench_rate_hz=0.0) as backend:
        for trial_id, index in enumerate(picks):
            report = backend.run_trial(request(trial_id, trials.x[index], peg="hexagon"))
            expected = (Outcome.SUCCESS if trials.success[index] else Outcome.FAILURE)
            assert report.outcome is expected
        assert {backend.run_trial(request(20, trials.x[picks[0]], peg="hexagon")).outcome,
                backend.run_trial(request(21, trials.x[picks[5]], peg="hexagon")).outcome} == {
                    Outcome.SUCCESS, Outcome.FAILURE}


def test_bag_source_replays_its_trial_results(authors_dir: Path, tmp_path: Path) -> None:
    from pegimp_ros.cli.main import main

    bag = tmp_path / "bag"
    assert main(["bag", "import-paper", str(authors_dir), "--out", str(bag)]) == 0
    with ReplayBackend(bag) as backend:
        assert len(backend.data) == len(ROWS)
        assert [backend.run_trial(request(i, ROWS[0])).outcome for i in range(2)] == [
            Outcome.SUCCESS, Outcome.FAILURE]
        assert backend.run_trial(request(2, ROWS[1])).outcome is Outcome.PARTIAL
        assert backend.run_trial(request(3, ROWS[1], peg="cylinder")).outcome is \
            Outcome.REJECTED
