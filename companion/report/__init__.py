"""Replay reports: ``render_report(out_dir)`` turns a ``companion replay`` output
folder into one self-contained ``report.html`` plus the same figures as PNG files."""

from .render import REPORT_NAME, render_report

__all__ = ["render_report", "REPORT_NAME"]
