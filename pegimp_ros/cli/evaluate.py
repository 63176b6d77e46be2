"""``pegimp evaluate``: cross-validated comparison, or scoring a given model on given data."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pegimp_ros.cli._arguments import add_data_option, flag, given_options, track_given
from pegimp_ros.cli.main import CommandError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate", help="compare the paper's recipe, boosting and ours by cross-validation",
        description="Peg- and label-stratified k-fold cross-validation of the paper's recipe, "
                    "HistGradientBoosting with the peg as input, and the pegimp ensemble, on the "
                    "same folds; or, with --model, score one model on the given data.")
    add_data_option(parser)
    parser.add_argument("--folds", type=int, default=5,
                        help="cross-validation folds, at least 2 (default 5)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the fold split and of the training runs (default 0)")
    parser.add_argument("--paper-epochs", type=int, default=8192,
                        help="epochs of the paper recipe in each fold (default 8192, as published)")
    parser.add_argument("--methods", default="paper,boosting,pegimp",
                        help="comma-separated subset of paper,boosting,pegimp (default: all)")
    parser.add_argument("--model", default=None,
                        help="score this model directory (or authors' .pth) instead of running "
                             "CV; refused when the model's card shows it was trained on --data "
                             "(default: none, run CV)")
    parser.add_argument("--allow-training-data", action="store_true",
                        help="with --model (needs it): score it even on data it was trained on "
                             "(training scores, not held-out ones; marked so in the report)")
    parser.add_argument("--out", default=None,
                        help="write the report as JSON here (default: print the table only)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no per-fold lines and progress bars on stderr")
    track_given(parser)
    parser.set_defaults(handler=_evaluate)


#: Options of the cross-validation, which ``--model`` replaces.
_CV_OPTIONS = ("folds", "seed", "paper_epochs", "methods")


def _check_options(args: argparse.Namespace) -> None:
    """Refuse options the chosen mode would ignore, before any data is read.

    :raises CommandError: naming the option.
    """
    if args.model is None and args.allow_training_data:
        raise CommandError("--allow-training-data is an option of --model; add --model MODEL")
    if args.model is not None:
        given = [name for name in _CV_OPTIONS if name in given_options(args)]
        if given:
            raise CommandError(f"{flag(given[0])} is an option of the cross-validation, which "
                               "--model replaces; drop one of them")


def _evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from pegimp_ros.core.paper_data import PaperDataError
    from pegimp_ros.learning.artifact import ModelError
    from pegimp_ros.learning.datasets import load_trials
    from pegimp_ros.learning.evaluation import METHODS, cross_validate, format_table, report_metrics

    _check_options(args)
    try:
        trials = load_trials(args.data)
    except (PaperDataError, ValueError) as error:
        raise CommandError(str(error)) from error
    if args.model is not None:
        from pegimp_ros.learning.service import FeasibilityModel

        try:
            model = FeasibilityModel.load(args.model)
        except (ModelError, OSError) as error:
            raise CommandError(str(error)) from error
        held_out = _check_held_out(model.card, args.data, args.allow_training_data)
        probability = np.empty(len(trials))
        for peg in np.unique(trials.peg):
            rows = trials.peg == peg
            try:
                probability[rows] = model.predict(str(peg), trials.x[rows])
            except ValueError as error:
                raise CommandError(f"peg {peg}: {error}") from error
        report = {"model": model.model_id, "rows": len(trials), "held_out": held_out,
                  "methods": {model.model_id: {"out_of_fold": report_metrics(trials, probability)}}}
    else:
        methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
        unknown = [m for m in methods if m not in METHODS]
        if unknown or not methods:
            what = f"unknown method {', '.join(unknown)}" if unknown else "no method given"
            raise CommandError(f"{what}; choose from {', '.join(METHODS)}")
        if args.folds < 2:
            raise CommandError(f"--folds must be at least 2, got {args.folds}")
        if args.paper_epochs < 1:
            raise CommandError(f"--paper-epochs must be positive, got {args.paper_epochs}")
        try:
            report = cross_validate(trials, folds=args.folds, seed=args.seed,
                                    paper_epochs=args.paper_epochs, methods=methods,
                                    progress=not args.no_progress)
        except ValueError as error:
            raise CommandError(str(error)) from error
    print(format_table(report))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    return 0


def _check_held_out(card: dict, data: str | None, allow: bool) -> bool | None:
    """Tell from the card's data hashes whether ``data`` was held out from training.

    :returns: True (no file in common), False (trained on it; only with ``allow``) or None
        (the card does not list its training files).
    :raises CommandError: trained on ``data`` and not ``allow``.
    """
    from pegimp_ros.learning.datasets import sha256_of
    from pegimp_ros.records import data_files

    training = card.get("training_data")
    known = {f.get("sha256"): f.get("name") for f in training.get("files", [])
             if isinstance(f, dict)} if isinstance(training, dict) else {}
    if not known:
        said = f"; it says: {training}" if isinstance(training, str) else ""
        print(f"pegimp evaluate: warning: cannot tell whether the model was trained on this "
              f"data, its card records no data hashes{said}", file=sys.stderr)
        return None
    try:
        files = data_files(data)
    except (OSError, ValueError) as error:
        raise CommandError(str(error)) from error
    shared = [path.name for path in files if sha256_of(path) in known]
    if not shared:
        return True
    what = f"the model was trained on {', '.join(shared)} (same content as its card records)"
    if not allow:
        raise CommandError(f"{what}: its scores there are training scores; give held-out data, "
                           "or --allow-training-data to score it anyway")
    print(f"pegimp evaluate: warning: {what}; these are training scores, not held-out ones",
          file=sys.stderr)
    return False
