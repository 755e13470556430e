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

Real logs are looked up in ``$COMPANION_REAL_DATA`` or ``../shared/data/real``
beside the repository (as the tests do). A full ``record`` takes a few minutes on
this machine.
"""

from __future__ import annotations

import argparse
import json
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


def compare(a_dir: Path, b_dir: Path) -> bool:
    """Print one line per output file; True when all are identical."""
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
        else:
            print(f"DIFFERENT {name}")
            ok = False
    print("ALL IDENTICAL" if ok else "OUTPUTS DIFFER")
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
    k = sub.add_parser("check")
    k.add_argument("baseline", type=Path)
    k.add_argument("--config", type=Path, help="TOML configuration for every replay")
    args = p.parse_args(argv)
    if args.cmd == "record":
        record(args.dir, args.config)
        return 0
    if args.cmd == "compare":
        return 0 if compare(args.a, args.b) else 1
    with tempfile.TemporaryDirectory(prefix="identical-") as tmp:
        record(Path(tmp), args.config)
        return 0 if compare(args.baseline, Path(tmp)) else 1


if __name__ == "__main__":
    sys.exit(main())
