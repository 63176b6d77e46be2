"""The records layer: one table and one rule from a campaign directory, its bag or the
authors' files. Real files: results.csv written in the ledger's schema, bags written by the
project's writer (rclpy serialization) or rosbags, the authors' txt format."""

from __future__ import annotations

import ast
import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceParameters
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE, Outcome
from pegimp_ros.core.paper_data import write_paper_file
from pegimp_ros.records import (
    RESULT_COLUMNS,
    RESULTS_FILE,
    RecordsError,
    ResultRow,
    SourceKind,
    TrialTable,
    read_results,
    read_table,
    source_kind,
)

REPO = Path(__file__).resolve().parent.parent
SETS = np.array([
    [100, 120, 900, 6, 8, 150, 0.2, 0.8],
    [350, 350, 500, 20, 35, 35, 0.7, 0.7],
    [1000, 50, 50, 200, 5, 10, 0.9, 0.1],
    [500, 500, 500, 50, 50, 50, 0.5, 0.5],
    [60, 900, 700, 150, 100, 20, 0.3, 0.4],
], dtype=float)


@dataclass(frozen=True)
class Result:
    """One TrialResult as the bridge publishes it (and the ledger row it gives, if final)."""

    trial_id: int
    peg: str
    row: int
    outcome: Outcome
    final_z_m: float = -0.19
    samples: tuple[int, int] = (50, 50)


def write_ledger(directory: Path, results: list[Result], torn: str = "") -> Path:
    """results.csv as the campaign store writes it: one row per trial, in recording order."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / RESULTS_FILE
    lines = [",".join(RESULT_COLUMNS) + "\n"]
    for r in results:
        row = ResultRow(r.trial_id, r.peg, ImpedanceParameters.from_sequence(SETS[r.row]),
                        r.outcome.name, 1, 12.5, -0.154 - r.final_z_m, r.final_z_m, "sim",
                        "", "", 1.0, *r.samples)
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(row.as_csv_row())
        lines.append(buffer.getvalue())
    path.write_text("".join(lines) + torn, encoding="utf-8")
    return path


def write_bag(path: Path, results: list[Result], campaign: str = "c",
              topic: str = "/pegimp/trial_result") -> Path:
    """A bag of the TrialResults, in the order given, by the project's bag writer."""
    from rclpy.serialization import serialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag import BagWriter

    with BagWriter(path) as bag:
        bag.add_topic(topic, TRIAL_RESULT_TYPE)
        for stamp, r in enumerate(results, start=1):
            msg = TrialResult()
            msg.campaign_id, msg.trial_id, msg.peg = campaign, r.trial_id, r.peg
            msg.outcome, msg.final_z_m = int(r.outcome), r.final_z_m
            msg.wrench_samples, msg.wrench_samples_expected = r.samples
            for name, value in zip(PARAMETER_NAMES, SETS[r.row]):
                setattr(msg.parameters, name, float(value))
            bag.write(topic, serialize_message(msg), stamp * 1_000_000)
    return path


def assert_same(a: TrialTable, b: TrialTable) -> None:
    assert a.peg.tolist() == b.peg.tolist()
    assert np.array_equal(a.x, b.x)
    assert a.outcome.tolist() == b.outcome.tolist()
    assert np.array_equal(a.final_z_m, b.final_z_m, equal_nan=True)
    assert a.wrench_incomplete.tolist() == b.wrench_incomplete.tolist()
    assert a.excluded == b.excluded


#: A campaign's results in bag order: trial 1 ran again (its first result was not confirmed),
#: trial 3 lost wrench samples, trial 4 was rejected as invalid.
BAG_ORDER = [Result(0, "square", 0, Outcome.SUCCESS, -0.205),
             Result(1, "square", 1, Outcome.FAILURE, -0.17),
             Result(2, "hexagon", 2, Outcome.PARTIAL, -0.19),
             Result(1, "square", 1, Outcome.PARTIAL, -0.185),
             Result(3, "hexagon", 3, Outcome.FAILURE, -0.16, (31, 50)),
             Result(4, "square", 4, Outcome.REJECTED, math.nan, (0, 0))]
#: The same campaign's ledger: trial 1 recorded once its second result was confirmed.
LEDGER_ORDER = [BAG_ORDER[i] for i in (0, 2, 3, 4, 5)]


def test_a_campaign_directory_and_its_bag_give_identical_tables(tmp_path: Path) -> None:
    directory = tmp_path / "campaign"
    write_ledger(directory, LEDGER_ORDER)
    bag = write_bag(directory / "bag", BAG_ORDER)
    assert source_kind(directory) is SourceKind.CAMPAIGN
    assert source_kind(bag) is SourceKind.BAG
    assert source_kind(next(bag.glob("*.mcap"))) is SourceKind.BAG
    for exclude in (False, True):
        from_ledger = read_table(directory, exclude_incomplete=exclude)
        from_bag = read_table(bag, exclude_incomplete=exclude)
        assert_same(from_ledger, from_bag)
        assert_same(from_ledger, read_table(directory / RESULTS_FILE, exclude_incomplete=exclude))
    table = read_table(directory)
    assert table.outcome.tolist() == [Outcome.SUCCESS, Outcome.PARTIAL, Outcome.PARTIAL,
                                      Outcome.FAILURE]
    assert table.final_z_m.tolist() == [-0.205, -0.19, -0.185, -0.16]
    assert table.excluded == {"square": {"aborted": 0, "rejected": 1}}


def test_the_authors_files_their_bag_and_a_ledger_of_them_give_identical_tables(
        tmp_path: Path) -> None:
    from pegimp_ros.bag.import_paper import import_paper

    txt = tmp_path / "txt"
    txt.mkdir()
    success = np.array([True, False, False, True, False])
    partial = np.array([True, True, False, True, False])
    write_paper_file(txt / "parameters_hex.txt", SETS, success, partial)
    write_paper_file(txt / "parameters_square.txt", SETS[::-1], success, partial)
    assert source_kind(txt) is SourceKind.TXT
    from_txt = read_table(txt)
    assert from_txt.peg.tolist() == ["square"] * 5 + ["hexagon"] * 5  # the order of the pegs
    assert from_txt.outcome.tolist()[:5] == [1, 2, 3, 1, 3]
    assert_same(from_txt, read_table(import_paper(txt, tmp_path / "bag")))
    ledger = [Result(i, str(peg), row, Outcome(int(code)), math.nan, (-1, -1))
              for i, (peg, row, code) in enumerate(zip(
                  from_txt.peg, [4, 3, 2, 1, 0, 0, 1, 2, 3, 4], from_txt.outcome))]
    assert_same(from_txt, read_table(write_ledger(tmp_path / "campaign", ledger)))
    assert_same(read_table(txt / "parameters_hex.txt"), from_txt.select_peg("hexagon"))


def test_a_trial_that_ran_again_counts_once_with_its_last_outcome(tmp_path: Path,
                                                                  caplog) -> None:
    again = [Result(0, "square", 0, Outcome.SUCCESS), Result(1, "square", 1, Outcome.FAILURE),
             Result(0, "square", 0, Outcome.FAILURE), Result(0, "square", 0, Outcome.ABORTED)]
    bag = read_table(write_bag(tmp_path / "bag", again))
    ledger_path = write_ledger(tmp_path / "campaign", again[:3])  # a row written twice
    ledger = read_table(ledger_path)
    for table in (bag, ledger):
        assert table.outcome.tolist() == [Outcome.FAILURE, Outcome.FAILURE]
        assert np.array_equal(table.x, SETS[[1, 0]])  # where the last result is
    assert bag.excluded == {"square": {"aborted": 1, "rejected": 0}}
    with caplog.at_level("WARNING"):
        rows = read_results(ledger_path)
    assert rows[0].outcome == "FAILURE" and sorted(rows) == [0, 1]
    assert "trial 0 appears again" in caplog.text


def test_trials_of_two_campaigns_with_the_same_ids_are_two_trials(tmp_path: Path) -> None:
    from pegimp_ros.records import read_bag_records, tabulate

    first = read_bag_records(write_bag(tmp_path / "a", [Result(0, "square", 0, Outcome.SUCCESS)],
                                       campaign="a"))
    second = read_bag_records(write_bag(tmp_path / "b", [Result(0, "square", 1, Outcome.FAILURE)],
                                        campaign="b"))
    assert tabulate(first + second).outcome.tolist() == [Outcome.SUCCESS, Outcome.FAILURE]


def test_aborted_and_rejected_are_counted_not_kept(tmp_path: Path) -> None:
    results = [Result(0, "square", 0, Outcome.ABORTED), Result(0, "square", 0, Outcome.SUCCESS),
               Result(1, "cylinder", 1, Outcome.REJECTED), Result(2, "square", 2, Outcome.FAILURE),
               Result(3, "cylinder", 3, Outcome.REJECTED)]
    table = read_table(write_bag(tmp_path / "bag", results))
    assert table.peg.tolist() == ["square", "square"] and len(table) == 2
    assert table.excluded == {"square": {"aborted": 1, "rejected": 0},
                              "cylinder": {"aborted": 0, "rejected": 2}}
    ledger = read_table(write_ledger(tmp_path / "campaign", results[1:]))
    assert ledger.excluded == {"cylinder": {"aborted": 0, "rejected": 2}}
    assert np.array_equal(ledger.x, table.x)
    only_rejected = write_ledger(tmp_path / "none", [results[2]])
    with pytest.raises(RecordsError, match="no SUCCESS, PARTIAL or FAILURE trial"):
        read_table(only_rejected)


def test_the_incomplete_rule_is_the_same_on_every_route(tmp_path: Path) -> None:
    results = [Result(0, "square", 0, Outcome.SUCCESS, -0.21, (40, 40)),
               Result(1, "square", 1, Outcome.FAILURE, -0.1, (12, 40)),
               Result(2, "square", 2, Outcome.PARTIAL, -0.19, (0, 40)),
               Result(3, "square", 3, Outcome.FAILURE, -0.1, (7, 7))]
    sources = [write_bag(tmp_path / "bag", results), write_ledger(tmp_path / "campaign", results)]
    for source in sources:
        kept = read_table(source)
        assert kept.wrench_incomplete.tolist() == [False, True, True, False], source
        assert kept.incomplete_kept() == {"square": 2} and "incomplete" not in str(kept.excluded)
        left_out = read_table(source, exclude_incomplete=True)
        assert left_out.outcome.tolist() == [Outcome.SUCCESS, Outcome.FAILURE], source
        assert left_out.excluded == {"square": {"aborted": 0, "rejected": 0, "incomplete": 2}}
        assert left_out.to_paper_trials().excluded_incomplete == 2
    # An older ledger row whose expected count is not known (-1) is complete.
    older = write_ledger(tmp_path / "older", [Result(0, "square", 0, Outcome.SUCCESS, -0.21,
                                                     (7, -1))])
    assert len(read_table(older, exclude_incomplete=True)) == 1


def test_a_torn_last_line_of_results_csv_is_skipped(tmp_path: Path) -> None:
    results = [Result(0, "square", 0, Outcome.SUCCESS), Result(1, "square", 1, Outcome.FAILURE)]
    path = write_ledger(tmp_path / "campaign", results, torn="2,square,100.0,2")
    assert read_table(path).outcome.tolist() == [Outcome.SUCCESS, Outcome.FAILURE]
    assert sorted(read_results(path)) == [0, 1]
    assert path.read_text().endswith("100.0,2"), "reading leaves the file as it is"
    assert sorted(read_results(path, repair=True)) == [0, 1]
    assert path.read_text().endswith("\n"), "repair cuts the torn line off"


def test_files_saved_with_a_bom_read_as_without(tmp_path: Path) -> None:
    """Excel saves CSV (and re-saves the authors' txt files) as UTF-8 with a byte order mark."""
    results = [Result(0, "square", 0, Outcome.SUCCESS), Result(1, "square", 1, Outcome.FAILURE)]
    plain = write_ledger(tmp_path / "plain", results)
    excel = write_ledger(tmp_path / "excel", results)
    excel.write_bytes(b"\xef\xbb\xbf" + excel.read_bytes())
    assert read_results(excel) == read_results(plain)
    assert_same(read_table(excel.parent), read_table(plain.parent))
    txt = tmp_path / "parameters_square.txt"
    write_paper_file(txt, SETS, np.array([True, False] * 2 + [True]), np.ones(5, dtype=bool))
    expected = read_table(txt)
    txt.write_bytes(b"\xef\xbb\xbf" + txt.read_bytes())
    assert_same(read_table(txt), expected)


@pytest.mark.parametrize("make, message", [
    (lambda p: p / "missing", "does not exist"),
    (lambda p: p, "holds neither parameters_<peg>.txt files, a results.csv nor a rosbag2 bag"),
    (lambda p: _touch(p / "data.json"), "not a .txt, results.csv or .mcap file"),
    (lambda p: _touch(p / "parameters_square.txt", "k_x\r\n"), "header"),
    (lambda p: _touch(p / "my_trials.txt", "k_x\r\n"), "cannot tell the peg"),
])
def test_a_wrong_kind_of_path_is_one_clear_error(tmp_path: Path, make, message: str) -> None:
    path = make(tmp_path)
    with pytest.raises(RecordsError) as error:
        read_table(path)
    assert message in str(error.value) and path.name in str(error.value)
    assert "\n" not in str(error.value)


def _touch(path: Path, text: str = "") -> Path:
    path.write_text(text)
    return path


def test_records_import_only_core_and_bag_and_no_ros() -> None:
    """The records layer sits above core and bag and below every other middle layer."""
    allowed = ("pegimp_ros.core", "pegimp_ros.bag", "pegimp_ros.records")
    for path in sorted((REPO / "pegimp_ros" / "records").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not name.startswith(("rclpy", "pegimp_msgs")), (path, name)
                if name.startswith("pegimp_ros"):
                    assert name.startswith(allowed), (path, name)
