"""What ran: the runs of a campaign as ``campaign.yaml`` lists them (its ``runs`` entry).

``pegimp campaign`` appends one entry per run (the first and every ``--resume``;
:mod:`pegimp_ros.campaign.provenance` writes them). A ``campaign.yaml`` written before runs were
recorded has none: its runs are an empty list, never an error.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import yaml

from pegimp_ros.records.campaign_dir import CAMPAIGN_FILE

#: The key of campaign.yaml that lists the runs.
RUNS_KEY: Final = "runs"
#: The end of a run whose command was killed (it had no chance to write one).
ENDED_WITHOUT_RECORD: Final = "ended without a record (killed?)"


def read_campaign_document(directory: Path) -> dict[str, Any]:
    """``directory``'s campaign.yaml as a mapping ({} when there is none or it does not read)."""
    path = Path(directory) / CAMPAIGN_FILE
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return {}
    return document if isinstance(document, dict) else {}


def runs_of(document: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The run entries of a campaign.yaml document, oldest first ([] for an older file)."""
    runs = document.get(RUNS_KEY)
    if not isinstance(runs, list):
        return []
    return [dict(run) for run in runs if isinstance(run, dict)]


def read_runs(directory: Path) -> list[dict[str, Any]]:
    """The runs of the campaign in ``directory``, oldest first ([] when none are recorded)."""
    return runs_of(read_campaign_document(directory))
