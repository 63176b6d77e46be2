"""The report section of an adaptive campaign: successes against trials, the feasibility map.

ROS-free. For each peg of a campaign directory written with ``--design adaptive``:

* whether the prior was trained on the peg's own data (a run with ``--allow-prior-on-target``
  recorded it in ``adaptive_runs.csv``): then its trial counts are not those of a new peg, and
  the section says so above its table;

* the successes against the trials run (trial-id order; REJECTED rows are no trials), beside
  what random sampling would have found. With ``--pool replay`` the reference is the
  **hypergeometric expectation** over the pool (n draws without replacement from the N recorded
  sets, S of them successes: n S / N, with its 5-95 % band); otherwise, when the authors' data
  of the peg is at hand (``PEGIMP_DATA_DIR``), the **binomial expectation** at the published
  sweep's success rate; otherwise none (the pool's outcomes are unknown), and the report says so.
* the final feasibility map: the campaign's model (the learner's boosting model fitted on all
  its trials, without the prior) over the two most informative parameters, chosen by permutation
  importance (mean change of the predicted success when that parameter's values are shuffled
  among the trials); the other six are held at the median of the successful trials (of all
  trials when there is none).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from pegimp_ros.adaptive.learner import OUTCOME_VALUE, AdaptiveLearner
from pegimp_ros.adaptive.planner import read_runs
from pegimp_ros.adaptive.pools import UNKNOWN_PEGS
from pegimp_ros.core.impedance import PARAMETER_NAMES, UNITS, renderable_bounds
from pegimp_ros.core.outcome import STATISTICS_OUTCOMES, Outcome

#: Grid points per axis of the feasibility map.
MAP_GRID: Final = 40
#: Shuffles per parameter in the permutation importance.
PERMUTATIONS: Final = 5


def load_adaptive(directory: str | Path) -> dict[str, Any] | None:
    """The adaptive section's numbers for a campaign directory; ``None`` for other designs."""
    import yaml

    from pegimp_ros.campaign.store import (
        CAMPAIGN_FILE,
        RESULTS_FILE,
        TRIALS_FILE,
        read_plan,
        read_results,
    )

    directory = Path(directory)
    if directory.is_file():
        directory = directory.parent
    campaign_file = directory / CAMPAIGN_FILE
    if not campaign_file.is_file():
        return None
    config = (yaml.safe_load(campaign_file.read_text()) or {}).get("config", {})
    if config.get("design") != "adaptive":
        return None
    rows = sorted(read_results(directory / RESULTS_FILE).values(), key=lambda r: r.trial_id)
    plan = read_plan(directory / TRIALS_FILE, repair=False)
    runs = read_runs(directory)
    on_target = _prior_on_target(runs)
    pegs: dict[str, Any] = {}
    for peg in config.get("pegs", []):
        mine = [r for r in rows if r.peg == peg]
        pegs[peg] = _peg_summary(peg, mine, config,
                                 unsent=sum(1 for t in plan if t.peg == peg)
                                 - len(mine))
        pegs[peg]["prior_on_target"] = (
            "yes" if peg in on_target else UNKNOWN_PEGS if UNKNOWN_PEGS in on_target else "no")
    return {"config": {k: config.get(k) for k in ("target_successes", "budget", "batch", "pool",
                                                   "prior", "goal", "seed")},
            "runs": runs, "pegs": pegs}


def _prior_on_target(runs: Sequence[dict[str, Any]]) -> set[str]:
    """The pegs whose own data the prior was trained on, as any run recorded it (with
    ``--allow-prior-on-target``), and :data:`UNKNOWN_PEGS` when its card did not say."""
    return {peg for run in runs for peg in str(run.get("prior_on_target") or "").split()}


def _peg_summary(peg: str, rows: Sequence[Any], config: dict[str, Any],
                 unsent: int) -> dict[str, Any]:
    labels = {outcome.name for outcome in STATISTICS_OUTCOMES}
    labelled = [r for r in rows if r.outcome in labels]
    success = np.array([r.outcome == Outcome.SUCCESS.name for r in labelled], dtype=bool)
    summary: dict[str, Any] = {
        "trials": len(labelled), "successes": int(success.sum()),
        "rejected": len(rows) - len(labelled), "proposed_without_outcome": max(0, unsent),
        "cumulative_successes": np.cumsum(success).astype(int).tolist(),
        "reference": _reference(peg, len(labelled), config),
    }
    summary["map"] = _feasibility_map(peg, labelled, config) if len(labelled) >= 8 else {
        "enabled": False, "reason": f"only {len(labelled)} trials (8 needed for a model)"}
    return summary


def _reference(peg: str, n: int, config: dict[str, Any]) -> dict[str, Any]:
    """What random sampling would have found after 1..n trials, and how it was computed."""
    counts = _pool_counts(peg, config)
    trials = np.arange(1, n + 1)
    if counts is not None:
        from scipy.stats import hypergeom

        successes, total = counts
        drawn = np.minimum(trials, total)
        distribution = hypergeom(total, successes, drawn)
        return {"kind": "hypergeometric",
                "text": f"hypergeometric expectation: random draws without replacement from "
                        f"the pool's {total} recorded sets, {successes} of them successes",
                "mean": (drawn * successes / total).tolist(),
                "low": distribution.ppf(0.05).tolist(), "high": distribution.ppf(0.95).tolist()}
    rate = _published_rate(peg)
    if rate is not None:
        from scipy.stats import binom

        return {"kind": "binomial",
                "text": f"binomial expectation at the published sweep's success rate for "
                        f"{peg} ({100 * rate:.2f} %)",
                "mean": (trials * rate).tolist(), "low": binom.ppf(0.05, trials, rate).tolist(),
                "high": binom.ppf(0.95, trials, rate).tolist()}
    return {"kind": "none", "text": "no random-sampling reference: the outcomes of the pool "
                                    "are unknown (no replay pool, no published data for the peg)"}


def _pool_counts(peg: str, config: dict[str, Any]) -> tuple[int, int] | None:
    """(successes, sets) of a replay pool; ``None`` for other pools or unreadable data."""
    if config.get("pool") != "replay" or not config.get("replay_data"):
        return None
    from pegimp_ros.core.impedance import ImpedanceParameters
    from pegimp_ros.robot.replay.data import ReplayData, ReplayDataError

    try:
        data = ReplayData.load(config["replay_data"])
    except (OSError, ReplayDataError, ValueError):
        return None
    sets = data.sets(peg)
    seen: set[tuple[int, ...]] = set()
    successes = 0
    for row in sets:
        key = data.key(row)
        if key in seen:
            continue
        seen.add(key)
        recorded = data.lookup(peg, ImpedanceParameters.from_sequence(row))
        successes += sum(1 for t in recorded if Outcome(t.outcome) is Outcome.SUCCESS)
    return successes, len(sets)


def _published_rate(peg: str) -> float | None:
    from pegimp_ros.core.paper_data import (
        PaperDataError,
        default_data_dir,
        paper_file,
        read_paper_file,
    )

    directory = default_data_dir()
    if directory is None:
        return None
    try:
        trials = read_paper_file(paper_file(directory, peg), peg)
    except (OSError, PaperDataError, ValueError):
        return None
    return float(np.mean(trials.success)) if len(trials) else None


def _feasibility_map(peg: str, labelled: Sequence[Any], config: dict[str, Any]) -> dict[str, Any]:
    """The final model's predicted success over its two most informative parameters."""
    x = np.array([r.parameters.as_tuple() for r in labelled], dtype=np.float64)
    y = np.array([OUTCOME_VALUE[r.outcome] for r in labelled], dtype=np.float64)
    if len(np.unique(y)) < 2:
        return {"enabled": False, "reason": "every trial had the same outcome"}
    learner = AdaptiveLearner(peg, goal=config.get("goal") or "successes",
                              seed=int(config.get("seed") or 0))
    rng = np.random.default_rng(int(config.get("seed") or 0))
    shuffled = []
    for j in range(x.shape[1]):
        for _ in range(PERMUTATIONS):
            copy = x.copy()
            copy[:, j] = rng.permutation(copy[:, j])
            shuffled.append(copy)
    low, high = renderable_bounds()
    anchor = np.median(x[y >= 2.0] if (y >= 2.0).any() else x, axis=0)
    # One fit: the trials, their shuffled copies and the map's grid scored together.
    grid_axes: list[np.ndarray] = []
    queries = [x, *shuffled]
    first_pass = learner.score(x, y, np.vstack(queries))
    assert first_pass is not None  # eight trials and two outcomes: the model fits
    base = first_pass[:len(x)]
    changes = [float(np.mean(np.abs(first_pass[len(x) * (1 + k):len(x) * (2 + k)] - base)))
               for k in range(len(shuffled))]
    importance = np.array(changes).reshape(x.shape[1], PERMUTATIONS).mean(axis=1)
    first, second = (int(i) for i in np.argsort(-importance)[:2])
    for j in (first, second):
        grid_axes.append(np.linspace(low[j], high[j], MAP_GRID))
    mesh_a, mesh_b = np.meshgrid(grid_axes[0], grid_axes[1])
    grid = np.tile(anchor, (mesh_a.size, 1))
    grid[:, first] = mesh_a.ravel()
    grid[:, second] = mesh_b.ravel()
    predicted = learner.score(x, y, grid)
    assert predicted is not None
    return {"enabled": True,
            "importance": {name: float(v) for name, v in zip(PARAMETER_NAMES, importance)},
            "axes": [PARAMETER_NAMES[first], PARAMETER_NAMES[second]],
            "grid": [axis.tolist() for axis in grid_axes],
            "predicted": predicted.reshape(MAP_GRID, MAP_GRID).tolist(),
            "held_at": {name: float(v) for name, v in zip(PARAMETER_NAMES, anchor)},
            "trials": {"x": x[:, [first, second]].tolist(), "outcome_value": y.tolist()}}


# --- figures ------------------------------------------------------------------------------------
def write_adaptive_figures(summary: dict[str, Any], out: Path) -> list[Path]:
    """Per peg: successes against trials (with the reference) and the feasibility map."""
    from pegimp_ros.analysis.figures import _figure, _save

    paths = []
    for peg, part in summary["pegs"].items():
        figure = _figure(6.0, 3.6)
        axes = figure.add_subplot()
        trials = np.arange(1, part["trials"] + 1)
        axes.step(trials, part["cumulative_successes"], where="post", label="adaptive campaign")
        reference = part["reference"]
        if reference["kind"] != "none" and part["trials"]:
            axes.plot(trials, reference["mean"], "k--", label=f"random ({reference['kind']})")
            axes.fill_between(trials, reference["low"], reference["high"], color="0.85",
                              label="random, 5-95 %")
        axes.set_xlabel("trials run")
        axes.set_ylabel("verified successes")
        axes.set_title(f"{peg}: successes against trials")
        axes.legend(loc="upper left", fontsize=8)
        paths.append(_save(figure, out / f"adaptive_successes_{peg}.png"))
        feasibility = part["map"]
        if feasibility.get("enabled"):
            paths.append(_map_figure(peg, feasibility, out / f"adaptive_map_{peg}.png"))
    return paths


#: Marker, fill and label of each outcome on the feasibility map: filled, with a black edge,
#: so that each shows on dark and on light (yellow) parts of the map alike.
MAP_MARKERS: Final = ((0.0, "X", "white", "failure"), (1.0, "o", "white", "partial"),
                      (2.0, "*", "red", "success"))


def _map_figure(peg: str, feasibility: dict[str, Any], path: Path) -> Path:
    from pegimp_ros.analysis.figures import _figure, _save

    # The legend sits below the map: inside it would cover a corner (often the success one).
    figure = _figure(5.6, 4.6, right=0.88, bottom=0.2)
    axes = figure.add_subplot()
    a, b = feasibility["axes"]
    image = axes.pcolormesh(feasibility["grid"][0], feasibility["grid"][1],
                            np.asarray(feasibility["predicted"]), vmin=0.0, vmax=1.0,
                            cmap="viridis", shading="auto")
    figure.colorbar(image, ax=axes, label="predicted success")
    points = np.asarray(feasibility["trials"]["x"]).reshape(-1, 2)
    value = np.asarray(feasibility["trials"]["outcome_value"])
    for level, marker, fill, label in MAP_MARKERS:
        chosen = value == level
        if chosen.any():
            axes.scatter(points[chosen, 0], points[chosen, 1], marker=marker, s=30 if
                         marker == "*" else 22, c=fill, edgecolors="black", linewidths=0.7,
                         label=label)
    axes.set_xlabel(f"{a} ({UNITS[a]})" if UNITS[a] else a)
    axes.set_ylabel(f"{b} ({UNITS[b]})" if UNITS[b] else b)
    axes.set_title(f"{peg}: final feasibility map")
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=7,
                frameon=False)
    return _save(figure, path)


# --- report -------------------------------------------------------------------------------------
def adaptive_section(summary: dict[str, Any], figure_names: Sequence[str]) -> list[str]:
    """The Markdown section "Adaptive campaign"."""
    config = summary["config"]
    lines = ["## Adaptive campaign", "",
             f"Goal {config.get('goal')}, {_stop_rules_text(config, summary.get('runs', []))}"
             f"; pool {config.get('pool') or 'free proposals'}"
             f"; prior {config.get('prior') or 'none'}; seed {config.get('seed')}. Trials are "
             "counted in trial-id order; REJECTED sets are no trials.", "",
             *_prior_on_target_lines(summary["pegs"]),
             "| peg | trials | successes | success rate | random reference after as many trials "
             "| rejected | proposed, not run |", "|---|---|---|---|---|---|---|"]
    for peg, part in summary["pegs"].items():
        n = part["trials"]
        reference = part["reference"]
        expected = (f"{reference['mean'][-1]:.1f} [{reference['low'][-1]:.0f}-"
                    f"{reference['high'][-1]:.0f}]" if reference["kind"] != "none" and n
                    else "n/a")
        rate = f"{100 * part['successes'] / n:.1f} %" if n else "n/a"
        lines.append(f"| {peg} | {n} | {part['successes']} | {rate} | {expected} | "
                     f"{part['rejected']} | {part['proposed_without_outcome']} |")
    lines.append("")
    for peg, part in summary["pegs"].items():
        lines += [f"### {peg}", "", f"Random-sampling reference: {part['reference']['text']}.",
                  ""]
        name = f"adaptive_successes_{peg}.png"
        if name in figure_names:
            lines += [f"![successes against trials, {peg}]({name})", ""]
        feasibility = part["map"]
        if not feasibility.get("enabled"):
            lines += [f"Feasibility map: not drawn ({feasibility.get('reason')}).", ""]
            continue
        ranked = sorted(feasibility["importance"].items(), key=lambda kv: -kv[1])
        lines += ["Final feasibility map over " + " and ".join(feasibility["axes"])
                  + " (permutation importance: " + ", ".join(
                      f"{k} {v:.3f}" for k, v in ranked[:4]) + ", ...); the other parameters "
                  "are held at the median of the successful trials.", ""]
        name = f"adaptive_map_{peg}.png"
        if name in figure_names:
            lines += [f"![feasibility map, {peg}]({name})", ""]
    return lines


def _prior_on_target_lines(pegs: dict[str, Any]) -> list[str]:
    """A bold paragraph for each peg the prior was trained on, or may have been (its card did
    not say); [] when it knew none of them, or there is no prior."""
    lines = []
    for peg, part in pegs.items():
        if part.get("prior_on_target") == "yes":
            lines += [f"**{peg}: the prior was trained on this peg's own data "
                      "(--allow-prior-on-target): trial counts are not those of a new peg.**", ""]
        elif part.get("prior_on_target") == UNKNOWN_PEGS:
            lines += [f"**{peg}: the prior's model card does not say which pegs it was trained "
                      "on (--allow-prior-on-target): trial counts may not be those of a new "
                      "peg.**", ""]
    return lines


def _rules(rules: dict[str, Any]) -> str:
    return ", ".join(part for part in (
        f"target {rules['target_successes']} successes" if rules.get("target_successes")
        else "", f"budget {rules['budget']} trials" if rules.get("budget") else "") if part)


def _stop_rules_text(config: dict[str, Any], runs: Sequence[dict[str, Any]]) -> str:
    """The stop rules the campaign was created with and, after a resume, those of its last run."""
    created = _rules(config)
    if len(runs) < 2:
        return created
    last = _rules(runs[-1])
    resumes = len(runs) - 1
    times = "once" if resumes == 1 else f"{resumes} times"
    if last == created:
        return f"{created} (resumed {times} with the same stop rules)"
    return f"created with {created}; resumed {times}, last run (resumed) with {last}"


def add_adaptive_report(directory: str | Path, out: str | Path, results: dict[str, Any],
                        draw_figures: bool = True) -> dict[str, Any] | None:
    """Append the section to ``out/report.md`` and the numbers to ``results``; ``None`` for a
    campaign of another design (nothing written)."""
    summary = load_adaptive(directory)
    if summary is None:
        return None
    out = Path(out)
    paths = write_adaptive_figures(summary, out) if draw_figures else []
    report = out / "report.md"
    text = report.read_text(encoding="utf-8") if report.exists() else ""
    section = "\n".join(adaptive_section(summary, [p.name for p in paths])) + "\n"
    report.write_text(text.rstrip("\n") + "\n\n" + section, encoding="utf-8")
    results["adaptive"] = summary
    numbers = out / "results.json"
    if numbers.exists():
        import json

        stored = json.loads(numbers.read_text(encoding="utf-8"))
        stored["adaptive"] = summary
        numbers.write_text(json.dumps(stored, indent=1, allow_nan=False) + "\n",
                           encoding="utf-8")
    return summary
