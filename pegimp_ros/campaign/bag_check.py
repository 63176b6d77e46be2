"""A campaign's bags checked against its ledger (``results.csv``).

A campaign directory holds ``bag/`` and, after ``--resume`` or a recorder restart, ``bag_1/``,
``bag_2/`` ...: the bags together hold every recorded trial; ``results.csv`` is the ledger.
"""

from __future__ import annotations

import collections
import re
from pathlib import Path

_BAG_NAME = re.compile(r"bag(?:_([0-9]+))?")
_OUTCOME_NAMES = {1: "SUCCESS", 2: "PARTIAL", 3: "FAILURE", 4: "ABORTED", 5: "REJECTED"}
_FINAL = frozenset({"SUCCESS", "PARTIAL", "FAILURE"})


def next_bag_dir(directory: Path) -> Path:
    """``bag`` for the first run, ``bag_1``, ``bag_2`` ... for resumed runs (never overwrite)."""
    candidate = directory / "bag"
    index = 0
    while candidate.exists():
        index += 1
        candidate = directory / f"bag_{index}"
    return candidate


def campaign_bags(directory: Path) -> list[Path]:
    """The bag directories of a campaign directory, in recording order (bag, bag_1, ...)."""
    found = []
    for entry in directory.iterdir() if directory.is_dir() else ():
        match = _BAG_NAME.fullmatch(entry.name)
        if match and entry.is_dir():
            found.append((int(match.group(1)) if match.group(1) else -1, entry))
    return [path for _, path in sorted(found)]


def has_data(bag_dir: Path) -> bool:
    """True when the bag directory holds a storage file with any bytes in it.

    A recorder killed before its first flush leaves an empty file: nothing to read or recover.
    """
    return any(f.stat().st_size > 0 for f in bag_dir.glob("*.mcap"))


def bag_results(bag_dirs: list[Path], campaign_id: str) -> dict[int, set[str]]:
    """Outcome names per trial id of every TrialResult of ``campaign_id`` in the bags."""
    from rclpy.serialization import deserialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag.reader import BagReader

    in_bag: dict[int, set[str]] = collections.defaultdict(set)
    for bag_dir in bag_dirs:
        if not has_data(bag_dir):
            continue
        with BagReader(bag_dir) as reader:
            topics = [t for t in reader.topics if t.endswith("/pegimp/trial_result")]
            for message in reader.messages(topics):
                result = deserialize_message(message.data, TrialResult)
                if result.campaign_id == campaign_id:
                    in_bag[result.trial_id].add(_OUTCOME_NAMES.get(result.outcome, "?"))
    return in_bag


def bag_vs_results(bag_dirs: list[Path], directory: Path, before: set[int],
                   campaign_id: str) -> list[str]:
    """Differences between the outcomes in ``bag_dirs`` and the results.csv rows not in ``before``.

    With ``before`` empty and every bag of the campaign, this checks the whole campaign.
    """
    from pegimp_ros.campaign.store import RESULTS_FILE, read_results

    rows = {k: v for k, v in read_results(directory / RESULTS_FILE).items() if k not in before}
    in_bag = bag_results(bag_dirs, campaign_id)
    problems = []
    missing = sorted(t for t, row in rows.items() if row.outcome not in in_bag.get(t, set()))
    if missing:
        problems.append(f"{len(missing)} recorded trials have no such result in the bag "
                        f"(first: {missing[:5]})")
    unrecorded = sorted(t for t, names in in_bag.items()
                        if names & _FINAL and t not in rows and t not in before)
    if unrecorded:
        problems.append(f"{len(unrecorded)} trials with an outcome in the bag are not in "
                        f"results.csv (first: {unrecorded[:5]})")
    return problems


def campaign_id_of(directory: Path) -> str:
    """The campaign id stored in ``directory``'s campaign.yaml (else the directory's name)."""
    from pegimp_ros.campaign.store import CAMPAIGN_FILE, _read_campaign_file

    path = directory / CAMPAIGN_FILE
    if not path.is_file():
        return directory.resolve().name
    return str(_read_campaign_file(path)["config"].get("campaign_id", directory.resolve().name))


def check_campaign_bags(directory: Path) -> tuple[list[Path], int, list[str]]:
    """Every bag of the campaign in ``directory`` against its whole results.csv.

    Returns the bags read, the number of trials with a result in them, and the differences
    (empty when bags and ledger agree). A bag that cannot be read is a difference, naming
    the command that repairs it.
    """
    from pegimp_ros.bag.errors import BagError

    bags = [b for b in campaign_bags(directory) if has_data(b)]
    if not bags:
        return [], 0, []
    campaign_id = campaign_id_of(directory)
    try:
        trials = len(bag_results(bags, campaign_id))
        problems = bag_vs_results(bags, directory, set(), campaign_id)
    except BagError as error:
        return bags, 0, [f"cannot read the bags ({error}); repair a bag with "
                         f"`pegimp bag recover BAG_DIR`"]
    return bags, trials, problems
