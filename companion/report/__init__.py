"""Replay reports: ``render_report(out_dir)`` turns a ``companion replay`` output
folder into one self-contained ``report.html`` plus the same figures as PNG files.

The names are loaded on first use (PEP 562), so that importing the ``companion``
CLI, or the live service, does not pay for matplotlib.
"""

import importlib

_LAZY = {"render_report": ".render", "REPORT_NAME": ".render"}

__all__ = ["render_report", "REPORT_NAME"]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
