"""Training data: any trial records (:mod:`pegimp_ros.records`) as training rows.

The records layer reads the authors' txt files, a bag of ``pegimp_msgs/msg/TrialResult`` or a
campaign directory by its one rule; here they become a
:class:`~pegimp_ros.core.paper_data.PaperTrials`: parameters ``x`` (n, 8) in canonical order, a
peg name, a ``success`` flag and a ``partial`` flag (success or partial success) per row.
ABORTED and REJECTED trials carry no outcome and are not in it.
"""

from __future__ import annotations

import hashlib
import os

from pegimp_ros.core.paper_data import PaperTrials
from pegimp_ros.records import read_table


def load_trials(path: str | os.PathLike[str] | None = None, peg: str | None = None,
                exclude_incomplete: bool = False) -> PaperTrials:
    """Load training data from a bag, a campaign directory, an authors' file or directory.

    ``None`` means the default data directory (``PEGIMP_DATA_DIR`` or the shared folder).
    ``peg`` names the peg of a single authors' file whose name does not tell it.
    ``exclude_incomplete`` leaves out trials with incomplete wrench data (their number is in
    the result's ``excluded_incomplete``; the authors' files have no wrench data to lose).

    :raises pegimp_ros.records.RecordsError: if nothing usable is found.
    """
    return read_table(path, peg=peg, exclude_incomplete=exclude_incomplete).to_paper_trials()


def sha256_of(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
