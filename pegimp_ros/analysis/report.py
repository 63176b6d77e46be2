"""Run every analysis on a trial table and write ``results.json``, ``report.md`` and figures."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numpy as np

from pegimp_ros.analysis import figures, stats
from pegimp_ros.analysis.predicted import (
    PredictorUnavailable,
    SuccessPredictor,
    load_predictor,
    predicted_successes,
)
from pegimp_ros.core.impedance import CATEGORIES, PARAMETER_NAMES, PEGS, ImpedanceError, category_of
from pegimp_ros.records import TrialTable

RESULTS_FORMAT = "pegimp-analysis/2"
DEFAULT_PREDICTED_SAMPLES = 1000
#: Seed offsets so that each peg's random draws are independent of the others.
_PEG_STREAM = {name: index for index, name in enumerate((*PEGS, "all"))}
_Value = TypeVar("_Value")


@dataclass(frozen=True)
class AnalysisOptions:
    """Settings of one analysis run (all of them go into ``results.json``)."""

    bins: int = 10
    seed: int = 0
    repetitions: int = 1000
    k_values: tuple[int, ...] = tuple(range(2, 11))
    replicates: int = 5
    model: str | None = None
    predicted_samples: int = 0
    predicted_max_draws: int = 500_000
    progress: bool = True
    draw_figures: bool = True

    def __post_init__(self) -> None:
        if self.bins < 2:
            raise ValueError(f"bins must be at least 2, got {self.bins}")
        if self.repetitions < 2:
            raise ValueError(f"repetitions must be at least 2, got {self.repetitions}")
        if self.predicted_samples < 0:
            raise ValueError("predicted samples must not be negative")
        if self.predicted_max_draws < 1:
            raise ValueError("predicted max draws must be positive")

    @property
    def predicted_target(self) -> int:
        """Predicted successes wanted per peg; 0 means the section is off."""
        if self.predicted_samples > 0:
            return self.predicted_samples
        return DEFAULT_PREDICTED_SAMPLES if self.model is not None else 0


@dataclass
class Progress:
    """Step lines on a stream (stderr by default), or nothing when disabled."""

    enabled: bool = True
    total: int = 7
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    _step: int = 0

    def step(self, name: str) -> _Step:
        self._step += 1
        return _Step(self, name, self._step)


class _Step:
    def __init__(self, progress: Progress, name: str, index: int) -> None:
        self._progress, self._name, self._index = progress, name, index
        self._start = 0.0

    def __enter__(self) -> None:
        self._start = time.perf_counter()
        if self._progress.enabled:
            print(f"analyze [{self._index}/{self._progress.total}] {self._name} ...",
                  file=self._progress.stream, flush=True)

    def __exit__(self, *exc: object) -> None:
        if self._progress.enabled and exc[0] is None:
            print(f"analyze [{self._index}/{self._progress.total}] {self._name}: "
                  f"{time.perf_counter() - self._start:.1f} s", file=self._progress.stream,
                  flush=True)


def plain(value: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats (to None) for strict JSON."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    return value


def _groups(table: TrialTable) -> Iterator[tuple[str, TrialTable]]:
    for peg in table.pegs():
        yield peg, table.select_peg(peg)
    yield "all", table


def category_successes(part: TrialTable) -> dict[str, list[int] | None]:
    """Successes per design category (small/medium/large) of each parameter; None if a value
    lies outside the renderable range (no category)."""
    result: dict[str, list[int] | None] = {}
    x = part.x[part.success]
    for column, name in enumerate(PARAMETER_NAMES):
        try:
            indices = [category_of(name, value) for value in x[:, column]]
        except ImpedanceError:
            result[name] = None
            continue
        result[name] = [indices.count(i) for i in range(len(CATEGORIES))]
    return result


def _rng(seed: int, peg: str) -> np.random.Generator:
    return np.random.default_rng([seed, _PEG_STREAM[peg]])


def analyse(table: TrialTable, options: AnalysisOptions,
            predictor_factory: Callable[[str | None], SuccessPredictor] = load_predictor,
            progress: Progress | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Compute every statistic; return (results for JSON, objects the figures need)."""
    progress = progress or Progress(enabled=False)
    results: dict[str, Any] = {
        "format": RESULTS_FORMAT,
        "settings": {"bins": options.bins, "seed": options.seed,
                     "random_subset_repetitions": options.repetitions,
                     "kmeans_k": list(options.k_values),
                     "kmeans_replicates": options.replicates,
                     "silhouette_metric": "sqeuclidean",
                     "predicted_target": options.predicted_target,
                     "predicted_max_draws": options.predicted_max_draws},
        "pegs": table.pegs(),
        "null_means": "undefined for these data (too few trials, constant values or a "
                      "singular matrix)",
    }
    extra: dict[str, Any] = {"hist": {}, "pca": {}, "labels": {}, "groups": {}}
    groups = list(_groups(table))

    with progress.step("success rates (Table I)"):
        results["success_rate"] = _success_rates(groups)
        results["excluded"] = _excluded_counts(table)
        kept = table.incomplete_kept()
        if kept:  # trials with lost wrench samples, kept (read with exclude_incomplete: none)
            results["incomplete_kept"] = {**kept, "all": sum(kept.values())}
        results["category_successes"] = {peg: category_successes(part) for peg, part in groups}
    with progress.step("histogram fits (Fig. 4)"):
        results["histogram_fits"] = _histogram_fits(groups, options.bins, extra["hist"])
    with progress.step("PCA of successes and random-subset test"):
        results["pca"], results["random_subset"] = _pca_and_random_subsets(groups, options,
                                                                           extra)
    with progress.step("k-means with silhouettes"):
        results["kmeans"] = _kmeans(groups, options, extra["labels"])
    with progress.step("MANOVA of the clusters"):
        results["manova"] = _manova(groups, extra["labels"])
    with progress.step("predicted-success distribution"):
        results["predicted"] = _predicted(table, options, predictor_factory)
    return plain(results), extra


def _success_rates(groups: list[tuple[str, TrialTable]]) -> dict[str, Any]:
    """Table I: trials, successes, partials and failures of each peg and of all."""
    rates: dict[str, Any] = {}
    for peg, part in groups:
        trials, successes = len(part), int(part.success.sum())
        reached = int(part.success_or_partial.sum())
        rates[peg] = {"trials": trials, "successes": successes,
                      "partials": reached - successes, "failures": trials - reached,
                      "rate": successes / trials if trials else None,
                      "success_or_partial_rate": reached / trials if trials else None}
    return rates


def _excluded_counts(table: TrialTable) -> dict[str, dict[str, int]]:
    """Aborted, rejected (and, when any, incomplete) trials of each peg and their sum."""
    excluded_all = {"aborted": 0, "rejected": 0}
    if any(c.get("incomplete") for c in table.excluded.values()):
        excluded_all["incomplete"] = 0  # trials with lost wrench samples, left out
    excluded: dict[str, dict[str, int]] = {}
    for peg in table.pegs():
        counts = table.excluded.get(peg, {"aborted": 0, "rejected": 0})
        excluded[peg] = {key: counts.get(key, 0) for key in excluded_all}
        for key in excluded_all:
            excluded_all[key] += excluded[peg][key]
    for peg, counts in table.excluded.items():
        if peg not in excluded:  # a peg whose trials were all aborted or rejected
            excluded[peg] = dict(counts)
            for key in excluded_all:
                excluded_all[key] += counts.get(key, 0)
    excluded["all"] = excluded_all
    return excluded


def _histogram_fits(groups: list[tuple[str, TrialTable]], bins: int,
                    fits_out: dict[str, Any]) -> dict[str, Any]:
    """Fig. 4: a linear fit to each parameter's success-rate histogram (fits kept in
    ``fits_out`` for the figures)."""
    fits: dict[str, Any] = {}
    for peg, part in groups:
        fits_out[peg] = {}
        fits[peg] = {}
        for column, name in enumerate(PARAMETER_NAMES):
            fit = stats.histogram_fit(part.x[:, column], part.success, bins)
            fits_out[peg][name] = fit
            fits[peg][name] = fit.as_dict()
    return fits


def _pca_and_random_subsets(groups: list[tuple[str, TrialTable]], options: AnalysisOptions,
                            extra: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """PCA of each peg's successes and the random-subset test of its VAF slope."""
    pcas: dict[str, Any] = {}
    subsets: dict[str, Any] = {}
    for peg, part in groups:
        x_success = part.x[part.success]
        extra["groups"][peg] = part
        if x_success.shape[0] >= 2:
            result = stats.pca(x_success)
            extra["pca"][peg] = result
            pcas[peg] = {"n": int(x_success.shape[0]), **result.as_dict()}
        else:
            pcas[peg] = {"n": int(x_success.shape[0]), "vaf": None, "cumulative": None,
                         "vaf3": None}
        subsets[peg] = stats.random_subset_test(part.x, part.success, options.repetitions,
                                                _rng(options.seed, peg))
    return pcas, subsets


def _kmeans(groups: list[tuple[str, TrialTable]], options: AnalysisOptions,
            labels_out: dict[str, Any]) -> dict[str, Any]:
    """K-means of each peg's successes, k chosen by silhouette (labels kept in ``labels_out``)."""
    kmeans: dict[str, Any] = {}
    for peg, part in groups:
        result = stats.kmeans_silhouette(part.x[part.success], options.k_values,
                                         options.replicates, options.seed)
        kmeans[peg] = result.as_dict()
        if result.labels is not None:
            labels_out[peg] = result.labels
    return kmeans


def _manova(groups: list[tuple[str, TrialTable]], labels: dict[str, Any]) -> dict[str, Any]:
    """One-way MANOVA of each peg's clusters."""
    manova: dict[str, Any] = {}
    for peg, part in groups:
        peg_labels = labels.get(peg)
        if peg_labels is None:
            manova[peg] = {"dimensions": [], "dimension": None,
                           "note": "no clustering (too few successes)"}
            continue
        manova[peg] = stats.manova1(part.x[part.success], peg_labels)
    return manova


def _predicted(table: TrialTable, options: AnalysisOptions,
               predictor_factory: Callable[[str | None], SuccessPredictor]) -> dict[str, Any]:
    """Figs. 9-10: a predictor's successes over uniform draws, or why it is off."""
    target = options.predicted_target
    if target == 0:
        return {"enabled": False, "reason": "off (give --model or --predicted-samples N)"}
    try:
        model = predictor_factory(options.model)
        summary = predicted_successes(
            model, table.pegs(), target, _rng(options.seed, "all"),
            max_draws=options.predicted_max_draws, bins=options.bins)
    except PredictorUnavailable as error:
        return {"enabled": False, "reason": str(error)}
    return {"enabled": True, "model": options.model or "shipped", "target": target,
            "pegs": summary}


def _fmt(value: Any, digits: int = 3, percent: bool = False) -> str:
    if value is None:
        return "n/a"
    if percent:
        return f"{100.0 * value:.2f}%"
    if isinstance(value, int):
        return str(value)
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:.{digits}g}"
    return f"{value:.{digits}f}"


def _p(value: float | None) -> str:
    """A p-value for a table cell: ``< 1e-16`` below double precision's resolution."""
    return "n/a" if value is None else figures.format_p(value, digits=3)


def shown(groups: Mapping[str, _Value]) -> dict[str, _Value]:
    """The groups a reader is shown: without ``all`` when it would only repeat the one peg
    (``results.json`` keeps it)."""
    if sum(1 for name in groups if name != "all") == 1:
        return {name: value for name, value in groups.items() if name != "all"}
    return dict(groups)


def write_figures(results: dict[str, Any], extra: dict[str, Any], out: Path,
                  seed: int) -> list[Path]:
    """Draw every figure into ``out``; return their paths."""
    paths = [figures.success_rates(shown(results["success_rate"]), out / "success_rates.png")]
    for peg, fits in shown(extra["hist"]).items():
        paths.append(figures.histogram_fits(peg, fits, out / f"histograms_{peg}.png"))
    pcas = shown(extra["pca"])
    if pcas:
        paths.append(figures.vaf(pcas, out / "pca_vaf.png"))
    for peg, result in pcas.items():
        part: TrialTable = extra["groups"][peg]
        paths.append(figures.projection(peg, result, part.x[part.success],
                                        part.x[~part.success], out / f"pca_projection_{peg}.png",
                                        seed=seed))
    subsets = shown(results["random_subset"])
    if any(t["success_slope"] is not None for t in subsets.values()):
        paths.append(figures.random_subsets(subsets, out / "random_subsets.png"))
    clustered = {p: k for p, k in shown(results["kmeans"]).items() if k["best_k"] is not None}
    if clustered:
        paths.append(figures.silhouettes(clustered, out / "kmeans_silhouette.png"))
    for peg, labels in shown(extra["labels"]).items():
        if peg in pcas:
            part = extra["groups"][peg]
            paths.append(figures.clusters(peg, extra["pca"][peg], part.x[part.success], labels,
                                          out / f"kmeans_clusters_{peg}.png"))
    predicted = results.get("predicted", {})
    if predicted.get("enabled"):
        for peg, summary in predicted["pegs"].items():
            part = extra["groups"][peg]
            paths.append(figures.predicted(peg, summary, part.x[part.success],
                                           out / f"predicted_{peg}.png"))
    return paths


def render_report(results: dict[str, Any], figure_names: list[str], source: str,
                  elapsed_s: float, runs: Sequence[Mapping[str, Any]] | None = None) -> str:
    """The Markdown report: what ran (``runs``, a campaign's), then every table of the paper
    this data allows, with the figures."""
    settings = results["settings"]
    lines = ["# Analysis report", "",
             f"Input: {source}. Seed {settings['seed']}, "
             f"{settings['bins']} histogram bins, "
             f"{settings['random_subset_repetitions']} random subsets, k-means "
             f"k = {settings['kmeans_k'][0]}..{settings['kmeans_k'][-1]} "
             f"with {settings['kmeans_replicates']} replicates. "
             f"Runtime {elapsed_s:.1f} s. Every number is in `results.json` "
             "(null = undefined for these data).", ""]
    pegs = [name for name in results["success_rate"] if name != "all"]
    if len(pegs) == 1:
        lines += [f"One peg only ({pegs[0]}): the tables and figures leave out the `all` rows, "
                  "which would repeat it (`results.json` keeps them).", ""]
    if runs is not None:
        lines += what_ran_section(runs)
    lines += _success_rate_section(results, figure_names)
    lines += _histogram_section(results, figure_names)
    lines += _pca_section(results, figure_names)
    lines += _kmeans_section(results, figure_names)
    lines += _manova_section(results)
    lines += _predicted_section(results, figure_names)
    return "\n".join(lines) + "\n"


def what_ran_section(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The campaign's runs as its campaign.yaml records them, one item each."""
    lines = ["## What ran", ""]
    if not runs:
        return lines + ["No run is recorded in `campaign.yaml` (a campaign from before runs "
                        "were recorded).", ""]
    lines += [f"{len(runs)} run{'s' if len(runs) != 1 else ''} of `pegimp campaign`, "
              "from `campaign.yaml`:", ""]
    lines += [f"- {_run_line(run)}" for run in runs]
    return lines + [""]


def _run_line(run: Mapping[str, Any]) -> str:
    """One run: when and how it ended, the software, what it ran on where, the models."""
    software = run.get("software") or {}
    if "commit" in software:
        checkout = (f"commit {str(software['commit'])[:12]}, "
                    f"{'dirty' if software.get('dirty') else 'clean'} tree")
    else:
        checkout = str(software.get("git", "checkout unknown"))
    options = ", ".join(f"{k} {v}" for k, v in (run.get("backend_options") or {}).items())
    parts = [f"**run {run.get('run', '?')}**: {run.get('started_at', '?')} to "
             f"{run.get('ended_at', '?')}, {run.get('end', 'no end recorded (running?)')}",
             f"pegimp {software.get('pegimp', '?')} ({checkout})",
             f"design {run.get('design', '?')}, seed {run.get('seed', '?')}",
             f"backend {run.get('backend', '?')}" + (f" ({options})" if options else ""),
             f"on host {run.get('host', '?')}"]
    for cell, about in sorted((run.get("cells") or {}).items()):
        parts.append(f"cell {cell}: " + ", ".join(f"{k} {v}" for k, v in about.items()))
    for name, model in (run.get("models") or {}).items():
        parts.append(f"{name} model {model.get('path', '?')} (sha256 {model.get('sha256')})")
    return "; ".join(parts)


def _success_rate_section(results: dict[str, Any], figure_names: list[str]) -> list[str]:
    """Section 1: Table I and the successes per design category."""
    lines = ["## 1. Success rate per peg (Table I)", "",
             "| peg | trials | successes | partials | failures | success rate | "
             "success-or-partial rate | aborted | rejected |",
             "|---|---|---|---|---|---|---|---|---|"]
    for peg, row in shown(results["success_rate"]).items():
        excluded = results["excluded"].get(peg, {"aborted": 0, "rejected": 0})
        lines.append(f"| {peg} | {row['trials']} | {row['successes']} | {row['partials']} | "
                     f"{row['failures']} | {_fmt(row['rate'], percent=True)} | "
                     f"{_fmt(row['success_or_partial_rate'], percent=True)} | "
                     f"{excluded['aborted']} | {excluded['rejected']} |")
    lines += ["", "Trials = successes + partials + failures; a partial is a trial that reached "
              "the partial-success depth but not the success depth (the authors' "
              "`partialSuccess` column is the success-or-partial count). Aborted and rejected "
              "trials are excluded from every statistic."]
    incomplete = results["excluded"].get("all", {}).get("incomplete", 0)
    if incomplete:
        noun = "trial" if incomplete == 1 else "trials"
        lines += [f"{incomplete} {noun} with incomplete wrench data (samples lost on the way) "
                  "excluded too."]
    kept = results.get("incomplete_kept", {}).get("all", 0)
    if kept:
        noun = "trial has" if kept == 1 else "trials have"
        lines += [f"{kept} {noun} incomplete wrench data (samples lost on the way); the "
                  "statistics include them (`--exclude-incomplete` leaves them out)."]
    lines += [""]
    if "success_rates.png" in figure_names:
        lines += ["![success rates](success_rates.png)", ""]
    categories = shown(results["category_successes"])
    lines += ["Successes per design category (small/medium/large, the paper's bins):", "",
              "| parameter | " + " | ".join(categories) + " |",
              "|---|" + "---|" * len(categories)]
    for name in PARAMETER_NAMES:
        cells = ["/".join(map(str, c[name])) if c[name] is not None else "n/a"
                 for c in categories.values()]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines + [""]


def _histogram_section(results: dict[str, Any], figure_names: list[str]) -> list[str]:
    """Section 2: the histogram fits of each peg (Fig. 4)."""
    lines = ["## 2. Success-rate histograms with linear fits (Fig. 4, appendix tables)", "",
             f"{results['settings']['bins']} equal-width bins between each parameter's "
             "observed min and max (a parameter on an evenly spaced grid of fewer levels, such "
             "as the damping ratios, gets one bin per level, centred on it); rate = successes / "
             "trials per bin (fraction); the line is fitted to (bin centre in the parameter's "
             "units, rate); p tests a zero slope.", ""]
    for peg, fits in shown(results["histogram_fits"]).items():
        lines += [f"### {peg}", "", "| parameter | R² | slope (1/unit) | p |", "|---|---|---|---|"]
        for name in PARAMETER_NAMES:
            fit = fits[name]
            lines.append(f"| {name} | {_fmt(fit['r2'])} | {_fmt(fit['slope'], 3)} | "
                         f"{_p(fit['p'])} |")
        lines += [""]
        if f"histograms_{peg}.png" in figure_names:
            lines += [f"![histograms {peg}](histograms_{peg}.png)", ""]
    return lines


def _pca_section(results: dict[str, Any], figure_names: list[str]) -> list[str]:
    """Section 3: PCA of the successes and the random-subset test."""
    lines = ["## 3. PCA of the successful trials (raw units, mean-centred)", "",
             "| peg | successes | VAF PC1..PC8 (%) | VAF3 (%) | success slope | random slope "
             "(mean ± sd) | t | p | rank p |", "|---|---|---|---|---|---|---|---|---|"]
    for peg, result in shown(results["pca"]).items():
        test = results["random_subset"][peg]
        vaf = " / ".join(f"{v:.1f}" for v in result["vaf"]) if result["vaf"] else "n/a"
        random_slope = ("n/a" if test["random_slope_mean"] is None else
                        f"{test['random_slope_mean']:.2f} ± {test['random_slope_sd']:.2f}")
        lines.append(f"| {peg} | {result['n']} | {vaf} | {_fmt(result['vaf3'], 2)} | "
                     f"{_fmt(test['success_slope'], 2)} | {random_slope} | {_fmt(test['t'], 2)} "
                     f"| {_p(test['p'])} | {_fmt(test.get('rank_p'), 2)} |")
    lines += ["", "Slope: least-squares slope of the VAF of PCs 1-3 against PC number "
              "(percent per PC); random subsets have as many trials as there are successes, "
              "drawn from all trials of the peg. t and p: the paper's paired t-test of the "
              "successes' slope against the random slopes (its p shrinks as repetitions grow); "
              "rank p: the share of random subsets at least as steep as the successes, "
              "(1 + count) / (1 + repetitions).", ""]
    lines += [f"![{name}]({name})" for name in figure_names
              if name.startswith(("pca_vaf", "pca_projection", "random_subsets"))]
    return lines


def _kmeans_section(results: dict[str, Any], figure_names: list[str]) -> list[str]:
    """Section 4: the k-means clusters of the successes."""
    lines = ["", "## 4. K-means clusters of the successful trials", "",
             "| peg | best k | mean silhouette at best k | cluster sizes |", "|---|---|---|---|"]
    for peg, result in shown(results["kmeans"]).items():
        best = result["best_k"]
        score = result["silhouette"].get(str(best)) if best is not None else None
        lines.append(f"| {peg} | {best if best is not None else 'n/a'} | {_fmt(score)} | "
                     f"{' / '.join(map(str, result['sizes'])) if result['sizes'] else 'n/a'} |")
    return lines + [""] + [f"![{name}]({name})" for name in figure_names
                           if name.startswith("kmeans")]


def _manova_section(results: dict[str, Any]) -> list[str]:
    """Section 5: the MANOVA dimension test of the clusters."""
    lines = ["", "## 5. One-way MANOVA of the clusters (MATLAB manova1 dimension test)", "",
             "| peg | d | Wilks' Λ | chi² | dof | p |", "|---|---|---|---|---|---|"]
    manova = shown(results["manova"])
    for peg, result in manova.items():
        if not result.get("dimensions"):
            lines.append(f"| {peg} | n/a | n/a | n/a | n/a | {result.get('note', 'n/a')} |")
        for row in result.get("dimensions", []):
            lines.append(f"| {peg} | {row['d']} | {_fmt(row['wilks_lambda'], 4)} | "
                         f"{_fmt(row['chi2'], 1)} | {row['dof']} | {_p(row['p'])} |")
    return lines + [
        "", "Estimated dimension of the cluster means (smallest d not rejected at 5%): " +
        ", ".join(f"{peg} {r.get('dimension')}" for peg, r in manova.items()), ""]


def _predicted_section(results: dict[str, Any], figure_names: list[str]) -> list[str]:
    """Section 6: the predicted-success distribution (Figs. 9-10), or why it is off."""
    lines = ["## 6. Predicted-success distribution (Figs. 9-10)", ""]
    predicted = results["predicted"]
    if not predicted.get("enabled"):
        return lines + [f"Not computed: {predicted.get('reason')}.", ""]
    lines += [f"Model: {predicted['model']}; uniform draws over the renderable ranges until "
              f"{predicted['target']} predicted successes (p ≥ 0.5) per peg.", "",
              "| peg | draws | predicted successes | rate |", "|---|---|---|---|"]
    for peg, summary in predicted["pegs"].items():
        lines.append(f"| {peg} | {summary['draws']} | {summary['successes']} | "
                     f"{_fmt(summary['rate'], percent=True)} |")
    return lines + [""] + [f"![{name}]({name})" for name in figure_names
                           if name.startswith("predicted")]


def run_analysis(table: TrialTable, out: str | Path, options: AnalysisOptions = AnalysisOptions(),
                 source: str = "trials",
                 predictor_factory: Callable[[str | None], SuccessPredictor] = load_predictor,
                 runs: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Analyse ``table``; write ``results.json``, ``report.md`` and PNG figures into ``out``.

    ``source`` names the input in the report (Markdown, e.g. ``"`runs/a/bag` (bag)"``);
    ``runs``, a campaign's runs (campaign.yaml), make the report's first section, "What ran"
    (None: no such section; they are not part of ``results.json``, which holds no timing).
    """
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(enabled=options.progress)
    results, extra = analyse(table, options, predictor_factory, progress)
    with progress.step("figures and report"):
        paths = write_figures(results, extra, out, options.seed) if options.draw_figures else []
        text = json.dumps(results, indent=1, allow_nan=False)
        (out / "results.json").write_text(text + "\n", encoding="utf-8")
        report = render_report(results, [p.name for p in paths], source,
                               time.perf_counter() - start, runs)
        (out / "report.md").write_text(report, encoding="utf-8")
    return results
