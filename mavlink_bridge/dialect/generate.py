"""Regenerate the shipped Python dialect from ``companion.xml`` with pymavlink's mavgen.

    python3 -m mavlink_bridge.dialect.generate [--check]

``--check`` regenerates into a temporary file and exits 1 if it differs from the
shipped ``companion_v20.py`` (the tests run this).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
XML = HERE / "companion.xml"
SHIPPED = HERE / "companion_v20.py"


def generate(output: Path) -> None:
    """Run mavgen (MAVLink 2, Python 3) on ``companion.xml`` into ``output``."""
    from pymavlink.generator import mavgen

    opts = mavgen.Opts(output=str(output), wire_protocol="2.0", language="Python3",
                       validate=False)
    with contextlib.redirect_stdout(io.StringIO()):  # mavgen is chatty
        ok = mavgen.mavgen(opts, [str(XML)])
    if ok is False or not output.exists():
        raise RuntimeError(f"mavgen failed on {XML}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="fail if the shipped module is out of date")
    args = parser.parse_args(argv)
    if not args.check:
        generate(SHIPPED)
        print(f"wrote {SHIPPED}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp) / "companion_v20.py"
        generate(fresh)
        same = fresh.read_text() == SHIPPED.read_text()
    print("up to date" if same else f"{SHIPPED} is out of date: regenerate it")
    return 0 if same else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
