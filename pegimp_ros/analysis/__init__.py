"""Offline analyses of recorded or published trials (the paper's tables and figures).

ROS-free: the trials come as a :class:`~pegimp_ros.records.TrialTable` from
:func:`pegimp_ros.records.read_table` (the authors' txt files, a campaign's ``results.csv``
or a rosbag2 bag). Entry point: :func:`run_analysis`.
"""

from pegimp_ros.analysis.report import AnalysisOptions, run_analysis

__all__ = ["AnalysisOptions", "run_analysis"]
