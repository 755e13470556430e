"""Byte-identity check for refactoring: do two checkouts produce the same outputs?

    python benchmarks/check_outputs_identical.py record DIR         # outputs of this checkout
    python benchmarks/check_outputs_identical.py compare DIR_A DIR_B
    python benchmarks/check_outputs_identical.py check BASELINE_DIR # record to a temp dir, compare

``record`` runs, with the ``companion`` of the checkout it lives in (``python -m``
through the same interpreter, from that checkout's folder, so ``PYTHONPATH`` does not
choose the code: to record a base revision, run the script of an extracted copy of
it, e.g. ``git archive BASE | tar -x -C /tmp/base && cd /tmp/base && python
benchmarks/check_outputs_identical.py record /tmp/base_out``):

* ``companion replay`` of the real 10 Hz log (``alfa_carbonZ_*.tlog``), once plain
  and once with ``ahrs:loss@60 gps:loss@90:120`` injected (health and provider
  switching paths);
* ``companion replay`` of the real PX4 ``.ulg`` (the pyulog source);
* ``companion simulate --duration 120`` of two scenarios (``ahrs_loss`` 10 Hz
  ArduPlane, ``turns_calm`` 50 Hz) with fixed seeds, then a replay of each flight
  (so the simulated ``.truth.csv`` scoring runs too).

Each case leaves ``estimates.csv``, ``events.jsonl`` and ``summary.json`` (and the
simulated ``.tlog``/``.truth.csv``) under ``DIR/<case>/``. With ``--config
FILE`` every replay runs with that configuration (e.g.
``examples/ekf-course-bias.toml``, to check a refactor under other keys too).
``compare`` checks every
file byte for byte, except ``summary.json``, which is compared as JSON with the
timing fields (``wall_time_s``, ``realtime_factor`` and any key ending in
``_wall_s``/``_per_s``) removed and the record folder's own path blanked (key
order still counts). It prints one line per file and exits 1 on any
difference.

``--rtol R`` (``compare`` and ``check``) is the tolerance-based identity of issue 15's
compiled and reassociated forms: ``estimates.csv``, ``events.jsonl`` and
``summary.json`` are then compared field by field; every text field (sources, health
states, event kinds), every integer (flags, masks, counts), every non-finite value and
the row/event count must still be identical. A decimal number in the CSV may differ from
the baseline's by ``R·|baseline|`` or by one unit of the last digit printed (a 1e-16
difference can flip a rounded digit); a float in the JSON files by ``R·|baseline|``
only, with the same type (an event one epoch later is a difference). The line per file gives
the number of numeric fields that differed and the largest difference. A decision
flipped by such a difference (a gate, a switch) shows as a text or count difference
and fails the check. Simulated ``.tlog``/``.truth.csv`` files stay byte for byte.

Real logs are looked up in ``$COMPANION_REAL_DATA`` or ``../shared/data/real``
beside the repository (as the tests do). A full ``record`` takes a few minutes on
this machine.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.real_data import real_data_dir  # noqa: E402

SIM_CASES = (("ahrs_loss", 7), ("turns_calm", 11))
FILES = ("estimates.csv", "events.jsonl", "summary.json")
TIMING_KEYS = {"wall_time_s", "realtime_factor"}


def _companion(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "companion.cli", "--log-level", "ERROR", *args],
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def record(out: Path, config: Path | None = None) -> None:
    """Run every case of the module docstring into ``out`` (replays with ``config``)."""
    real = real_data_dir()
    alfa = sorted(real.glob("alfa_carbonZ_*.tlog"))[0]
    ulg = sorted(real.glob("*.ulg"))[0]
    out = out.resolve()
    extra = ("--config", str(config.resolve())) if config else ()
    out.mkdir(parents=True, exist_ok=True)
    _companion("replay", str(alfa), "--out", str(out / "real"), "--no-progress", *extra)
    _companion("replay", str(alfa), "--out", str(out / "real_injected"), "--no-progress", *extra,
               "--inject", "ahrs:loss@60", "--inject", "gps:loss@90:120")
    _companion("replay", str(ulg), "--out", str(out / "px4_ulg"), "--no-progress", *extra)
    for scenario, seed in SIM_CASES:
        flight = out / f"sim_{scenario}" / "flight.tlog"
        flight.parent.mkdir(parents=True, exist_ok=True)
        _companion("simulate", "--scenario", scenario, "--duration", "120", "--seed", str(seed),
                   "--out", str(flight))
        _companion("replay", str(flight), "--out", str(flight.parent / "replay"), "--no-progress",
                   *extra)


def _strip_timing(value):
    if isinstance(value, dict):
        return {k: _strip_timing(v) for k, v in value.items()
                if k not in TIMING_KEYS and not k.endswith(("_wall_s", "_per_s"))}
    if isinstance(value, list):
        return [_strip_timing(v) for v in value]
    return value


def _summary(path: Path, root: Path) -> str:
    # Key order counts; the record folder itself (in "input"/"truth" paths) does not.
    text = path.read_text().replace(str(root.resolve()), "<DIR>")
    return json.dumps(_strip_timing(json.loads(text)), indent=1)


def _same(a: Path, b: Path, a_root: Path, b_root: Path) -> bool:
    if a.name == "summary.json":
        return _summary(a, a_root) == _summary(b, b_root)
    return a.read_bytes() == b.read_bytes()


class _Tolerance:
    """Field-by-field comparison with a relative tolerance (``--rtol``)."""

    def __init__(self, rtol: float):
        self.rtol = rtol
        self.numbers_differing = 0
        self.max_abs_diff = 0.0

    @staticmethod
    def _last_digit(text: str) -> float:
        mantissa = text.lower().split("e")[0]
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        exponent = int(text.lower().split("e")[1]) if "e" in text.lower() else 0
        return 10.0 ** (exponent - decimals)

    def _close(self, a: float, b: float, unit: float) -> bool:
        if a == b or (a != a and b != b):
            return True
        if not (math.isfinite(a) and math.isfinite(b)):
            return False  # inf against anything else, NaN against a number
        diff = abs(a - b)
        self.numbers_differing += 1
        self.max_abs_diff = max(self.max_abs_diff, diff)
        return diff <= max(self.rtol * abs(a), unit * 1.000001)

    def field(self, a_text: str, b_text: str) -> bool:
        """A CSV field: text and integers (flags, masks, counts) exactly; a decimal
        number within rtol or one unit of the last digit printed."""
        if a_text == b_text:
            return True
        if not all("." in t or "e" in t.lower() for t in (a_text, b_text)):
            return False
        try:
            a, b = float(a_text), float(b_text)
        except ValueError:
            return False
        unit = max(self._last_digit(a_text), self._last_digit(b_text))
        return self._close(a, b, unit)

    def values(self, a, b) -> bool:
        """JSON values: same structure, types and text; ints (counts) exactly, floats
        within rtol only (no printed-digit allowance: an event time one epoch later or a
        rounded figure that moved is a difference)."""
        if type(a) is not type(b):
            return False
        if isinstance(a, float):
            return self._close(a, b, 0.0)
        if isinstance(a, dict):
            return list(a) == list(b) and all(self.values(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return len(a) == len(b) and all(self.values(x, y) for x, y in zip(a, b))
        return a == b

    def csv(self, a: Path, b: Path) -> bool:
        a_rows = a.read_text().splitlines()
        b_rows = b.read_text().splitlines()
        if len(a_rows) != len(b_rows) or a_rows[:1] != b_rows[:1]:
            return False
        for a_row, b_row in zip(a_rows[1:], b_rows[1:]):
            if a_row == b_row:
                continue
            a_fields, b_fields = a_row.split(","), b_row.split(",")
            if len(a_fields) != len(b_fields):
                return False
            if not all(self.field(x, y) for x, y in zip(a_fields, b_fields)):
                return False
        return True

    def same(self, a: Path, b: Path, a_root: Path, b_root: Path) -> bool:
        if a.name == "summary.json":
            return self.values(json.loads(_summary(a, a_root)), json.loads(_summary(b, b_root)))
        if a.name == "events.jsonl":
            a_lines, b_lines = a.read_text().splitlines(), b.read_text().splitlines()
            return len(a_lines) == len(b_lines) and all(
                self.values(json.loads(x), json.loads(y)) for x, y in zip(a_lines, b_lines))
        if a.name == "estimates.csv":
            return self.csv(a, b)
        return a.read_bytes() == b.read_bytes()


def compare(a_dir: Path, b_dir: Path, rtol: float | None = None) -> bool:
    """Print one line per output file; True when all are identical (within ``rtol``)."""
    names = sorted({p.relative_to(a_dir) for p in a_dir.rglob("*") if p.is_file()}
                   | {p.relative_to(b_dir) for p in b_dir.rglob("*") if p.is_file()})
    names = [n for n in names if n.name in FILES or n.suffix in (".tlog", ".csv")]
    ok = bool(names)
    for name in names:
        a, b = a_dir / name, b_dir / name
        if not (a.exists() and b.exists()):
            print(f"MISSING   {name}")
            ok = False
        elif _same(a, b, a_dir, b_dir):
            print(f"identical {name}")
        elif rtol is not None and (tolerance := _Tolerance(rtol)).same(a, b, a_dir, b_dir):
            print(f"within    {name} (rtol {rtol:g}: {tolerance.numbers_differing} numbers "
                  f"differ, largest by {tolerance.max_abs_diff:.3g})")
        else:
            print(f"DIFFERENT {name}")
            ok = False
    print(("ALL IDENTICAL" if rtol is None else f"ALL IDENTICAL WITHIN RTOL {rtol:g}")
          if ok else "OUTPUTS DIFFER")
    return ok


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("dir", type=Path)
    r.add_argument("--config", type=Path, help="TOML configuration for every replay")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--rtol", type=float, help="tolerance-based identity (module docstring)")
    k = sub.add_parser("check")
    k.add_argument("baseline", type=Path)
    k.add_argument("--config", type=Path, help="TOML configuration for every replay")
    k.add_argument("--rtol", type=float, help="tolerance-based identity (module docstring)")
    args = p.parse_args(argv)
    if args.cmd == "record":
        record(args.dir, args.config)
        return 0
    if args.cmd == "compare":
        return 0 if compare(args.a, args.b, args.rtol) else 1
    with tempfile.TemporaryDirectory(prefix="identical-") as tmp:
        record(Path(tmp), args.config)
        return 0 if compare(args.baseline, Path(tmp), args.rtol) else 1


if __name__ == "__main__":
    sys.exit(main())
