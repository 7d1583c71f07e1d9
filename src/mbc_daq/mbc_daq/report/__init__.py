"""Reports a researcher reads: the paper's tables, figures and one self-contained report.html.

``render_report(sweep_dir, summary, histories=...)`` writes a sweep's report from its
summary.json data; ``render_report_from_bags(sweep_dir)`` recomputes it from the sweep's bags
alone (``ros2 run mbc_daq analyze <sweep-dir> --report``). docs/REPORTS.md describes every
table and figure. Importing this package does not import rclpy: only reading bags does.
"""

from __future__ import annotations

from mbc_daq.report.data import (
    ReportArm,
    ReportData,
    ReportDataError,
    ReportTrial,
    report_data_from_bags,
    report_data_from_summary,
)
from mbc_daq.report.histories import HistoryError, HistorySource, TrialHistory, history_from_bag
from mbc_daq.report.render import (
    REPORT_HTML,
    ReportError,
    ReportFiles,
    render_report,
    render_report_from_analysis,
    render_report_from_bags,
    summary_paths,
)

__all__ = [
    "REPORT_HTML",
    "HistoryError",
    "HistorySource",
    "ReportArm",
    "ReportData",
    "ReportDataError",
    "ReportError",
    "ReportFiles",
    "ReportTrial",
    "TrialHistory",
    "history_from_bag",
    "render_report",
    "render_report_from_analysis",
    "render_report_from_bags",
    "report_data_from_bags",
    "report_data_from_summary",
    "summary_paths",
]
