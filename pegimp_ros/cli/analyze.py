"""``pegimp analyze INPUT --out DIR``: the paper's analyses, figures and a report."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pegimp_ros.cli.main import CommandError, plural


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _at_least_two(text: str) -> int:
    value = int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be at least 2, got {text}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "analyze", help="success rates, histogram fits, PCA, k-means, MANOVA and a report",
        description="Analyse trials from a folder of the authors' parameters_<peg>.txt files, "
                    "a campaign directory with results.csv, or a rosbag2 bag (directory or "
                    ".mcap) holding pegimp_msgs/msg/TrialResult messages. Writes report.md, "
                    "results.json and PNG figures into --out.")
    parser.add_argument("input", help="txt folder or file, campaign directory, bag or .mcap")
    parser.add_argument("--out", required=True,
                        help="output directory, created if missing (required)")
    parser.add_argument("--bins", type=_at_least_two, default=10,
                        help="equal-width bins per parameter histogram (default 10)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed for k-means, random subsets and sampling (default 0)")
    parser.add_argument("--repetitions", type=_at_least_two, default=1000,
                        help="random subsets in the PCA subset test (default 1000)")
    parser.add_argument("--model", default=None,
                        help="feasibility model directory or authors' .pth for the "
                             "predicted-success section; turns the section on (default: off)")
    parser.add_argument("--predicted-samples", type=_non_negative, default=0,
                        help="predicted successes wanted per peg; > 0 turns the section on "
                             "with the shipped model unless --model is given (default 0: off; "
                             "1000 when only --model is given)")
    parser.add_argument("--predicted-max-draws", type=_positive, default=500_000,
                        help="most uniform draws per peg in the predicted section "
                             "(default 500000)")
    parser.add_argument("--no-figures", action="store_true",
                        help="numbers and report only, no PNG figures (faster; default: "
                             "draw them)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no step lines on stderr (default: one line per step)")
    parser.set_defaults(handler=_analyze)


def _analyze(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from pegimp_ros.analysis.report import AnalysisOptions, run_analysis
    from pegimp_ros.analysis.table import AnalysisInputError, load_input

    start = time.perf_counter()
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out} is a file; give a directory (created if missing)")
    try:
        options = AnalysisOptions(bins=args.bins, seed=args.seed, repetitions=args.repetitions,
                                  model=args.model, predicted_samples=args.predicted_samples,
                                  predicted_max_draws=args.predicted_max_draws,
                                  progress=not args.no_progress,
                                  draw_figures=not args.no_figures)
        kind, table = load_input(args.input)
    except (AnalysisInputError, ValueError) as error:
        raise CommandError(str(error)) from None
    try:
        results = run_analysis(table, args.out, options, source=f"`{args.input}` ({kind})")
    except OSError as error:
        raise CommandError(f"cannot write into {args.out}: {error.strerror or error}") from None
    predicted = results["predicted"]
    if options.predicted_target and not predicted.get("enabled"):
        print(f"pegimp analyze: warning: predicted-success section not computed: "
              f"{predicted.get('reason')}", file=sys.stderr)
    rates = results["success_rate"]["all"]
    counts = ", ".join(plural(rates[key], word) for key, word in (
        ("successes", "success"), ("partials", "partial"), ("failures", "failure")))
    print(f"analysed {plural(rates['trials'], 'trial')} ({counts}) from {kind} input in "
          f"{time.perf_counter() - start:.1f} s; report: {args.out}/report.md")
    return 0

