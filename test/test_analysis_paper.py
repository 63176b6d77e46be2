"""``pegimp analyze`` on the development data: numbers, figures, and the txt/bag/CSV routes."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pegimp_ros.analysis import stats
from pegimp_ros.analysis.figures import is_png
from pegimp_ros.analysis.report import AnalysisOptions, analyse, plain
from pegimp_ros.cli.main import main
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS
from pegimp_ros.core.paper_data import read_paper_directory, write_paper_file
from pegimp_ros.records import read_bag, read_table

#: Development-subset successes per peg (published_experiment.md, section 4).
DEV_SUCCESSES = {"triangle": 81, "square": 517, "hexagon": 145, "cylinder": 118}
GROUPS = (*PEGS, "all")


def _strict_json(path: Path) -> dict[str, Any]:
    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name} in {path}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


@pytest.fixture(scope="module")
def txt_run(paper_data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("analysis_txt")
    assert main(["analyze", str(paper_data_dir), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def results(txt_run: Path) -> dict[str, Any]:
    return _strict_json(txt_run / "results.json")


def test_table_one_counts_are_the_data_counts(results: dict[str, Any],
                                              paper_data_dir: Path) -> None:
    trials = read_paper_directory(paper_data_dir)
    for peg in PEGS:
        mask = trials.peg == peg
        row = results["success_rate"][peg]
        assert row["trials"] == int(mask.sum()) == 5249
        assert row["successes"] == int(trials.success[mask].sum()) == DEV_SUCCESSES[peg]
        # The authors' partialSuccess column marks successes too; "partials" do not.
        assert row["partials"] == int((trials.partial & ~trials.success)[mask].sum())
        assert row["failures"] == int((~trials.partial)[mask].sum())
        assert row["successes"] + row["partials"] + row["failures"] == row["trials"]
        assert row["success_or_partial_rate"] == pytest.approx(
            trials.partial[mask].sum() / row["trials"])
        assert row["rate"] == pytest.approx(row["successes"] / row["trials"])
    total = results["success_rate"]["all"]
    assert total["trials"] == 20996 and total["successes"] == sum(DEV_SUCCESSES.values())
    assert results["excluded"]["all"] == {"aborted": 0, "rejected": 0}
    # Development-subset successes per category of k_c (counted independently of the code).
    category = np.searchsorted([10.5, 80.5], trials.x[(trials.peg == "square") & trials.success, 5])
    assert results["category_successes"]["square"]["k_c"] == np.bincount(category, minlength=3
                                                                         ).tolist()
    assert results["category_successes"]["square"]["k_c"][0] == 0  # as in the full data


def test_every_figure_is_a_png(txt_run: Path) -> None:
    names = ["success_rates.png", "pca_vaf.png", "random_subsets.png", "kmeans_silhouette.png"]
    for group in GROUPS:
        names += [f"histograms_{group}.png", f"pca_projection_{group}.png",
                  f"kmeans_clusters_{group}.png"]
    for name in names:
        path = txt_run / name
        assert path.is_file() and path.stat().st_size > 10_000, name
        assert is_png(path), name
        assert f"]({name})" in (txt_run / "report.md").read_text(encoding="utf-8")


def test_results_have_every_documented_key(results: dict[str, Any]) -> None:
    for group in GROUPS:
        assert set(results["success_rate"][group]) >= {
            "trials", "successes", "partials", "failures", "rate", "success_or_partial_rate"}
        for name in PARAMETER_NAMES:
            assert set(results["histogram_fits"][group][name]) >= {"r2", "slope", "p"}
        assert set(results["pca"][group]) >= {"vaf", "vaf3"}
        assert set(results["kmeans"][group]) >= {"best_k", "silhouette"}
        for row in results["manova"][group]["dimensions"]:
            assert set(row) >= {"wilks_lambda", "chi2", "dof", "p"}
    assert results["predicted"]["enabled"] is False


def test_histogram_fits_use_observed_range_and_find_the_papers_stiffness_trends(
        results: dict[str, Any], paper_data_dir: Path) -> None:
    trials = read_paper_directory(paper_data_dir)
    for peg in PEGS:
        mask = trials.peg == peg
        for column, name in enumerate(PARAMETER_NAMES):
            fit = results["histogram_fits"][peg][name]
            values = trials.x[mask, column]
            if name.startswith("k_"):
                assert fit["edges"][0] == values.min() and fit["edges"][-1] == values.max()
                assert len(fit["edges"]) == 11
            assert sum(fit["trials"]) == 5249
            assert sum(fit["successes"]) == DEV_SUCCESSES[peg]
        # The paper: success rises with vertical and rotational-x stiffness for every peg.
        for name in ("k_z", "k_c"):
            fit = results["histogram_fits"][peg][name]
            assert fit["slope"] > 0 and fit["p"] < 0.05, (peg, name, fit["slope"], fit["p"])
    # Damping takes nine values (0.1 steps): one bin per value, centred on it, none empty.
    zeta = results["histogram_fits"]["square"]["zeta_t"]
    assert zeta["centres"] == pytest.approx([0.1 * i for i in range(1, 10)])
    assert zeta["trials"].count(0) == 0 and zeta["n"] == 9
    assert None not in zeta["rate"]


def test_pca_vaf_and_random_subset_test(results: dict[str, Any]) -> None:
    for group in GROUPS:
        pca = results["pca"][group]
        assert pca["n"] == results["success_rate"][group]["successes"]
        assert sum(pca["vaf"]) == pytest.approx(100.0)
        assert pca["vaf3"] == pytest.approx(sum(pca["vaf"][:3]))
        assert pca["cumulative"][-1] == pytest.approx(100.0)
        assert pca["vaf"] == sorted(pca["vaf"], reverse=True)
        assert 75.0 < pca["vaf3"] < 100.0
        subset = results["random_subset"][group]
        assert subset["repetitions"] == len(subset["random_slopes"]) == 1000
        # Successes are more low-dimensional than random trials of the same number.
        assert subset["success_slope"] < subset["random_slope_mean"]
        assert subset["p"] < 0.001
        assert subset["rank_p"] == 1 / 1001  # steeper than every random subset


def test_kmeans_choice_and_manova(results: dict[str, Any], paper_data_dir: Path) -> None:
    pandas = pytest.importorskip("pandas")
    from statsmodels.multivariate.manova import MANOVA

    for group in GROUPS:
        kmeans = results["kmeans"][group]
        scores = {int(k): v for k, v in kmeans["silhouette"].items()}
        assert sorted(scores) == list(range(2, 11))
        assert kmeans["best_k"] == max(scores, key=scores.get)
        assert sum(kmeans["sizes"]) == results["success_rate"][group]["successes"]
        assert len(kmeans["sizes"]) == kmeans["best_k"]
        manova = results["manova"][group]
        k = kmeans["best_k"]
        assert [row["d"] for row in manova["dimensions"]] == list(range(min(8, k - 1)))
        for row in manova["dimensions"]:
            assert row["dof"] == (8 - row["d"]) * (k - 1 - row["d"])
        lambdas = [row["wilks_lambda"] for row in manova["dimensions"]]
        assert lambdas == sorted(lambdas) and 0 < lambdas[0] < 1
    # Cross-check Wilks' lambda (d = 0) of the square clusters with statsmodels.
    trials = read_paper_directory(paper_data_dir)
    x = trials.x[(trials.peg == "square") & trials.success]
    labels = stats.kmeans_silhouette(x, range(2, 11), 5, 0).labels
    frame = pandas.DataFrame(x, columns=list(PARAMETER_NAMES)).assign(g=labels)
    fitted = MANOVA.from_formula(" + ".join(PARAMETER_NAMES) + " ~ C(g)", data=frame).mv_test()
    expected = float(fitted.results["C(g)"]["stat"].loc["Wilks' lambda", "Value"])
    assert results["manova"]["square"]["dimensions"][0]["wilks_lambda"] == pytest.approx(
        expected, rel=1e-8)


def test_numbers_are_deterministic(results: dict[str, Any], paper_data_dir: Path) -> None:
    again, _ = analyse(read_table(paper_data_dir), AnalysisOptions(progress=False))
    assert json.loads(json.dumps(plain(again), allow_nan=False)) == results


def test_bag_route_gives_identical_results(txt_run: Path, paper_data_dir: Path,
                                           tmp_path: Path) -> None:
    from pegimp_ros.bag.import_paper import import_paper

    bag = import_paper(paper_data_dir, tmp_path / "paper_bag")
    out = tmp_path / "analysis_bag"
    # Figures are left out here: results.json must not depend on them either.
    assert main(["analyze", str(bag), "--out", str(out), "--no-progress", "--no-figures"]) == 0
    assert (out / "results.json").read_bytes() == (txt_run / "results.json").read_bytes()


def test_campaign_route_gives_identical_results(txt_run: Path, paper_data_dir: Path,
                                                tmp_path: Path) -> None:
    trials = read_paper_directory(paper_data_dir)
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    columns = ["trial_id", "peg", *PARAMETER_NAMES, "outcome", "attempts", "duration_s",
               "insertion_depth_m", "backend", "cell"]
    extra = {"aborted": 0, "rejected": 0}
    with open(campaign / "results.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for index in range(len(trials)):
            peg = str(trials.peg[index])
            outcome = ("SUCCESS" if trials.success[index] else
                       "PARTIAL" if trials.partial[index] else "FAILURE")
            writer.writerow([index, peg, *(repr(float(v)) for v in trials.x[index]), outcome, 1,
                             12.5, 0.01, "sim", "cell_a"])
            if index % 997 == 0 and peg == "square":  # interleave excluded trials
                kind = "ABORTED" if index % 2 else "REJECTED"
                extra[kind.lower()] += 1
                writer.writerow([100_000 + index, peg, *([200.0] * 6), 0.5, 0.5, kind, 1,
                                 0.0, 0.0, "sim", "cell_a"])
    (campaign / "bag").mkdir()  # a campaign's bag folder is ignored in favour of results.csv
    out = tmp_path / "analysis_campaign"
    assert main(["analyze", str(campaign), "--out", str(out), "--no-progress",
                 "--no-figures"]) == 0
    ours = _strict_json(out / "results.json")
    reference = _strict_json(txt_run / "results.json")
    assert ours.pop("excluded")["square"] == extra and sum(extra.values()) > 2
    reference.pop("excluded")
    assert ours == reference


def _write_namespaced_bag(trials: Any, path: Path) -> None:
    """A bag with TrialResults split over two namespaced topics, via rosbags' own writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    share = Path(__import__("sys").prefix) / "share" / "pegimp_msgs" / "msg"
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name in ("ImpedanceParameters", "TrialResult"):
        types.update(get_types_from_msg((share / f"{name}.msg").read_text(),
                                        f"pegimp_msgs/msg/{name}"))
    typestore.register(types)
    msgtype = "pegimp_msgs/msg/TrialResult"
    msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)

    def default(typename: str) -> Any:
        values = {}
        for field, (node, spec) in typestore.fielddefs[typename][1]:
            if node == 2:
                values[field] = default(spec)
            elif node == 1:
                values[field] = {"string": "", "bool": False, "float32": 0.0,
                                 "float64": 0.0}.get(spec[0], 0)
            else:
                values[field] = np.zeros(0) if node == 4 else None
        return typestore.types[typename](**values)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        topics = {"square": "/cell_b/pegimp/trial_result"}
        connections = {
            topic: writer.add_connection(topic, msgtype, msgdef=msgdef,
                                         rihs01=typestore.hash_rihs01(msgtype))
            for topic in ("/cell_a/pegimp/trial_result", "/cell_b/pegimp/trial_result")}
        for index in range(len(trials)):
            msg = default(msgtype)
            msg.peg = str(trials.peg[index])
            msg.trial_id = index
            for name, value in zip(PARAMETER_NAMES, trials.x[index]):
                setattr(msg.parameters, name, float(value))
            msg.outcome = 1 if trials.success[index] else 2 if trials.partial[index] else 3
            topic = topics.get(msg.peg, "/cell_a/pegimp/trial_result")
            writer.write(connections[topic], 1_000_000_000 + index * 1000,
                         typestore.serialize_cdr(msg, msgtype))


def test_bag_on_any_namespace_and_single_mcap_file(paper_data_dir: Path,
                                                  tmp_path: Path) -> None:
    full = read_paper_directory(paper_data_dir)
    txt = tmp_path / "txt"
    txt.mkdir()
    parts = []
    for peg, stem in (("square", "square"), ("hexagon", "hex")):
        part = full.select(full.peg == peg)
        rows = np.arange(300)
        write_paper_file(txt / f"parameters_{stem}.txt", part.x[rows], part.success[rows],
                         part.partial[rows])
        parts.append(part.select(rows))
    from_txt = read_table(txt)
    bag = tmp_path / "ns_bag"
    _write_namespaced_bag(type(full).concatenate(parts), bag)
    for source in (bag, next(bag.glob("*.mcap"))):
        from_bag = read_bag(source)
        assert from_bag.peg.tolist() == from_txt.peg.tolist()
        assert np.array_equal(from_bag.x, from_txt.x)
        assert np.array_equal(from_bag.outcome, from_txt.outcome)
