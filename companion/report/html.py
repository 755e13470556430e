"""HTML building blocks shared by the per-log report and the batch index: one
self-contained page (inline CSS, images as data URIs, a few lines of inline JS to
sort tables), nothing fetched from anywhere."""

from __future__ import annotations

import base64
import html
import math
from typing import Iterable, Optional, Sequence

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px auto;max-width:1400px;
padding:0 16px;color:#1b1b1b;background:#fff}
h1{font-size:1.5em;margin-bottom:4px}h2{font-size:1.2em;margin-top:32px;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:8px 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}
td.num{text-align:right;font-variant-numeric:tabular-nums}
th{background:#f0f3f7}table.sortable th{cursor:pointer;user-select:none}
table.sortable th:after{content:' \\2195';color:#999}
tr.missing td{color:#888}tr.failed td{background:#fde7e7}tr.degraded td{background:#fff6da}
figure{margin:12px 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:0.85em;color:#444}.note{font-size:0.85em;color:#555}
.problems{color:#a00}.wide{overflow-x:auto}td.err{min-width:12em;max-width:24em;font-size:0.85em;color:#700}code{background:#f4f4f4;padding:0 3px}
"""

SORT_JS = """
document.querySelectorAll('table.sortable').forEach(function(table){
  table.querySelectorAll('th').forEach(function(th, col){
    th.addEventListener('click', function(){
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var asc = th.getAttribute('data-asc') !== '1';
      table.querySelectorAll('th').forEach(function(h){h.removeAttribute('data-asc');});
      if (asc) th.setAttribute('data-asc', '1');
      function key(row){
        var cell = row.cells[col]; if (!cell) return null;
        var v = cell.getAttribute('data-value'); if (v === null) v = cell.textContent;
        if (v === '') return null;
        var n = parseFloat(v); return isNaN(n) ? v.toLowerCase() : n;
      }
      rows.sort(function(a, b){
        var x = key(a), y = key(b);
        if (x === null || y === null) return (x === null) - (y === null);  /* empty cells last */
        if (typeof x !== typeof y) { x = String(x); y = String(y); }
        return (x < y ? -1 : x > y ? 1 : 0) * (asc ? 1 : -1);
      });
      rows.forEach(function(r){ body.appendChild(r); });
    });
  });
});
"""


def esc(value) -> str:
    return html.escape(str(value), quote=True)


def num_cell(value, digits: int = 2, scale: float = 1.0, suffix: str = "") -> str:
    """A right-aligned number with the exact value in ``data-value`` (for sorting and
    for tests comparing against summary.json)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return '<td class="num" data-value="">\u2014</td>'
    shown = f"{value * scale:.{digits}f}{suffix}"
    return f'<td class="num" data-value="{esc(repr(value))}">{esc(shown)}</td>'


def text_cell(value) -> str:
    return f"<td>{esc(value)}</td>"


def table(headers: Sequence[str], rows: Iterable[str], sortable: bool = True,
          table_id: Optional[str] = None) -> str:
    cls = ' class="sortable"' if sortable else ""
    ident = f' id="{esc(table_id)}"' if table_id else ""
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    return f"<table{cls}{ident}><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def row(cells: Sequence[str], cls: str = "") -> str:
    attr = f' class="{esc(cls)}"' if cls else ""
    return f"<tr{attr}>{''.join(cells)}</tr>"


def img(png: bytes, alt: str, name: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{esc(alt)}" data-file="{esc(name)}">'


def page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width\"><title>{esc(title)}</title>"
            f"<style>{CSS}</style></head><body>{body}<script>{SORT_JS}</script></body></html>\n")
