"""The CSV cells of estimates.csv, formatted in one loop per row (issue 15), are
those of ``_fmt(Channel.to_edge(value))`` for every channel of the pipeline."""

from __future__ import annotations

import math

from companion.outputs import _edge_cell, _edge_cells, _fmt
from companion.pipeline import build_core

VALUES = (None, math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-12, -1e-12, 0.5, -0.5,
          math.pi, -math.pi, 2 * math.pi, 3 * math.pi, -7.25, 1234.5678, 99_999.5,
          1e5, -2.5e6, 6.02e23, 1, True)


def test_cells_match_to_edge_then_fmt_for_every_channel_and_value():
    channels = list(build_core().registry)
    units = {c.unit for c in channels}
    assert {"rad", "rad_2pi", "m_s", "1"} <= units  # the wrapping cases are covered
    for channel in channels:
        cell = [_edge_cell(channel)]
        for value in VALUES:
            expected = _fmt(channel.to_edge(value))
            assert _edge_cells({channel.name: value}.get, cell) == [expected], (channel.name, value)


def test_a_missing_channel_is_an_empty_cell():
    channel = next(iter(build_core().registry))
    assert _edge_cells({}.get, [_edge_cell(channel)]) == [""]
