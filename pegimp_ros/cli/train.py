"""``pegimp train``: train a feasibility model from the authors' files or our bags."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from pegimp_ros.cli._arguments import add_data_option
from pegimp_ros.cli.main import CommandError, plural
from pegimp_ros.core.outcome import TRIAL_RESULT_TYPE


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train a success-probability model",
        description="Train a model on a directory of the authors' parameters_<peg>.txt files, "
                    f"one such file, a bag with {TRIAL_RESULT_TYPE} messages or a campaign "
                    "directory.")
    add_data_option(parser)
    parser.add_argument("--pegs", default=None,
                        help="comma-separated pegs to train on, e.g. square,hexagon,cylinder "
                             "(a prior for a new peg: train on the others); default all pegs "
                             "in the data")
    parser.add_argument("--arch", choices=("paper", "pegimp"), default="pegimp",
                        help="paper: the authors' 8-64-64-1 network and recipe; pegimp: the "
                             "peg-aware calibrated ensemble (default)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the initial weights, batches and folds (default 0)")
    parser.add_argument("--epochs", type=int, default=None,
                        help="epochs (paper: exactly this many, default 8192; pegimp: at most "
                             "this many, default 200 with early stopping)")
    parser.add_argument("--name", default=None,
                        help="model name in the card (default: pegimp-<arch>)")
    parser.add_argument("--out", required=True,
                        help="model directory to write: model.safetensors and card.yaml "
                             "(required)")
    parser.add_argument("--exclude-incomplete", action="store_true",
                        help="leave out trials whose wrench data is incomplete (their outcome "
                             "stands, but samples were lost; counted in the model card); "
                             "default: kept")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar on stderr (default: a bar on a terminal, a line "
                             "every few seconds otherwise)")
    parser.set_defaults(handler=_train)


def _train(args: argparse.Namespace) -> int:
    from pegimp_ros.core.paper_data import PaperDataError
    from pegimp_ros.learning.artifact import save_model
    from pegimp_ros.learning.training import parse_pegs, train_from_source

    if args.epochs is not None and args.epochs <= 0:
        raise CommandError(f"--epochs must be positive, got {args.epochs}")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CommandError(f"--out {out} exists and is not an empty directory; models are not "
                           "overwritten, choose a new directory")
    try:
        pegs = parse_pegs(args.pegs) if args.pegs is not None else None
    except ValueError as error:
        raise CommandError(f"--pegs: {error}") from error
    command = "pegimp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else ""
    try:
        network, card = train_from_source(args.data, args.arch, seed=args.seed,
                                          epochs=args.epochs, progress=not args.no_progress,
                                          name=args.name, command=command,
                                          pegs=pegs, exclude_incomplete=args.exclude_incomplete)
    except (PaperDataError, ValueError) as error:
        raise CommandError(str(error)) from error
    directory = save_model(args.out, network, card)
    training = card["training"]
    print(f"wrote {directory} ({args.arch}, {plural(card['training_data']['rows'], 'row')}, "
          f"{plural(training['epochs_run'], 'epoch')}, {training['seconds']:.1f} s)")
    return 0
