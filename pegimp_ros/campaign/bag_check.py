"""A campaign's bags checked against its ledger (``results.csv``).

A campaign directory holds ``bag/`` and, after ``--resume`` or a recorder restart, ``bag_1/``,
``bag_2/`` ...: the bags together hold every recorded trial; ``results.csv`` is the ledger.
Both are read through :mod:`pegimp_ros.records`.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from pathlib import Path

from pegimp_ros.core.outcome import FINAL_OUTCOMES, Outcome
from pegimp_ros.records import (
    CAMPAIGN_FILE,
    RESULTS_FILE,
    RecordsError,
    ResultRow,
    campaign_bags,
    has_data,
    next_bag_dir,
    read_bag_records,
    read_results,
)

#: Names kept here for ``cli/campaign.py``, which takes them from this module.
__all__ = ["BagDifferences", "bag_results", "bag_vs_results", "campaign_bags", "campaign_id_of",
           "check_campaign_bags", "compare_bag", "has_data", "next_bag_dir"]
_FINAL_NAMES = frozenset(o.name for o in FINAL_OUTCOMES)


def _outcome_name(code: int) -> str:
    try:
        return Outcome(code).name
    except ValueError:
        return "?"


def bag_results(bag_dirs: list[Path], campaign_id: str) -> dict[int, set[str]]:
    """Outcome names per trial id of every TrialResult of ``campaign_id`` in the bags.

    :raises RecordsError: a bag cannot be read.
    """
    in_bag: dict[int, set[str]] = collections.defaultdict(set)
    for bag_dir in bag_dirs:
        if not has_data(bag_dir):
            continue
        for record in read_bag_records(bag_dir):
            if record.campaign_id == campaign_id:
                in_bag[record.trial_id].add(_outcome_name(record.outcome))
    return in_bag


@dataclass(frozen=True)
class BagDifferences:
    """Where the bags and ``results.csv`` disagree, by kind."""

    #: Trials with a row in results.csv whose outcome is not in the bags: always an error.
    missing: tuple[int, ...] = ()
    #: Trials with an outcome in the bags but no row in results.csv. After a stop (Ctrl-C)
    #: these are the results that were in flight (not yet confirmed in the ledger): they run
    #: again on ``--resume``. In a run that was not stopped, an error.
    unrecorded: tuple[int, ...] = ()

    def problems(self, in_flight_expected: bool = False) -> list[str]:
        """The errors as text; ``in_flight_expected`` (the run was stopped) leaves out
        :attr:`unrecorded`."""
        problems = []
        if self.missing:
            problems.append(f"{len(self.missing)} recorded trials have no such result in the "
                            f"bag (first: {list(self.missing[:5])})")
        if self.unrecorded and not in_flight_expected:
            problems.append(f"{len(self.unrecorded)} trials with an outcome in the bag are not "
                            f"in {RESULTS_FILE} (first: {list(self.unrecorded[:5])})")
        return problems


def bag_vs_results(bag_dirs: list[Path], directory: Path, before: set[int],
                   campaign_id: str) -> list[str]:
    """Differences between the outcomes in ``bag_dirs`` and the results.csv rows not in ``before``.

    With ``before`` empty and every bag of the campaign, this checks the whole campaign.
    """
    return compare_bag(bag_dirs, directory, before, campaign_id).problems()


def compare_bag(bag_dirs: list[Path], directory: Path, before: set[int],
                campaign_id: str) -> BagDifferences:
    """:func:`bag_vs_results` by kind of difference.

    :raises RecordsError: a bag cannot be read.
    """
    rows = read_results(directory / RESULTS_FILE)
    return _differences(rows, bag_results(bag_dirs, campaign_id), before)


def _differences(ledger: dict[int, ResultRow], in_bag: dict[int, set[str]],
                 before: set[int]) -> BagDifferences:
    rows = {k: v for k, v in ledger.items() if k not in before}
    missing = sorted(t for t, row in rows.items() if row.outcome not in in_bag.get(t, set()))
    unrecorded = sorted(t for t, names in in_bag.items()
                        if names & _FINAL_NAMES and t not in rows and t not in before)
    return BagDifferences(tuple(missing), tuple(unrecorded))


def campaign_id_of(directory: Path) -> str:
    """The campaign id stored in ``directory``'s campaign.yaml (else the directory's name)."""
    from pegimp_ros.campaign.store import _read_campaign_file

    path = directory / CAMPAIGN_FILE
    if not path.is_file():
        return directory.resolve().name
    return str(_read_campaign_file(path)["config"].get("campaign_id", directory.resolve().name))


def check_campaign_bags(directory: Path) -> tuple[list[Path], int, list[str]]:
    """Every bag of the campaign in ``directory`` against its whole results.csv.

    Returns the bags read, the number of trials with a result in them, and the differences
    (empty when bags and ledger agree). A bag that cannot be read is a difference, naming
    the command that repairs it.

    :raises RecordsError: results.csv is not in the ledger's schema (written by hand).
    """
    bags = [b for b in campaign_bags(directory) if has_data(b)]
    if not bags:
        return [], 0, []
    campaign_id = campaign_id_of(directory)
    ledger = read_results(directory / RESULTS_FILE)
    try:
        in_bag = bag_results(bags, campaign_id)
    except RecordsError as error:
        return bags, 0, [f"cannot read the bags ({error}); repair a bag with "
                         f"`pegimp bag recover BAG_DIR`"]
    return bags, len(in_bag), _differences(ledger, in_bag, set()).problems()
