"""``pegimp predict``: success probabilities for parameter sets in a file.

Input: the authors' tab-separated format, or a CSV with the eight parameter columns (canonical
names k_x..zeta_r or the authors' k_A, damp_t, ...) and optionally a ``peg`` column. Output: a
CSV with the input columns, ``probability`` and ``error``, one row per input row, same order;
a row outside the renderable limits gets an empty probability and the reason in ``error``.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from pegimp_ros.cli.main import CommandError, plural
from pegimp_ros.core.impedance import (
    AUTHORS_COLUMNS,
    PARAMETER_NAMES,
    ImpedanceError,
    check_value,
    validate_peg,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "predict", help="success probability for parameter sets in a file",
        description="Score each row of an authors' .txt file or a CSV (8 parameter columns, "
                    "optional peg column) and write a CSV with a probability column.")
    parser.add_argument("--model", default=None,
                        help="model directory or authors' .pth (default: the shipped model)")
    parser.add_argument("--input", required=True, help="authors' .txt or CSV file (required)")
    parser.add_argument("--peg", default=None,
                        help="peg for every row (default: the peg column, or the authors' file "
                             "name)")
    parser.add_argument("--output", required=True, help="CSV file to write (required)")
    parser.set_defaults(handler=_predict)


def read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a tab-separated (authors') or comma-separated file."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise CommandError(f"cannot read {path}: {error}") from error
    lines = text.splitlines()
    if not lines:
        raise CommandError(f"{path} is empty")
    delimiter = "\t" if "\t" in lines[0] else ","
    rows = list(csv.reader(lines, delimiter=delimiter))
    header = [name.strip() for name in rows[0]]
    while header and header[-1] == "":
        header.pop()  # the authors' header ends in a tab
    body = [row for row in rows[1:] if any(cell.strip() for cell in row)]
    return header, body


def parameter_columns(header: list[str]) -> list[int]:
    """Column index of each canonical parameter, accepting canonical or authors' names."""
    indices = []
    for name, authors in zip(PARAMETER_NAMES, AUTHORS_COLUMNS):
        if name in header:
            indices.append(header.index(name))
        elif authors in header:
            indices.append(header.index(authors))
        else:
            raise CommandError(
                f"input has no column {name!r} (or {authors!r}); columns: {', '.join(header)}")
    return indices


def _predict(args: argparse.Namespace) -> int:
    import numpy as np

    from pegimp_ros.core.paper_data import PaperDataError, peg_from_filename
    from pegimp_ros.learning.artifact import ModelError
    from pegimp_ros.learning.service import FeasibilityModel

    path = Path(args.input)
    header, rows = read_table(path)
    columns = parameter_columns(header)
    peg_column = header.index("peg") if "peg" in header else None
    try:
        model = FeasibilityModel.load(args.model)
    except (ModelError, OSError) as error:
        raise CommandError(str(error)) from error
    default_peg = args.peg
    if default_peg is None and peg_column is None:
        try:
            default_peg = peg_from_filename(path)
        except PaperDataError:
            if model.architecture != "paper":
                raise CommandError("no peg: give --peg or a 'peg' column") from None
            default_peg = model.pegs[0]  # the paper network ignores the peg
    if default_peg is not None:
        try:
            validate_peg(default_peg)
        except ImpedanceError as error:
            raise CommandError(str(error)) from error

    values = np.zeros((len(rows), 8))
    pegs: list[str] = []
    errors: list[str] = []
    for number, row in enumerate(rows):
        error = ""
        peg = default_peg if args.peg is not None or peg_column is None else (
            row[peg_column].strip() if peg_column < len(row) else "")
        try:
            validate_peg(peg or "")
            for j, (name, column) in enumerate(zip(PARAMETER_NAMES, columns)):
                cell = row[column] if column < len(row) else ""
                values[number, j] = check_value(name, cell.strip())
        except ImpedanceError as failure:
            error = str(failure)
        pegs.append(peg or "")
        errors.append(error)
    probability = np.full(len(rows), math.nan)
    ok = np.array([not e for e in errors], dtype=bool)
    for peg in sorted(set(p for p, good in zip(pegs, ok) if good)):
        selected = ok & (np.array(pegs) == peg)
        try:
            probability[selected] = model.predict(peg, values[selected])
        except ImpedanceError as failure:  # a peg this model does not know
            for index in np.nonzero(selected)[0]:
                errors[index] = str(failure)
    out_header = header + ["probability", "error"]
    try:
        with open(args.output, "w", encoding="utf-8", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(out_header)
            for row, p, error in zip(rows, probability, errors):
                cells = (row + [""] * len(header))[:len(header)]
                writer.writerow(cells + ["" if error or math.isnan(p) else f"{p:.6g}", error])
    except OSError as failure:
        raise CommandError(f"cannot write {args.output}: {failure}") from failure
    print(f"wrote {plural(len(rows), 'row')} to {args.output} (model {model.model_id}, "
          f"{int(ok.sum())} scored, {len(rows) - int(ok.sum())} rejected)")
    return 0
