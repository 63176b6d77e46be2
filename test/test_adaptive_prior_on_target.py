"""A prior that already knows the campaign's peg is refused, unless the run allows it.

The priors are real models made by ``pegimp train`` (the paper network, 3 epochs, on a small
synthetic data set of the four pegs): their cards say which pegs they were trained on. The
command-line cases are refused before anything starts; where the prior is accepted, the
command is stopped by the next check (``--out`` is a file, or the test holds the campaign's
lock), so no node ever starts, not even with the fix broken. The
report's case drives the real planner, learner and store without ROS.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("torch")

from pegimp_ros.adaptive.learner import draw_free_candidates
from pegimp_ros.adaptive.planner import RUNS_FILE, AdaptivePlanner, read_runs, record_run
from pegimp_ros.adaptive.report import add_adaptive_report
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.lock import CampaignLock
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.cli import campaign_resume
from pegimp_ros.cli.campaign_adaptive import check_adaptive
from pegimp_ros.cli.main import build_parser, main
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.core.paper_data import write_paper_file

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "bench_adaptive"
#: The line of the report for a peg the prior was trained on.
ON_TARGET = ("hexagon: the prior was trained on this peg's own data (--allow-prior-on-target): "
             "trial counts are not those of a new peg")


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 trials of each of the four pegs (authors' file names: ``hex`` is the hexagon)."""
    directory = tmp_path_factory.mktemp("data")
    rng = np.random.default_rng(2)
    for stem, threshold in (("triangle", 850), ("square", 600), ("hex", 750),
                            ("cylinder", 700)):
        x = draw_free_candidates(rng, 40)
        success = (x[:, 2] > threshold) & (x[:, 5] > 60)
        write_paper_file(directory / f"parameters_{stem}.txt", x, success,
                         success | (x[:, 2] > 400))
    return directory


@pytest.fixture(scope="module")
def priors(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``all``: trained on the four pegs; ``without_hexagon``: on the other three; ``silent``:
    the first with a card that names no pegs (as a card of another tool might)."""
    root = tmp_path_factory.mktemp("priors")
    made = {}
    for name, pegs in (("all", ()), ("without_hexagon", ("--pegs", "triangle,square,cylinder"))):
        made[name] = root / name
        assert main(["train", "--data", str(data_dir), "--arch", "paper", "--epochs", "3",
                     "--no-progress", *pegs, "--out", str(made[name])]) == 0
    made["silent"] = root / "silent"
    shutil.copytree(made["all"], made["silent"])
    card_path = made["silent"] / "card.yaml"
    card = yaml.safe_load(card_path.read_text())
    del card["pegs"]
    card["training_data"].pop("per_peg")
    card_path.write_text(yaml.safe_dump(card))
    return made


def campaign(tmp_path: Path, *extra: str) -> list[str]:
    """An adaptive campaign whose ``--out`` is a file: refused by the last check of all."""
    blocked = tmp_path / "blocked"
    blocked.write_text("not a directory\n")
    return ["campaign", "--design", "adaptive", "--budget", "5", "--no-predictor",
            "--no-progress", "--out", str(blocked), *extra]


def refusal(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The one-line refusal (exit 2) of ``pegimp ARGS``."""
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_a_prior_trained_on_a_peg_of_the_campaign_is_refused_in_one_line(
        priors: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--prior", str(priors["all"])), capsys)
    assert "its model card says it was trained on hexagon" in err
    assert "trial counts would not be those of a new peg" in err
    assert "pegimp train --pegs triangle,square,cylinder" in err
    assert "--allow-prior-on-target" in err
    # Any of the campaign's pegs: the prior without the hexagon still knows the square.
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--peg", "square", "--prior",
                           str(priors["without_hexagon"])), capsys)
    assert "its model card says it was trained on square (its pegs: triangle, square, " \
           "cylinder)" in err
    # A new peg for the prior: accepted, the command goes on to the next check.
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--prior",
                           str(priors["without_hexagon"])), capsys)
    assert "--prior" not in err and "output directory" in err


def test_allow_prior_on_target_accepts_it(priors: dict[str, Path], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--prior", str(priors["all"]),
                           "--allow-prior-on-target"), capsys)
    assert "--prior" not in err and "output directory" in err


def test_a_card_that_does_not_say_which_pegs_is_refused_unless_allowed(
        priors: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--prior", str(priors["silent"])),
                  capsys)
    assert "its model card does not say which pegs it was trained on" in err
    assert "--allow-prior-on-target" in err
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--prior", str(priors["silent"]),
                           "--allow-prior-on-target"), capsys)
    assert "--prior" not in err and "output directory" in err


def test_allow_prior_on_target_without_a_prior_names_the_missing_option(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = refusal(campaign(tmp_path, "--peg", "hexagon", "--allow-prior-on-target"), capsys)
    assert "--allow-prior-on-target needs --prior MODEL" in err
    err = refusal(["campaign", "--peg", "hexagon", "--allow-prior-on-target", "--no-predictor",
                   "--out", str(tmp_path / "never")], capsys)
    assert "--allow-prior-on-target is an option of the adaptive design; add --design " \
           "adaptive" in err
    assert not (tmp_path / "never").exists()


def write_pool(path: Path, rows: np.ndarray) -> Path:
    path.write_text(",".join(PARAMETER_NAMES) + "\n" + "".join(
        ",".join(f"{v:g}" for v in row) + "\n" for row in rows))
    return path


def adaptive_config(tmp_path: Path, prior: Path, name: str = "campaign") -> CampaignConfig:
    pool = write_pool(tmp_path / "pool.csv", draw_free_candidates(np.random.default_rng(4), 60))
    return CampaignConfig(campaign_id="a", pegs=("hexagon",), design="adaptive",
                          output_dir=str(tmp_path / name), seed=1, pool=str(pool), budget=10,
                          prior=str(prior))


def run_to_budget(config: CampaignConfig, allow: bool) -> None:
    """The campaign on a robot where a high k_z succeeds, run until its budget is used."""
    store = CampaignStore.open(config, lambda: [])
    try:
        run = CampaignRun(store, ("",), 10.0, 2,
                          planner=AdaptivePlanner(config, store, allow_prior_on_target=allow))
        while not run.finished:
            for dispatch in run.next_dispatches_for(("",)):
                k_z = dispatch.trial.parameters.as_tuple()[2]
                outcome = (Outcome.SUCCESS if k_z > 700 else Outcome.PARTIAL if k_z > 400
                           else Outcome.FAILURE)
                run.on_result(dispatch.cell, AttemptResult(dispatch.trial.trial_id,
                                                           dispatch.attempt, outcome))
    finally:
        store.close()


def test_the_report_says_when_the_prior_was_trained_on_the_peg(
        priors: dict[str, Path], tmp_path: Path) -> None:
    config = adaptive_config(tmp_path, priors["all"])
    store = CampaignStore.open(config, lambda: [])
    with pytest.raises(CampaignConfigError, match="trained on hexagon"):
        AdaptivePlanner(config, store)
    store.close()
    run_to_budget(config, allow=True)
    assert [run["prior_on_target"] for run in read_runs(Path(config.output_dir))] == ["hexagon"]
    results: dict = {}
    (tmp_path / "report").mkdir()
    add_adaptive_report(config.output_dir, tmp_path / "report", results, draw_figures=False)
    assert ON_TARGET in (tmp_path / "report" / "report.md").read_text()
    assert results["adaptive"]["pegs"]["hexagon"]["prior_on_target"] == "yes"
    # A prior of the other pegs: the report has no such line.
    other = adaptive_config(tmp_path, priors["without_hexagon"], "other")
    run_to_budget(other, allow=False)
    (tmp_path / "other_report").mkdir()
    add_adaptive_report(other.output_dir, tmp_path / "other_report", {}, draw_figures=False)
    assert "trial counts are not" not in (tmp_path / "other_report" / "report.md").read_text()


def test_an_older_runs_file_gets_the_new_column(tmp_path: Path) -> None:
    (tmp_path / RUNS_FILE).write_text("started_at,target_successes,budget\n"
                                      "2026-12-16T09:00:00+0000,0,9\n"
                                      "2026-12-16T10:00:00+0000,0")  # torn by a crash
    config = CampaignConfig(campaign_id="c", pegs=("hexagon",), design="adaptive",
                            output_dir=str(tmp_path), budget=13)
    record_run(tmp_path, config, "hexagon")
    assert [(run["budget"], run["prior_on_target"]) for run in read_runs(tmp_path)] == \
        [(9, ""), (13, "hexagon")]


def test_resume_takes_the_allowance_over_as_an_option_of_the_last_run(
        priors: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    directory = tmp_path / "campaign"
    for allowed in (True, False):
        if directory.exists():
            shutil.rmtree(directory)
        created = build_parser().parse_args(
            ["campaign", "--design", "adaptive", "--peg", "hexagon", "--budget", "5",
             "--prior", str(priors["all"]), "--no-predictor", "--out", str(directory),
             *(["--allow-prior-on-target"] if allowed else [])])
        campaign_resume.resolve(created)
        config = CampaignConfig(campaign_id="campaign", pegs=("hexagon",), design="adaptive",
                                output_dir=str(directory), budget=5,
                                prior=str(priors["all"].resolve()))
        CampaignStore.open(config, lambda: []).close()
        campaign_resume.write_options(created, directory)
        resumed = build_parser().parse_args(["campaign", "--resume", str(directory)])
        campaign_resume.resolve(resumed)
        assert resumed.allow_prior_on_target is allowed
        assert resumed.prior == config.prior
    check_adaptive(config, allow_prior_on_target=True)
    # Resumed without the allowance in options.yaml (as before it existed): refused, one line.
    # The test holds the campaign's lock: were the prior accepted, the lock would refuse the
    # run before any node starts.
    with CampaignLock.acquire(directory):
        err = refusal(["campaign", "--resume", str(directory)], capsys)
    assert "its model card says it was trained on hexagon" in err


def bench_module():
    loader = importlib.machinery.SourceFileLoader("bench_adaptive", str(SCRIPT))
    spec = importlib.util.spec_from_loader("bench_adaptive", loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def test_bench_adaptive_trains_again_a_cached_prior_that_knows_the_peg(
        priors: dict[str, Path], data_dir: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    bench = bench_module()
    cache = tmp_path / "priors"
    shutil.copytree(priors["without_hexagon"], cache / "prior_without_hexagon")
    shutil.copytree(priors["all"], cache / "prior_without_square")
    before = (cache / "prior_without_hexagon" / "card.yaml").read_text()
    assert bench.ensure_prior(cache, "hexagon", PEGS) == cache / "prior_without_hexagon"
    assert (cache / "prior_without_hexagon" / "card.yaml").read_text() == before
    assert "refused" not in capsys.readouterr().err
    monkeypatch.setenv("PEGIMP_DATA_DIR", str(data_dir))  # what `pegimp train` trains on
    out = bench.ensure_prior(cache, "square", PEGS)
    err = capsys.readouterr().err
    assert (f"cached prior {cache / 'prior_without_square'} refused: its card says it was "
            "trained on square; moved to prior_without_square.refused") in err
    assert yaml.safe_load((out / "card.yaml").read_text())["pegs"] == \
        ["triangle", "hexagon", "cylinder"]
    assert (cache / "prior_without_square.refused" / "card.yaml").is_file()
