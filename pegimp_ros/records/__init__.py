"""Trial records: the one reader of what trials gave, from any source, into one table.

ROS-free; above ``core`` and ``bag``, below ``robot``, ``campaign``, ``learning`` and
``analysis``. It reads a campaign directory (its ``results.csv``), a bag (directory or .mcap,
every ``pegimp_msgs/msg/TrialResult`` on any topic) and the authors' txt files into a
:class:`TrialTable` by one rule (:func:`tabulate`) for trials that ran again, ABORTED and
REJECTED results and incomplete wrench data. It also names the campaign directory's files and
holds the ``results.csv`` schema (``campaign.store`` writes it).
"""

from pegimp_ros.records.bags import pegimp_typestore, read_bag, read_bag_records
from pegimp_ros.records.campaign_dir import (
    ATTEMPTS_FILE,
    BAG_DIR,
    CAMPAIGN_FILE,
    RECORDED_OUTCOMES,
    RESULT_COLUMNS,
    RESULTS_FILE,
    TRIALS_FILE,
    ResultRow,
    campaign_bags,
    count_rows,
    has_data,
    next_bag_dir,
    read_campaign,
    read_complete_lines,
    read_results,
)
from pegimp_ros.records.errors import RecordsError
from pegimp_ros.records.sources import (
    SourceKind,
    data_files,
    read_paper,
    read_table,
    source_kind,
)
from pegimp_ros.records.table import TrialRecord, TrialTable, tabulate, wrench_incomplete

__all__ = [
    "ATTEMPTS_FILE", "BAG_DIR", "CAMPAIGN_FILE", "RECORDED_OUTCOMES", "RESULTS_FILE",
    "RESULT_COLUMNS", "TRIALS_FILE", "RecordsError", "ResultRow", "SourceKind", "TrialRecord",
    "TrialTable", "campaign_bags", "count_rows", "data_files", "has_data", "next_bag_dir",
    "pegimp_typestore", "read_bag", "read_bag_records", "read_campaign", "read_complete_lines",
    "read_paper", "read_results", "read_table", "source_kind", "tabulate", "wrench_incomplete",
]
