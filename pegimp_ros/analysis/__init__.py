"""Offline analyses of recorded or published trials (the paper's tables and figures).

ROS-free: trials come from the authors' txt files, a campaign's ``results.csv`` or a rosbag2
bag (read with :mod:`rosbags`, never rclpy). Entry point: :func:`run_analysis`.
"""

from pegimp_ros.analysis.report import AnalysisOptions, run_analysis
from pegimp_ros.analysis.table import (
    AnalysisInputError,
    TrialTable,
    load_input,
    read_bag,
    read_campaign_csv,
    read_txt_input,
)

__all__ = [
    "AnalysisInputError", "AnalysisOptions", "TrialTable", "load_input", "read_bag",
    "read_campaign_csv", "read_txt_input", "run_analysis",
]
