"""The authors' data files as a bag of TrialCommand/TrialResult messages."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from pegimp_ros.bag import BagError
from pegimp_ros.bag.import_paper import COMMAND_TOPIC, RESULT_TOPIC, import_paper
from pegimp_ros.core.paper_data import read_paper_file, write_paper_file

SUCCESS, PARTIAL, FAILURE = 1, 2, 3


def _read(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {COMMAND_TOPIC: [], RESULT_TOPIC: []}
    with AnyReader([bag]) as reader:
        for connection, timestamp, raw in reader.messages():
            out[connection.topic].append((timestamp, reader.deserialize(raw, connection.msgtype)))
    return out


def test_import_small_files(tmp_path: Path) -> None:
    data = tmp_path / "txt"
    data.mkdir()
    x = np.array([[100.0, 200.0, 300.0, 10.0, 20.0, 30.0, 0.3, 0.5],
                  [60.0, 70.0, 80.0, 5.0, 6.0, 7.0, 0.1, 0.9],
                  [900.0, 800.0, 700.0, 150.0, 160.0, 170.0, 0.7, 0.2]])
    write_paper_file(data / "parameters_hex.txt", x, np.array([True, False, False]),
                     np.array([True, True, False]))
    write_paper_file(data / "parameters_square.txt", x[:1], np.array([False]), np.array([False]))
    bag = import_paper(data, tmp_path / "paper")
    messages = _read(bag)
    results = [m for _, m in messages[RESULT_TOPIC]]
    commands = [m for _, m in messages[COMMAND_TOPIC]]
    # Pegs in the canonical order (square before hexagon), rows in file order.
    assert [(r.peg, r.trial_id, r.outcome) for r in results] == [
        ("square", 0, FAILURE), ("hexagon", 0, SUCCESS), ("hexagon", 1, PARTIAL),
        ("hexagon", 2, FAILURE)]
    assert [r.campaign_id for r in results] == ["paper-square"] + ["paper-hexagon"] * 3
    assert all(r.backend == "paper" and r.attempt == 1 for r in results)
    assert math.isnan(results[0].duration_s) and results[0].wrench_samples == 0
    expected = np.vstack([x[:1], x])
    for command, result, row in zip(commands, results, expected):
        for message in (command, result):
            p = message.parameters
            assert [p.k_x, p.k_y, p.k_z, p.k_a, p.k_b, p.k_c, p.zeta_t, p.zeta_r] == list(row)
        assert (command.campaign_id, command.trial_id, command.peg) == (
            result.campaign_id, result.trial_id, result.peg)
    times = [t for t, _ in messages[COMMAND_TOPIC] + messages[RESULT_TOPIC]]
    assert len(set(times)) == len(times)
    command_times = [t for t, _ in messages[COMMAND_TOPIC]]
    assert command_times == sorted(command_times)
    stamp = commands[1].header.stamp
    assert stamp.sec * 10**9 + stamp.nanosec == command_times[1]


def test_import_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="no parameters_<peg>.txt"):
        import_paper(tmp_path / "empty", tmp_path / "out")
    with pytest.raises(BagError, match="does not exist"):
        import_paper(tmp_path / "missing", tmp_path / "out")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "parameters_square.txt").write_text("not the header\n")
    with pytest.raises(BagError, match="header"):
        import_paper(bad, tmp_path / "out")


def test_import_published_data(paper_data_dir: Path, tmp_path: Path) -> None:
    source = tmp_path / "one_peg"
    source.mkdir()
    shutil.copy(paper_data_dir / "parameters_triangle.txt", source)  # tmp only, not the repo
    trials = read_paper_file(source / "parameters_triangle.txt")
    bag = import_paper(source, tmp_path / "paper")
    results = [m for _, m in _read(bag)[RESULT_TOPIC]]
    assert len(results) == len(trials)
    outcomes = np.array([r.outcome for r in results])
    assert (outcomes == SUCCESS).sum() == trials.success.sum()
    assert (outcomes == PARTIAL).sum() == (trials.partial & ~trials.success).sum()
    assert [r.trial_id for r in results] == list(range(len(trials)))


def _pegimp(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pegimp_ros.cli.main", *args],
                          capture_output=True, text=True, timeout=120)


def _small_data(directory: Path) -> Path:
    directory.mkdir()
    write_paper_file(directory / "parameters_square.txt",
                     np.array([[100.0, 200.0, 300.0, 10.0, 20.0, 30.0, 0.3, 0.5]]),
                     np.array([True]), np.array([True]))
    return directory


def test_import_paper_writes_the_bag_given_with_out(tmp_path: Path) -> None:
    data = _small_data(tmp_path / "txt")
    done = _pegimp("bag", "import-paper", str(data), "--out", str(tmp_path / "paper"))
    assert done.returncode == 0 and done.stdout == f"wrote {tmp_path / 'paper'}\n", done.stderr
    assert [m.trial_id for _, m in _read(tmp_path / "paper")[RESULT_TOPIC]] == [0]
    # The old form still works, with one line saying to use --out.
    old = _pegimp("bag", "import-paper", str(data), str(tmp_path / "old"))
    assert old.returncode == 0, old.stderr
    assert old.stderr == ("pegimp bag import-paper: warning: the bag directory as a second "
                          f"argument is deprecated; use --out {tmp_path / 'old'}\n")
    assert (tmp_path / "old" / "metadata.yaml").exists()


def test_import_paper_says_what_a_data_directory_is(tmp_path: Path) -> None:
    good = tmp_path / "good.csv"
    good.write_text("k_x,k_y\n1,2\n")
    expected = ("expected the authors' data directory, a folder with any of "
                "parameters_triangle.txt, parameters_square.txt, parameters_hex.txt, "
                "parameters_cylinder.txt")
    for source, what in ((good, "is not a directory"), (tmp_path / "nowhere", "does not exist")):
        done = _pegimp("bag", "import-paper", str(source), "--out", str(tmp_path / "bag"))
        assert done.returncode == 2
        assert done.stderr == f"pegimp bag import-paper: error: {source} {what}: {expected}\n"
    missing = _pegimp("bag", "import-paper", str(_small_data(tmp_path / "txt")))
    assert missing.returncode == 2 and missing.stderr == (
        "pegimp bag import-paper: error: --out DIR is required: the bag directory to create\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.csv", "txt"]
