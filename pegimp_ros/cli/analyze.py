"""``pegimp analyze INPUT --out DIR``: the paper's analyses, figures and a report."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pegimp_ros.cli._arguments import int_at_least
from pegimp_ros.cli.main import CommandError, plural
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE
from pegimp_ros.records.campaign_dir import CAMPAIGN_FILE, RESULTS_FILE


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "analyze", help="success rates, histogram fits, PCA, k-means, MANOVA and a report",
        description="Analyse trials from a folder of the authors' parameters_<peg>.txt files, "
                    f"a campaign directory (its {RESULTS_FILE}, cross-checked with all its bags), "
                    f"or a rosbag2 bag (directory or .mcap) holding {TRIAL_RESULT_TYPE} "
                    "messages. Writes report.md, "
                    "results.json and PNG figures into --out.")
    parser.add_argument("input", help="txt folder or file, campaign directory, bag or .mcap")
    parser.add_argument("--out", required=True,
                        help="output directory, created if missing (required)")
    parser.add_argument("--bins", type=int_at_least(2), default=10,
                        help="equal-width bins per parameter histogram (default 10)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed for k-means, random subsets and sampling (default 0)")
    parser.add_argument("--repetitions", type=int_at_least(2), default=1000,
                        help="random subsets in the PCA subset test (default 1000)")
    parser.add_argument("--model", default=None,
                        help="feasibility model directory or authors' .pth for the "
                             "predicted-success section; turns the section on (default: off)")
    parser.add_argument("--predicted-samples", type=int_at_least(0), default=0,
                        help="predicted successes wanted per peg; > 0 turns the section on "
                             "with the shipped model unless --model is given (default 0: off; "
                             "1000 when only --model is given)")
    parser.add_argument("--predicted-max-draws", type=int_at_least(1), default=500_000,
                        help="most uniform draws per peg in the predicted section "
                             "(default 500000)")
    parser.add_argument("--no-figures", action="store_true",
                        help="numbers and report only, no PNG figures (faster; default: "
                             "draw them)")
    parser.add_argument("--exclude-incomplete", action="store_true",
                        help="leave out trials whose wrench data is incomplete (samples lost "
                             "on the way; counted in the report); default: kept and counted")
    parser.add_argument("--no-progress", action="store_true",
                        help="no step lines on stderr (default: one line per step)")
    parser.add_argument("--trial", type=int_at_least(0), default=None, metavar="N",
                        help="only plot trial N of a bag or campaign recorded with --fri: FRI "
                             "joint torques next to the wrench, OUT/trial_N.png (default: the "
                             "full analysis)")
    parser.set_defaults(handler=_analyze)


def _analyze(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from pegimp_ros.analysis.report import AnalysisOptions, run_analysis
    from pegimp_ros.records import RecordsError, SourceKind, read_table, source_kind

    start = time.perf_counter()
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out} is a file; give a directory (created if missing)")
    if args.trial is not None:
        from pegimp_ros.cli.analyze_trial import plot_one_trial

        return plot_one_trial(Path(args.input), args.trial, out)
    try:
        options = AnalysisOptions(bins=args.bins, seed=args.seed, repetitions=args.repetitions,
                                  model=args.model, predicted_samples=args.predicted_samples,
                                  predicted_max_draws=args.predicted_max_draws,
                                  progress=not args.no_progress,
                                  draw_figures=not args.no_figures)
        kind = source_kind(args.input)
        table = read_table(args.input, exclude_incomplete=args.exclude_incomplete)
    except (RecordsError, ValueError) as error:
        raise CommandError(str(error)) from error
    source = f"`{args.input}` ({kind})"
    used = ""
    runs = None
    if kind is SourceKind.CAMPAIGN:
        from pegimp_ros.records.runs import read_runs

        used, checked = _check_campaign(Path(args.input))
        source += "; " + checked
        directory = _campaign_directory(Path(args.input))
        runs = read_runs(directory) if (directory / CAMPAIGN_FILE).is_file() else None
    elif kind is SourceKind.BAG:
        _note_other_bags(Path(args.input))
    try:
        results = run_analysis(table, args.out, options, source=source, runs=runs)
    except OSError as error:
        raise CommandError(f"cannot write into {args.out}: {error.strerror or error}") from error
    if kind is SourceKind.CAMPAIGN:
        _adaptive_section(Path(args.input), Path(args.out), results, not args.no_figures)
    predicted = results["predicted"]
    if options.predicted_target and not predicted.get("enabled"):
        print(f"pegimp analyze: warning: predicted-success section not computed: "
              f"{predicted.get('reason')}", file=sys.stderr)
    rates = results["success_rate"]["all"]
    counts = ", ".join(plural(rates[key], word) for key, word in (
        ("successes", "success"), ("partials", "partial"), ("failures", "failure")))
    print(f"analysed {plural(rates['trials'], 'trial')} ({counts}) from {kind} input in "
          f"{time.perf_counter() - start:.1f} s; report: {args.out}/report.md")
    if used:
        print(used)
    return 0



def _adaptive_section(directory: Path, out: Path, results: dict, figures: bool) -> None:
    """An adaptive campaign's report section (successes against trials, feasibility map)."""
    from pegimp_ros.adaptive.report import add_adaptive_report

    try:
        add_adaptive_report(_campaign_directory(directory), out, results, draw_figures=figures)
    except OSError as error:
        raise CommandError(f"cannot write into {out}: {error.strerror or error}") from error


def _campaign_directory(path: Path) -> Path:
    return path if path.is_dir() else path.parent


def _check_campaign(path: Path) -> tuple[str, str]:
    """Cross-check a campaign's results.csv (the data analysed) with all of its bags.

    Returns a line for stdout saying what was used and how the bags compare, and the same for
    the report. A difference is also a warning on stderr: the ledger is what is analysed.
    """
    from pegimp_ros.campaign.bag_check import check_campaign_bags
    from pegimp_ros.records import RecordsError, campaign_bags, count_rows

    directory = _campaign_directory(path)
    csv_path = directory / RESULTS_FILE
    ledger = count_rows(csv_path)
    used = f"data: {csv_path} ({plural(ledger, 'trial')}, the campaign's ledger)"
    try:
        bags, in_bags, problems = check_campaign_bags(directory)
    except RecordsError as error:
        # results.csv without the campaign's columns (written by hand): nothing to compare.
        bags, in_bags, problems = campaign_bags(directory), 0, [str(error)]
    if not bags:
        return f"{used}; no bag in {directory} to check it against", f"{used}; no bag recorded"
    names = ", ".join(b.name for b in bags)
    if problems:
        print(f"pegimp analyze: warning: the bags ({names}: {plural(in_bags, 'trial')}) do not "
              f"match {RESULTS_FILE} ({plural(ledger, 'trial')}): {'; '.join(problems)}; the "
              f"analysis uses {RESULTS_FILE}", file=sys.stderr)
        return (f"{used}; the bags ({names}) do NOT match it",
                f"{used}; the bags ({names}, {in_bags} trials) do NOT match it: "
                f"{'; '.join(problems)}")
    return (f"{used}; checked against {plural(len(bags), 'bag')} ({names}): "
            f"{plural(in_bags, 'trial')}, every result in them",
            f"{used}; the bags {names} hold the same results ({in_bags} trials)")


def _note_other_bags(path: Path) -> None:
    """Warn when a bag is only one of its campaign's bags (after --resume or a restart)."""
    from pegimp_ros.records import campaign_bags

    bag_dir = path if path.is_dir() else path.parent
    directory = bag_dir.parent
    if not (directory / RESULTS_FILE).is_file():
        return
    bags = campaign_bags(directory)
    if len(bags) > 1 and bag_dir.resolve() in [b.resolve() for b in bags]:
        print(f"pegimp analyze: warning: {bag_dir} is one of {len(bags)} bags of the campaign "
              f"{directory} ({', '.join(b.name for b in bags)}); for all its trials analyse "
              f"the campaign directory: pegimp analyze {directory} --out DIR", file=sys.stderr)
