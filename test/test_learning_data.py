"""Dataset loaders: the authors' files and bags of TrialResult messages read by rosbags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.learning.datasets import load_trials
from pegimp_ros.records import RecordsError, pegimp_typestore


def test_paper_directory_and_single_file(paper_data_dir: Path, tmp_path: Path) -> None:
    trials = load_trials(paper_data_dir)
    assert len(trials) == 4 * 5249
    assert int(trials.success[trials.peg == "square"].sum()) == 517
    assert not (trials.success & ~trials.partial).any()
    path = tmp_path / "my_trials.txt"
    write_paper_file(path, trials.x[:10], trials.success[:10], trials.partial[:10])
    with pytest.raises(RecordsError, match="peg"):
        load_trials(path)
    single = load_trials(path, peg="hexagon")
    assert len(single) == 10 and set(single.peg) == {"hexagon"}
    np.testing.assert_array_equal(single.x, trials.x[:10])


def _write_bag(path: Path, outcomes: list[tuple[str, int, str]],
              trial_ids: list[int] | None = None,
              samples: list[tuple[int, int]] | None = None) -> np.ndarray:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = pegimp_typestore()
    types = store.types
    rng = np.random.default_rng(1)
    values = np.round(rng.uniform([50] * 3 + [5] * 3 + [0.1] * 2,
                                  [1000] * 3 + [200] * 3 + [0.9] * 2, (len(outcomes), 8)), 3)
    msgtype = "pegimp_msgs/msg/TrialResult"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for number, ((topic, outcome, peg), row) in enumerate(zip(outcomes, values)):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            time = types["builtin_interfaces/msg/Time"](sec=number, nanosec=0)
            vector = types["geometry_msgs/msg/Vector3"]
            msg = types[msgtype](
                header=types["std_msgs/msg/Header"](stamp=time, frame_id=""),
                campaign_id="c1", trial_id=trial_ids[number] if trial_ids else number,
                attempt=0, peg=peg,
                parameters=types["pegimp_msgs/msg/ImpedanceParameters"](
                    **dict(zip(PARAMETER_NAMES, map(float, row)))),
                outcome=outcome, detail="", duration_s=1.0, insertion_depth_m=0.0,
                peak_wrench=types["geometry_msgs/msg/Wrench"](
                    force=vector(x=0.0, y=0.0, z=0.0), torque=vector(x=0.0, y=0.0, z=0.0)),
                backend="sim", final_z_m=-0.1,
                wrench_samples=samples[number][0] if samples else 0, trial_started=True,
                command_invalid=False,
                wrench_samples_expected=samples[number][1] if samples else 0)
            writer.write(connections[topic], number * 1_000_000_000,
                         store.serialize_cdr(msg, msgtype))
    return values


def test_bag_trial_results(tmp_path: Path) -> None:
    outcomes = [("/pegimp/trial_result", 1, "square"), ("/pegimp/trial_result", 2, "square"),
                ("/other/results", 3, "cylinder"), ("/pegimp/trial_result", 4, "square"),
                ("/pegimp/trial_result", 5, "hexagon"), ("/other/results", 1, "triangle")]
    bag = tmp_path / "campaign"
    values = _write_bag(bag, outcomes)
    trials = load_trials(bag)
    kept = [0, 1, 2, 5]
    assert len(trials) == 4
    np.testing.assert_allclose(trials.x, values[kept])
    assert trials.peg.tolist() == ["square", "square", "cylinder", "triangle"]
    assert trials.success.tolist() == [True, False, False, True]
    assert trials.partial.tolist() == [True, True, False, True]


def test_empty_directory_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RecordsError, match="parameters_"):
        load_trials(tmp_path)


def test_bag_files_without_metadata_and_broken_bags(tmp_path: Path) -> None:
    import shutil

    bag = tmp_path / "run"
    _write_bag(bag, [("/pegimp/trial_result", 1, "square"), ("/r", 3, "hexagon")])
    loose = tmp_path / "loose"
    loose.mkdir()
    for mcap in bag.glob("*.mcap"):
        shutil.copy(mcap, loose / mcap.name)
    assert load_trials(loose).peg.tolist() == ["square", "hexagon"]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "broken_0.mcap").write_bytes(b"\x89MCAP0\r\n truncated")
    with pytest.raises(RecordsError, match=f"`pegimp bag recover {broken}`"):
        load_trials(broken)  # never finished: the command that repairs it


def test_bag_trial_run_again_counts_once_and_incomplete_can_be_left_out(tmp_path: Path) -> None:
    # Trial 0 ran twice (its first result was not confirmed); trial 2 lost wrench samples.
    outcomes = [("/pegimp/trial_result", 3, "square"), ("/pegimp/trial_result", 3, "square"),
                ("/pegimp/trial_result", 1, "square"), ("/pegimp/trial_result", 2, "square")]
    bag = tmp_path / "campaign"
    values = _write_bag(bag, outcomes, trial_ids=[0, 1, 0, 2],
                        samples=[(10, 10), (10, 10), (10, 10), (7, 10)])
    trials = load_trials(bag)
    assert len(trials) == 3 and trials.excluded_incomplete == 0
    # Trial 0 counts with its last result, where that result is (as in the ledger).
    np.testing.assert_allclose(trials.x, values[[1, 2, 3]])
    assert trials.success.tolist() == [False, True, False]
    complete = load_trials(bag, exclude_incomplete=True)
    assert len(complete) == 2 and complete.excluded_incomplete == 1
    np.testing.assert_allclose(complete.x, values[[1, 2]])
