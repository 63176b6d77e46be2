"""Campaign core without ROS: designs, plan, store (resume, torn rows, refusal), state machine."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.designs import (
    PAPER_DESIGN_SIZE,
    paper_categories,
    paper_design,
    read_design_file,
    uniform_design,
)
from pegimp_ros.campaign.lock import CampaignLock, CampaignLockedError
from pegimp_ros.campaign.notices import NoticeKind
from pegimp_ros.campaign.plan import SuggestedSets, SuggestRequest, build_plan
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun, RunEnd
from pegimp_ros.campaign.store import (
    ATTEMPTS_FILE,
    RESULTS_FILE,
    CampaignStore,
    read_attempt_rows,
    read_results,
)
from pegimp_ros.core.impedance import (
    CATEGORY_BINS,
    PARAMETER_NAMES,
    ImpedanceParameters,
    category_of,
    validate_array,
)
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.core.paper_data import write_paper_file


def config(tmp_path: Path, **changes) -> CampaignConfig:
    values = dict(campaign_id="t", pegs=("square",), design="uniform", count=12,
                  output_dir=str(tmp_path / "campaign"), seed=4)
    values.update(changes)
    return CampaignConfig(**values)


# --- designs ------------------------------------------------------------------------------------
def test_paper_design_is_the_stratified_grid_in_loop_order():
    design = paper_design(7)
    assert design.shape == (PAPER_DESIGN_SIZE, 8) == (6561, 8)
    categories = paper_categories()
    assert tuple(categories[1]) == (0, 0, 0, 0, 0, 0, 0, 1)  # damp_r innermost
    assert tuple(categories[3**7]) == (1, 0, 0, 0, 0, 0, 0, 0)  # k_x outermost
    for column, name in enumerate(PARAMETER_NAMES):
        found = np.array([category_of(name, v) for v in design[:, column]])
        assert (found == categories[:, column]).all(), name
        if name.startswith("zeta"):
            assert np.allclose(design[:, column] * 10, np.round(design[:, column] * 10))
        else:
            assert (design[:, column] == np.round(design[:, column])).all()
    # Every value of a category's grid can be drawn (e.g. both 5 and 10 Nm/rad).
    small_k_a = design[categories[:, 3] == 0, 3]
    assert set(small_k_a) == {5.0, 6.0, 7.0, 8.0, 9.0, 10.0}
    assert CATEGORY_BINS["k_a"][0].high == 10


def test_designs_are_seeded():
    assert (paper_design(1) == paper_design(1)).all()
    assert not (paper_design(1) == paper_design(2)).all()
    uniform = uniform_design(500, 3)
    assert (uniform == uniform_design(500, 3)).all()
    assert validate_array(uniform).all()


def test_file_designs_csv_yaml_and_authors_txt(tmp_path):
    rows = np.array([[100, 200, 900, 10, 100, 150, 0.2, 0.8], [60, 60, 60, 6, 6, 6, 0.1, 0.1]])
    csv_path = tmp_path / "sets.csv"
    with open(csv_path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["peg", "k_x", "k_y", "k_z", "k_A", "k_B", "k_C", "damp_t", "damp_r"])
        writer.writerow(["square", *rows[0]])
        writer.writerow(["hexagon", *rows[1]])
    x, pegs = read_design_file(csv_path)
    assert np.allclose(x, rows) and pegs == ["square", "hexagon"]
    yaml_path = tmp_path / "sets.yaml"
    yaml_path.write_text("trials:\n" + "".join(
        "  - {" + ", ".join(f"{n}: {v}" for n, v in zip(PARAMETER_NAMES, row)) + "}\n"
        for row in rows))
    x, pegs = read_design_file(yaml_path)
    assert np.allclose(x, rows) and pegs is None
    txt_path = tmp_path / "parameters_hex.txt"
    write_paper_file(txt_path, rows, np.array([True, False]), np.array([True, True]))
    x, pegs = read_design_file(txt_path)
    assert np.allclose(x, rows) and pegs == ["hexagon", "hexagon"]


def test_a_design_csv_with_a_bom_reads_as_without(tmp_path):
    """Excel's "CSV UTF-8" starts with a byte order mark; its first column is still k_x."""
    text = "k_x,k_y,k_z,k_a,k_b,k_c,zeta_t,zeta_r\n100,200,900,10,100,150,0.2,0.8\n"
    plain, excel = tmp_path / "plain.csv", tmp_path / "excel.csv"
    plain.write_text(text, encoding="utf-8")
    excel.write_text(text, encoding="utf-8-sig")
    assert excel.read_bytes().startswith(b"\xef\xbb\xbf")
    x, pegs = read_design_file(excel)
    assert np.array_equal(x, read_design_file(plain)[0]) and pegs is None
    plan = build_plan(config(tmp_path, design="file", design_file=str(excel)))
    assert [trial.parameters.k_x for trial in plan] == [100.0]


def test_file_design_plan_checks_pegs_and_ranges(tmp_path):
    path = tmp_path / "sets.csv"
    path.write_text("peg,k_x,k_y,k_z,k_a,k_b,k_c,zeta_t,zeta_r\n"
                    "cylinder,100,200,900,10,100,150,0.2,0.8\n")
    with pytest.raises(CampaignConfigError, match="cylinder"):
        build_plan(config(tmp_path, design="file", design_file=str(path)))
    path.write_text("k_x,k_y,k_z,k_a,k_b,k_c,zeta_t,zeta_r\n100,200,1900,10,100,150,0.2,0.8\n")
    with pytest.raises(CampaignConfigError, match="k_z = 1900"):
        build_plan(config(tmp_path, design="file", design_file=str(path)))


# --- configuration ------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, message", [
    ({"pegs": ("octagon",)}, "unknown peg 'octagon'"),
    ({"pegs": ()}, "no peg"),
    ({"design": "grid"}, "unknown design 'grid'"),
    ({"count": 0}, "count > 0"),
    ({"repeats": 0}, "repeats"),
    ({"cells": ("cell 1",)}, "namespace"),
    ({"trial_timeout_s": math.nan}, "trial_timeout_s"),
    ({"design": "file"}, "design_file"),
])
def test_bad_configs_fail_with_a_clear_message(tmp_path, changes, message):
    with pytest.raises(CampaignConfigError, match=message):
        config(tmp_path, **changes)


def test_unwritable_output_directory_is_refused(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(CampaignConfigError, match="cannot create output directory"):
        CampaignStore.open(config(tmp_path, output_dir=str(blocker / "sub")),
                           lambda: build_plan(config(tmp_path)))


# --- store ----------------------------------------------------------------------------------------
def finish(run: CampaignRun, cell: str, outcome: Outcome = Outcome.FAILURE) -> int:
    (dispatch,) = [d for d in run.next_dispatches_for((cell,))]
    run.on_result(cell, AttemptResult(dispatch.trial.trial_id, dispatch.attempt, outcome,
                                           backend="sim"))
    return dispatch.trial.trial_id


def texts(run: CampaignRun) -> list[str]:
    """The run's notices as the log shows them."""
    return [notice.text() for notice in run.notices]


def test_resume_runs_every_trial_exactly_once(tmp_path):
    cfg = config(tmp_path)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        first = [finish(run, "") for _ in range(5)]
        # A trial in flight when the process dies is not recorded ...
        run.next_dispatches_for(("",))
    with CampaignStore.open(cfg, lambda: pytest.fail("plan must be read back")) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        rest = []
        while not run.finished:
            rest.append(finish(run, ""))
    assert first == list(range(5)) and rest == list(range(5, 12))  # ... so it runs again
    rows = read_results(Path(cfg.output_dir) / RESULTS_FILE)
    assert sorted(rows) == list(range(12))


def test_torn_last_row_is_dropped_and_rerun(tmp_path):
    cfg = config(tmp_path)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        for _ in range(3):
            finish(run, "")
    path = Path(cfg.output_dir) / RESULTS_FILE
    with open(path, "a") as handle:
        handle.write("3,square,100.0,2")  # a crash in the middle of a row
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        assert sorted(store.finished) == [0, 1, 2]
        run = CampaignRun(store, ("",), 10.0, 2)
        assert finish(run, "") == 3
    assert sorted(read_results(path)) == [0, 1, 2, 3]


def test_directory_of_another_config_is_refused_not_overwritten(tmp_path):
    cfg = config(tmp_path)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        finish(CampaignRun(store, ("",), 10.0, 2), "")
    before = (Path(cfg.output_dir) / RESULTS_FILE).read_bytes()
    other = config(tmp_path, seed=5)
    with pytest.raises(CampaignConfigError, match="seed: 4 there, 5 now"):
        CampaignStore.open(other, lambda: build_plan(other))
    with pytest.raises(CampaignConfigError, match="already holds a campaign"):
        CampaignStore.open(cfg, lambda: build_plan(cfg), resume=False)
    assert (Path(cfg.output_dir) / RESULTS_FILE).read_bytes() == before
    # The limit may change between runs: it does not change what the campaign is.
    CampaignStore.open(config(tmp_path, limit=3), lambda: build_plan(cfg)).close()


# --- state machine ------------------------------------------------------------------------------
def test_attempts_log_says_whether_a_result_came_also_in_older_files(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=3)
    path = Path(cfg.output_dir) / ATTEMPTS_FILE
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2, clock=lambda: now[0])
        run.next_dispatches_for(("",))
        now[0] += 1000.0
        run.on_tick()  # the cell never answered
        now[0] += 1000.0
        finish(run, "")
    rows = read_attempt_rows(path)
    assert [(r.outcome, r.result_received) for r in rows] == [("ABORTED", False),
                                                              ("FAILURE", True)]
    assert path.read_text().splitlines()[0].endswith(",result_received")
    # A file written before the column: the scheduler's timeout detail tells, and appending
    # to it keeps its columns.
    old = [line.rsplit(",", 1)[0] for line in path.read_text().splitlines()]
    path.write_text("\n".join(old) + "\n")
    assert [r.result_received for r in read_attempt_rows(path)] == [False, True]
    with CampaignStore.open(cfg, lambda: pytest.fail("plan is read back")) as store:
        finish(CampaignRun(store, ("",), 10.0, 2), "")
    assert all(line.count(",") == old[0].count(",") for line in path.read_text().splitlines())
    assert [r.result_received for r in read_attempt_rows(path)] == [False, True, True]


def test_aborted_attempts_are_not_outcomes_and_trial_is_set_aside(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=2)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, max_retries=1, clock=lambda: now[0])
        assert finish(run, "", Outcome.ABORTED) == 0
        assert run.next_dispatches_for(("",)) == []  # the cell backs off after an abort
        now[0] += 1.01
        (retry,) = run.next_dispatches_for(("",))
        assert retry.trial.trial_id == 0 and retry.attempt == 2
        run.on_result("", AttemptResult(0, 2, Outcome.ABORTED, detail="connection lost"))
        assert 0 not in store.finished  # aborted twice: set aside, never an outcome
        assert [n.kind for n in run.notices] == [NoticeKind.CELL_FAILING,
                                                 NoticeKind.TRIAL_SET_ASIDE]
        assert texts(run)[-1] == ("trial 0 aborted 2 times (connection lost); set aside for "
                                  "this run (--resume tries it again)")
        now[0] += 2.01
        assert finish(run, "", Outcome.SUCCESS) == 1
        assert run.finished and not run.complete and run.not_run() == [0]
        assert run.progress.aborted_attempts == 2 and run.progress.trials_not_run == 1
        assert run.end() is RunEnd.STOPPED and run.progress.trials_not_run == 1
    attempts = read_attempt_rows(Path(cfg.output_dir) / ATTEMPTS_FILE)
    assert [(a.trial_id, a.attempt, a.outcome) for a in attempts] == [
        (0, 1, "ABORTED"), (0, 2, "ABORTED"), (1, 1, "SUCCESS")]
    assert set(read_results(Path(cfg.output_dir) / RESULTS_FILE)) == {1}
    # A resumed run tries the set-aside trial again, with attempt numbers going on.
    with CampaignStore.open(cfg, lambda: pytest.fail("plan is read back")) as store:
        run = CampaignRun(store, ("",), 10.0, max_retries=1)
        (dispatch,) = run.next_dispatches_for(("",))
        assert (dispatch.trial.trial_id, dispatch.attempt) == (0, 3)
        run.on_result("", AttemptResult(0, 3, Outcome.PARTIAL))
        assert run.finished and run.complete and store.finished[0].attempts == 3
        assert run.end() is RunEnd.COMPLETE


def test_unreachable_cell_backs_off_without_using_up_retries(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=3)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("/a", "/b"), 10.0, max_retries=0, clock=lambda: now[0],
                          max_outage_s=100.0, wall_clock=lambda: 1e9 + now[0])
        waits = []
        for _ in range(7):  # /a's robot is unreachable: the trial never starts there
            (dispatch,) = run.next_dispatches_for(("/a",))
            run.on_result("/a", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                                   Outcome.ABORTED, "robot unreachable",
                                                   started=False))
            (waiting,) = run.waiting()
            waits.append(round(waiting.retry_in_s))
            assert waiting.cell == "/a" and "unreachable" in waiting.reason
            now[0] += waiting.retry_in_s + 0.01
        assert waits == [1, 2, 4, 8, 16, 30, 30]
        assert any("next try at" in n and "in 30 s" in n for n in texts(run))
        failing = run.notices[-1]
        assert (failing.kind, failing.cell, failing.failures) == (NoticeKind.CELL_FAILING, "/a", 7)
        retry_at = time.strftime("%H:%M:%S", time.localtime(failing.retry_at))
        assert failing.text(lambda cell: f"{cell} (robot-a:30001)") == (
            f"cell /a (robot-a:30001): 7 failed attempts in a row (last: aborted: robot "
            f"unreachable); next try at {retry_at} (in 30 s)")
        run.notices.clear()
        assert not store.finished and run.progress.trials_not_run == 0  # not the trial's fault
        # /b works meanwhile; /a comes back and carries on.
        (dispatch,) = run.next_dispatches_for(("/b",))
        run.on_result("/b", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                               Outcome.SUCCESS))
        (dispatch,) = run.next_dispatches_for(("/a",))
        run.on_result("/a", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                               Outcome.FAILURE))
        assert run.waiting() == [] and texts(run) == [
            "cell /a is back after 7 failed attempts (91 s)"]
        assert run.notices[0].kind is NoticeKind.CELL_BACK
        assert len(store.finished) == 2


def test_max_outage_ends_the_run_with_trials_left(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=4)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, max_retries=2, clock=lambda: now[0],
                          max_outage_s=20.0)
        while not run.finished:
            for dispatch in run.next_dispatches_for(("",)):
                run.on_result("", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                                     Outcome.ABORTED, "unreachable",
                                                     started=False))
            now[0] += 0.5
            assert now[0] < 100.0, "the run did not stop"
        assert run.stopped_by_outage and 20.0 < now[0] < 40.0
        assert run.notices[-1].kind is NoticeKind.OUTAGE_STOP
        assert texts(run)[-1] == ("every cell has failed for more than 20 s (--max-outage); "
                                  "stopping")
        assert not store.finished and len(run.not_run()) == 4
        assert run.progress.trials_not_run == 0  # none kept aborting: the cells were out
        assert run.end() is RunEnd.STOPPED and run.progress.trials_not_run == 4


def test_busy_rejection_retries_and_invalid_rejection_is_an_outcome(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=2)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, max_retries=0, clock=lambda: now[0])
        (dispatch,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(0, dispatch.attempt, Outcome.REJECTED, "busy",
                                             started=False))
        assert run.next_dispatches_for(("",)) == [] and 0 not in store.finished
        now[0] += 0.51
        (dispatch,) = run.next_dispatches_for(("",))
        assert (dispatch.trial.trial_id, dispatch.attempt) == (0, 2)
        run.on_result("", AttemptResult(0, 2, Outcome.REJECTED, "invalid_parameters",
                                             started=False, invalid=True))
        assert store.finished[0].outcome == "REJECTED"
        assert finish(run, "", Outcome.FAILURE) == 1 and run.complete


def test_sample_counts_are_recorded_and_read_back(tmp_path):
    cfg = config(tmp_path, count=2)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        for received in (50, 47):
            (dispatch,) = run.next_dispatches_for(("",))
            run.on_result("", AttemptResult(dispatch.trial.trial_id, dispatch.attempt,
                                                 Outcome.SUCCESS, wrench_samples=received,
                                                 wrench_samples_expected=50))
    rows = read_results(Path(cfg.output_dir) / RESULTS_FILE)
    assert rows[0].samples_complete and not rows[1].samples_complete
    assert (rows[1].wrench_samples, rows[1].wrench_samples_expected) == (47, 50)


def test_duplicate_ledger_row_counts_once_with_its_last_row_and_warns(tmp_path, caplog):
    cfg = config(tmp_path, count=3)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2)
        finish(run, "", Outcome.SUCCESS)
        finish(run, "", Outcome.FAILURE)
    path = Path(cfg.output_dir) / RESULTS_FILE
    lines = path.read_text().splitlines(keepends=True)
    second = lines[1].replace("SUCCESS", "FAILURE")
    path.write_text("".join(lines) + second)  # trial 0 again, with another outcome
    with caplog.at_level("WARNING"), CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        assert store.finished[0].outcome == "FAILURE" and sorted(store.finished) == [0, 1]
        run = CampaignRun(store, ("",), 10.0, 2)
        assert finish(run, "") == 2 and run.complete
    assert "trial 0 appears again" in caplog.text


def test_one_writer_per_campaign_directory(tmp_path):
    import os
    import socket
    import subprocess
    import sys

    directory = tmp_path / "campaign"
    directory.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\n"
         "from pegimp_ros.campaign.lock import CampaignLock\n"
         f"lock = CampaignLock.acquire({str(directory)!r})\n"
         "print('locked', flush=True)\ntime.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(CampaignLockedError) as refused:
            CampaignLock.acquire(directory)
        message = str(refused.value)
        assert f"pid {holder.pid}" in message and socket.gethostname() in message
        assert "\n" not in message
        holder.kill()  # SIGKILL: the OS releases the lock with the process
        holder.wait(timeout=5)
        with CampaignLock.acquire(directory, wait_s=2.0) as lock:
            assert f"pid {os.getpid()}" in (directory / ".lock").read_text()
            assert lock.fd >= 0
    finally:
        holder.kill()
        holder.wait(timeout=5)


def test_lost_result_times_out_and_retries_on_any_cell(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=3)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("/a", "/b"), 1.0, max_retries=2, clock=lambda: now[0])
        dispatches = run.next_dispatches_for(("/a", "/b"))
        assert [(d.cell, d.trial.trial_id) for d in dispatches] == [("/a", 0), ("/b", 1)]
        run.on_result("/b", AttemptResult(1, 1, Outcome.FAILURE))
        now[0] = 100.0  # /a never answers
        assert run.on_tick() == []
        again = run.next_dispatches_for(("/a", "/b"))  # /a backs off after the lost result
        assert [(d.cell, d.trial.trial_id, d.attempt) for d in again] == [("/b", 0, 2)]
        now[0] += 1.01
        again = run.next_dispatches_for(("/a", "/b"))
        assert [(d.cell, d.trial.trial_id, d.attempt) for d in again] == [("/a", 2, 1)]
        # The late answer of the first attempt still counts, once; the retry's is ignored.
        assert run.on_result("/a", AttemptResult(0, 1, Outcome.SUCCESS)) is not None
        assert run.on_result("/b", AttemptResult(0, 2, Outcome.FAILURE)) is None
        run.on_result("/a", AttemptResult(2, 1, Outcome.FAILURE))
        assert run.finished and sorted(store.finished) == [0, 1, 2]
        assert store.finished[0].outcome == "SUCCESS"


def test_limit_stops_after_that_many_trials(tmp_path):
    cfg = config(tmp_path, limit=4)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2, limit=4)
        while not run.finished:
            finish(run, "")
        assert len(store.finished) == 4 and not run.complete
        assert run.end() is RunEnd.AT_LIMIT and run.progress.trials_not_run == 0


def test_plan_orders_pegs_then_repeats_and_validates():
    cfg = CampaignConfig(campaign_id="p", pegs=("triangle", "cylinder"), design="paper",
                         output_dir="/unused", repeats=2, seed=1)
    plan = build_plan(cfg)
    assert len(plan) == 2 * 2 * 6561
    assert [t.trial_id for t in plan[:3]] == [0, 1, 2]
    assert plan[0].peg == "triangle" and plan[-1].peg == "cylinder"
    assert plan[0].parameters == plan[6561].parameters  # the repeat runs the same set
    assert plan[0].parameters != plan[2 * 6561].parameters  # each peg draws its own
    assert isinstance(plan[0].parameters, ImpedanceParameters)


def test_recorded_campaign_counts_a_trial_once_the_bag_has_it(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=3)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2, clock=lambda: now[0], confirm_recording=True,
                          confirm_timeout_s=5.0)
        (first,) = run.next_dispatches_for(("",))
        assert run.on_result("", AttemptResult(0, first.attempt, Outcome.SUCCESS)) is None
        assert 0 not in store.finished and not run.finished
        row = run.on_recorded(0, first.attempt)
        assert row is not None and store.finished[0].outcome == "SUCCESS"
        # The recorder died before flushing trial 1's result: it is never confirmed, so the
        # trial runs again (attempt 2), and that one is confirmed.
        (second,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(1, second.attempt, Outcome.FAILURE))
        (third,) = run.next_dispatches_for(("",))
        assert third.trial.trial_id == 2
        run.on_recorded(2, third.attempt)  # confirmed before the result reached us
        assert run.on_result("", AttemptResult(2, third.attempt, Outcome.PARTIAL))
        now[0] += 5.1
        run.on_tick()
        assert any("not confirmed in the bag" in n for n in texts(run))
        (again,) = run.next_dispatches_for(("",))
        assert (again.trial.trial_id, again.attempt) == (1, 2)
        run.on_result("", AttemptResult(1, 2, Outcome.FAILURE))
        assert run.on_recorded(1, 2) is not None
        assert run.finished and run.complete and store.finished[1].attempts == 2


def attempts_of(store: CampaignStore) -> dict[int, int]:
    counts: dict[int, int] = {}
    for row in read_attempt_rows(store.directory / ATTEMPTS_FILE):
        counts[row.trial_id] = counts.get(row.trial_id, 0) + 1
    return counts


def test_a_late_confirmation_never_runs_a_trial_again(tmp_path):
    """Cell 1's result is repaired late by DDS while cell 2's later ones are confirmed at once:
    it is waited for, however long, and every trial runs once."""
    now = [0.0]
    cfg = config(tmp_path, count=8, cells=("/c1", "/c2"))
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, cfg.cells, 10.0, 2, clock=lambda: now[0],
                          confirm_recording=True, confirm_timeout_s=10.0)
        run.set_recorders(frozenset({b"recorder-1"}))
        first = {d.cell: d for d in run.next_dispatches_for(cfg.cells)}
        late = first["/c1"]
        run.on_result("/c1", AttemptResult(late.trial.trial_id, late.attempt, Outcome.SUCCESS))
        flight = first["/c2"]
        for _ in range(6):  # cell 2 goes on, each of its results confirmed at once
            now[0] += 3.0
            run.on_result("/c2", AttemptResult(flight.trial.trial_id, flight.attempt,
                                               Outcome.FAILURE))
            assert run.on_recorded(flight.trial.trial_id, flight.attempt) is not None
            run.on_recorder_flushed()
            run.on_tick()
            dispatched = {d.cell: d for d in run.next_dispatches_for(("/c2",))}
            flight = dispatched["/c2"]
        assert now[0] - 0.0 > 10.0 + 2.0  # past the timeout, later results confirmed
        assert not any(n.kind is NoticeKind.CONFIRM_LOST for n in run.notices), texts(run)
        assert any(f"trial {late.trial.trial_id}: waiting" in n for n in texts(run))
        assert late.trial.trial_id not in store.finished
        # The late confirmation comes: the trial counts, with its one attempt.
        row = run.on_recorded(late.trial.trial_id, late.attempt)
        assert row is not None and row.attempts == 1
        assert max(attempts_of(store).values()) == 1


def test_a_stalled_recorder_is_waited_for_however_long(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=2)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2, clock=lambda: now[0], confirm_recording=True,
                          confirm_timeout_s=5.0)
        run.set_recorders(frozenset({b"recorder-1"}))
        (first,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(0, first.attempt, Outcome.SUCCESS))
        for _ in range(60):  # ten minutes of a recorder that flushes nothing (a disk stall)
            now[0] += 10.0
            run.on_tick()
        assert any("waiting 10 s for the recorder" in n for n in texts(run))
        assert not any(n.kind is NoticeKind.CONFIRM_LOST for n in run.notices)
        (second,) = run.next_dispatches_for(("",))
        assert second.trial.trial_id == 1  # trial 0 is not run again
        assert run.on_recorded(0, first.attempt) is not None
        assert store.finished[0].attempts == 1


def test_a_result_the_recorder_never_got_runs_again(tmp_path):
    """Lost for real with a live recorder: a later result of the same cell is confirmed (one
    writer's samples arrive in order), or the recorder flushed a minute without it."""
    now = [0.0]
    cfg = config(tmp_path, count=4)
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, ("",), 10.0, 2, clock=lambda: now[0], confirm_recording=True,
                          confirm_timeout_s=5.0)
        run.set_recorders(frozenset({b"recorder-1"}))
        (first,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(0, first.attempt, Outcome.PARTIAL))
        (second,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(1, second.attempt, Outcome.SUCCESS))
        assert run.on_recorded(1, second.attempt) is not None
        now[0] += 5.1
        run.on_tick()
        assert any("trial 0" in n and "never got it" in n for n in texts(run))
        (again,) = run.next_dispatches_for(("",))
        assert (again.trial.trial_id, again.attempt) == (0, 2)
        assert run.on_result("", AttemptResult(0, 2, Outcome.PARTIAL)) is None
        assert run.on_recorded(0, 2) is not None and store.finished[0].attempts == 2
        # The cell's last result, its bridge gone before the recorder had it: nothing later
        # shows it, but the recorder flushes on without it for a minute.
        (third,) = run.next_dispatches_for(("",))
        run.on_result("", AttemptResult(third.trial.trial_id, third.attempt, Outcome.FAILURE))
        for _ in range(59):
            now[0] += 1.0
            run.on_recorder_flushed()
            run.on_tick()
        assert not any("flushed its bag" in n for n in texts(run))
        run.on_recorder_flushed()
        run.on_tick()
        assert any(f"trial {third.trial.trial_id}" in n and "flushed its bag 60 times" in n
                   for n in texts(run))
        assert run.next_dispatches_for(("",))[0].trial.trial_id == third.trial.trial_id


def test_the_summary_says_which_trials_ran_more_than_once_and_why():
    from pegimp_ros.campaign.store import AttemptRow
    from pegimp_ros.campaign.summary import rerun_line

    def row(trial_id: int, attempt: int, outcome: str, started: bool = True,
            received: bool = True) -> AttemptRow:
        return AttemptRow(trial_id, attempt, "/", outcome, started, "", 0.0, received)

    once = [row(0, 1, "SUCCESS"), row(1, 1, "REJECTED", started=False), row(1, 2, "FAILURE")]
    assert rerun_line(once) == "re-runs: 0 (every trial of this run ran once)"
    again = once + [row(2, 1, "PARTIAL"), row(2, 2, "PARTIAL"), row(3, 1, "ABORTED"),
                    row(3, 2, "SUCCESS"), row(4, 1, "FAILURE"), row(4, 2, "FAILURE"),
                    row(5, 1, "ABORTED", received=False), row(5, 2, "FAILURE")]
    assert rerun_line(again, recorder_restarts=1) == (
        "re-runs: 4 trials ran more than once (2: its result did not reach the bag (the "
        "recorder restarted 1 time without it); 1: aborted on the robot; 1: no result in time)")


def write_bag(directory: Path, campaign: str, results: list[tuple[int, int]]) -> None:
    """A finished bag (with its metadata) holding TrialResults (trial id, outcome code)."""
    from rclpy.serialization import serialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag.writer import BagWriter

    with BagWriter(directory) as bag:
        bag.add_topic("/pegimp/trial_result", "pegimp_msgs/msg/TrialResult")
        for stamp, (trial_id, outcome) in enumerate(results, start=1):
            msg = TrialResult(campaign_id=campaign, trial_id=trial_id, attempt=1,
                              peg="square", outcome=outcome)
            bag.write("/pegimp/trial_result", serialize_message(msg), stamp)


def test_a_recorder_restart_reruns_only_results_missing_from_every_bag(tmp_path):
    now = [0.0]
    cfg = config(tmp_path, count=6, cells=("/c1", "/c2"))
    with CampaignStore.open(cfg, lambda: build_plan(cfg)) as store:
        run = CampaignRun(store, cfg.cells, 10.0, 2, clock=lambda: now[0],
                          confirm_recording=True, confirm_timeout_s=5.0)
        run.set_recorders(frozenset({b"recorder-1"}))
        flushed, lost = run.next_dispatches_for(cfg.cells)
        run.on_result(flushed.cell, AttemptResult(flushed.trial.trial_id, 1, Outcome.SUCCESS))
        run.on_result(lost.cell, AttemptResult(lost.trial.trial_id, 1, Outcome.FAILURE))
        # recorder-1 dies: it had flushed one result (its confirmation died with it), not the
        # other; its bag is recovered (metadata written) before recorder-2 starts.
        run.set_recorders(frozenset())
        now[0] += 30.0
        run.on_tick()
        assert not any(n.kind is NoticeKind.CONFIRM_LOST for n in run.notices)  # no recorder
        write_bag(store.directory / "bag", cfg.campaign_id, [(flushed.trial.trial_id, 1)])
        # recorder-2 runs; the dead recorder-1 is still in the graph (until its lease ends),
        # and recorder-2 confirms later results of both cells.
        run.set_recorders(frozenset({b"recorder-1", b"recorder-2"}))
        for dispatch in run.next_dispatches_for(cfg.cells):
            run.on_result(dispatch.cell, AttemptResult(dispatch.trial.trial_id, 1,
                                                       Outcome.FAILURE))
            assert run.on_recorded(dispatch.trial.trial_id, 1) is not None
        run.on_tick()
        assert store.finished[flushed.trial.trial_id].attempts == 1  # found in the old bag
        assert any(f"trial {flushed.trial.trial_id}" in n and "does not run again" in n
                   for n in texts(run))
        assert any(f"trial {lost.trial.trial_id}" in n and "restarted" in n
                   for n in texts(run))
        dispatches = run.next_dispatches_for(cfg.cells)
        assert (dispatches[0].trial.trial_id, dispatches[0].attempt) == (lost.trial.trial_id, 2)


# --- the suggested design -----------------------------------------------------------------------
def test_suggested_sets_are_asked_in_seeded_batches_and_planned_in_order(tmp_path):
    """Each peg is asked for its sets in batches of at most 1000, seeded (seed + peg index)
    and then the next seeds; a short answer is topped up by the next request."""
    cfg = config(tmp_path, design="suggested", count=2500, pegs=("square", "triangle"),
                 seed=7, min_probability=0.6)
    sets = SuggestedSets(cfg)
    asked: list[SuggestRequest] = []
    answers = []
    while (request := sets.next_request()) is not None:
        asked.append(request)
        rows = uniform_design(min(request.count, 900), request.seed)  # at most 900 an answer
        answers.append(rows)
        peg_done = sets.take(request, rows.tolist(), "")
        assert peg_done == (sets.received(request.peg) == 2500)
    assert [(r.peg, r.count, r.seed) for r in asked] == [
        ("square", 1000, 8), ("square", 1000, 9), ("square", 700, 10),
        ("triangle", 1000, 7), ("triangle", 1000, 8), ("triangle", 700, 9)]
    assert {r.min_probability for r in asked} == {0.6}
    plan = build_plan(cfg, sets.suggest)
    assert [t.peg for t in plan] == ["square"] * 2500 + ["triangle"] * 2500
    expected = np.concatenate(answers)
    assert np.allclose([t.parameters.as_array() for t in plan], expected)


def test_suggested_sets_refuse_an_error_or_an_empty_answer(tmp_path):
    sets = SuggestedSets(config(tmp_path, design="suggested", count=3))
    request = sets.next_request()
    assert request is not None
    with pytest.raises(CampaignConfigError,
                       match="could not suggest 3 sets for square: no feasible set"):
        sets.take(request, uniform_design(1, 0).tolist(), "no feasible set")
    with pytest.raises(CampaignConfigError, match="no sets returned"):
        sets.take(request, [], "")
