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
from typing import TYPE_CHECKING

from pegimp_ros.cli.main import CommandError, plural
from pegimp_ros.core.impedance import (
    AUTHORS_COLUMNS,
    PARAMETER_NAMES,
    ImpedanceError,
    check_value,
    validate_peg,
)

if TYPE_CHECKING:
    import numpy as np

    from pegimp_ros.learning.service import FeasibilityModel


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
    default_peg = _default_peg(args.peg, path, peg_column, model)
    # --peg wins over a peg column.
    values, pegs, errors = _parse_rows(rows, columns,
                                       None if args.peg is not None else peg_column, default_peg)
    valid = sum(1 for error in errors if not error)
    probability = _score(model, values, pegs, errors)
    _write_output(args.output, header, rows, probability, errors)
    print(f"wrote {plural(len(rows), 'row')} to {args.output} (model {model.model_id}, "
          f"{valid} scored, {len(rows) - valid} rejected)")
    return 0


def _default_peg(peg: str | None, path: Path, peg_column: int | None,
                 model: FeasibilityModel) -> str | None:
    """The peg of rows without their own: ``--peg``, else (without a peg column) the authors'
    file name, else the paper network's (which ignores the peg).

    :raises CommandError: no peg can be told, or the peg is unknown.
    """
    from pegimp_ros.core.paper_data import PaperDataError, peg_from_filename

    if peg is None and peg_column is None:
        try:
            peg = peg_from_filename(path)
        except PaperDataError as error:
            if model.architecture != "paper":
                raise CommandError("no peg: give --peg or a 'peg' column") from error
            peg = model.pegs[0]  # the paper network ignores the peg
    if peg is not None:
        try:
            validate_peg(peg)
        except ImpedanceError as error:
            raise CommandError(str(error)) from error
    return peg


def _parse_rows(rows: list[list[str]], columns: list[int], peg_column: int | None,
                default_peg: str | None) -> tuple[np.ndarray, list[str], list[str]]:
    """Parameter values (n, 8), peg and error of each row (``""`` for a valid row); a row's
    peg comes from ``peg_column`` when given, else it is ``default_peg``."""
    import numpy as np

    values = np.zeros((len(rows), 8))
    pegs: list[str] = []
    errors: list[str] = []
    for number, row in enumerate(rows):
        problem = ""
        if peg_column is None:
            peg = default_peg
        else:
            peg = row[peg_column].strip() if peg_column < len(row) else ""
        try:
            validate_peg(peg or "")
            for j, (name, column) in enumerate(zip(PARAMETER_NAMES, columns)):
                cell = row[column] if column < len(row) else ""
                values[number, j] = _cell_value(name, cell.strip())
        except ImpedanceError as failure:
            problem = str(failure)
        pegs.append(peg or "")
        errors.append(problem)
    return values, pegs, errors


def _cell_value(name: str, text: str) -> float:
    """A parameter cell's number, checked against the parameter's renderable range.

    :raises ImpedanceError: not a number, or outside the range.
    """
    try:
        number = float(text)
    except ValueError as error:
        raise ImpedanceError(f"{name} = {text!r} is not a number") from error
    return check_value(name, number)


def _score(model: FeasibilityModel, values: np.ndarray, pegs: list[str],
           errors: list[str]) -> np.ndarray:
    """Success probability of each valid row (NaN elsewhere); a row whose peg the model does
    not know gets that reason in ``errors``."""
    import numpy as np

    probability = np.full(len(pegs), math.nan)
    ok = np.array([not e for e in errors], dtype=bool)
    for peg in sorted(set(p for p, good in zip(pegs, ok) if good)):
        selected = ok & (np.array(pegs) == peg)
        try:
            probability[selected] = model.predict(peg, values[selected])
        except ImpedanceError as failure:  # a peg this model does not know
            for index in np.nonzero(selected)[0]:
                errors[index] = str(failure)
    return probability


def _write_output(output: str, header: list[str], rows: list[list[str]],
                  probability: np.ndarray, errors: list[str]) -> None:
    """The input columns (padded or cut to the header), ``probability`` and ``error``."""
    try:
        with open(output, "w", encoding="utf-8", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(header + ["probability", "error"])
            for row, p, error in zip(rows, probability, errors):
                cells = (row + [""] * len(header))[:len(header)]
                writer.writerow(cells + ["" if error or math.isnan(p) else f"{p:.6g}", error])
    except OSError as failure:
        raise CommandError(f"cannot write {output}: {failure}") from failure
