"""Experimental designs: which parameter sets a campaign runs, seeded and reproducible.

- ``paper``: the authors' 3^8 stratified random design. Every combination of the eight
  parameters' small/medium/large categories, one value drawn uniformly from the category's grid
  (integer stiffness, 0.1-step damping), in the authors' loop order (k_x outermost).
- ``uniform``: N sets uniform over the renderable ranges (continuous).
- ``file``: sets read from CSV/YAML with the 8 columns (and optionally ``peg``), or the
  authors' txt format.
- ``suggested``: N sets from the predictor's ``suggest_impedance`` service (see the scheduler).
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np
import yaml

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import (
    AUTHORS_COLUMNS,
    CATEGORIES,
    PARAMETER_NAMES,
    PEGS,
    category_grid,
    renderable_bounds,
)
from pegimp_ros.core.paper_data import PaperDataError, peg_from_filename, read_paper_file

DESIGNS: Final[tuple[str, ...]] = ("paper", "uniform", "file", "suggested", "adaptive")
PAPER_DESIGN_SIZE: Final[int] = len(CATEGORIES) ** len(PARAMETER_NAMES)


class DesignError(PegimpError, ValueError):
    """A design that cannot be built from the given configuration."""


def paper_categories() -> np.ndarray:
    """Category indices of the 3^8 design rows, shape (6561, 8), in the authors' loop order."""
    return np.array(list(itertools.product(range(len(CATEGORIES)), repeat=len(PARAMETER_NAMES))),
                    dtype=np.int64)


def paper_design(seed: int | Sequence[int]) -> np.ndarray:
    """The authors' stratified random design: shape (6561, 8), canonical column order.

    Row i's category indices are the i-th element of the Cartesian product of eight
    ``range(3)`` with k_x outermost; each value is drawn uniformly from its category's grid.
    """
    rng = np.random.default_rng(seed)
    categories = paper_categories()
    design = np.empty(categories.shape, dtype=np.float64)
    for column, name in enumerate(PARAMETER_NAMES):
        grids = [category_grid(name, c) for c in range(len(CATEGORIES))]
        for category, grid in enumerate(grids):
            rows = categories[:, column] == category
            design[rows, column] = rng.choice(grid, size=int(rows.sum()))
    return design


def uniform_design(count: int, seed: int | Sequence[int]) -> np.ndarray:
    """``count`` sets uniform over the renderable ranges, shape (count, 8)."""
    if count <= 0:
        raise DesignError(f"count must be positive for the uniform design, got {count}")
    low, high = renderable_bounds()
    return np.random.default_rng(seed).uniform(low, high, size=(count, len(PARAMETER_NAMES)))


def read_design_file(path: str | os.PathLike[str]) -> tuple[np.ndarray, list[str] | None]:
    """Read parameter sets from CSV, YAML or the authors' txt format.

    Returns the sets (n, 8) and the per-row pegs when the file names them (else None). Columns
    may use canonical names (k_x ... zeta_r) or the authors' (k_x ... k_A ... damp_t).

    :raises DesignError: unreadable file, missing columns, or non-numeric values.
    """
    path = Path(path)
    if not path.is_file():
        raise DesignError(f"design file {path} not found")
    suffix = path.suffix.lower()
    try:
        if suffix == ".txt":
            # The peg label only matters when the file name names one (parameters_hex.txt).
            named = _peg_in_name(path)
            trials = read_paper_file(path, None if named else PEGS[0])
            return trials.x, (list(trials.peg) if named else None)
        if suffix in (".yaml", ".yml"):
            document = yaml.safe_load(path.read_text())
            rows = document.get("trials", document) if isinstance(document, dict) else document
            if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
                raise DesignError(f"{path}: expected a list of mappings (optionally under "
                                  "'trials:') with the 8 parameters")
        elif suffix == ".csv":
            with open(path, encoding="utf-8-sig", newline="") as handle:  # Excel writes a BOM
                rows = list(csv.DictReader(handle))
        else:
            raise DesignError(f"design file {path}: unknown format {suffix!r} "
                              "(use .csv, .yaml or the authors' .txt)")
    except (OSError, yaml.YAMLError, PaperDataError) as error:
        raise DesignError(f"cannot read design file {path}: {error}") from error
    if not rows:
        raise DesignError(f"design file {path} holds no parameter sets")
    x = np.empty((len(rows), len(PARAMETER_NAMES)))
    for index, row in enumerate(rows):
        for column, (name, authors) in enumerate(zip(PARAMETER_NAMES, AUTHORS_COLUMNS)):
            value = row.get(name, row.get(authors))
            if value is None or value == "":
                raise DesignError(f"{path}: row {index + 1} has no {name}")
            try:
                x[index, column] = float(value)
            except (TypeError, ValueError) as error:
                raise DesignError(f"{path}: row {index + 1}: {name} = {value!r} is not a number") \
                    from error
    pegs = [str(row["peg"]) for row in rows] if all("peg" in row for row in rows) else None
    return x, pegs


def _peg_in_name(path: Path) -> bool:
    try:
        peg_from_filename(path)
        return True
    except PaperDataError:
        return False
