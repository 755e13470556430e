"""Injected faults as the report draws them: (label, start, end) in autopilot time.

``summary.json["injections"]`` is written by the replay; each entry is either a dict
(``sensor``, ``mode``, ``value``, ``start_s``, ``end_s`` — seconds from the start of
the log — and optionally ``start_time_boot_s``/``end_time_boot_s``) or the
``--inject`` spec string ``SENSOR:MODE[=VALUE]@START[:END]``. Anything else is
skipped and counted.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import List, Optional, Tuple

_SPEC = re.compile(r"^\s*(?P<sensor>\w+):(?P<mode>\w+)(?:=(?P<value>[^@]+))?"
                   r"@(?P<start>[-+0-9.eE]+)(?::(?P<end>[-+0-9.eE]+))?\s*$")


@dataclass(frozen=True)
class DrawnInjection:
    """An injection window as the report's plots shade it."""

    label: str
    start_s: float  # autopilot time (time_boot_s)
    end_s: Optional[float]  # None = until the end of the log


def _num(value) -> Optional[float]:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def _label(sensor, mode, value) -> str:
    text = f"{sensor}:{mode}"
    return f"{text}={value}" if value not in (None, "") else text


def parse_injections(summary: dict, log_start_boot_s: float) -> Tuple[List[DrawnInjection], int]:
    """Returns the drawable injections and how many entries could not be read.

    ``log_start_boot_s`` converts "seconds from the start of the log" into autopilot
    time; it is the first row's ``time_boot_s`` unless the summary records its own
    ``log_start_time_boot_s``.
    """
    entries = summary.get("injections") or []
    if not isinstance(entries, list):
        return [], 1
    start0 = _num(summary.get("log_start_time_boot_s"))
    offset = start0 if start0 is not None else log_start_boot_s
    out: List[DrawnInjection] = []
    skipped = 0
    for entry in entries:
        if isinstance(entry, str):
            match = _SPEC.match(entry)
            if not match:
                skipped += 1
                continue
            start = _num(match["start"])
            end = _num(match["end"])
            out.append(DrawnInjection(entry.strip(), offset + start,
                                      None if end is None else offset + end))
            continue
        if not isinstance(entry, dict):
            skipped += 1
            continue
        label = entry.get("spec") or _label(entry.get("sensor", "?"), entry.get("mode", "?"),
                                            entry.get("value"))
        start = _num(entry.get("start_time_boot_s"))
        end = _num(entry.get("end_time_boot_s"))
        if start is None:
            rel = _num(entry.get("start_s", entry.get("start")))
            if rel is None:
                skipped += 1
                continue
            start = offset + rel
            rel_end = _num(entry.get("end_s", entry.get("end")))
            end = None if rel_end is None else offset + rel_end
        out.append(DrawnInjection(str(label), start, end))
    return out, skipped
