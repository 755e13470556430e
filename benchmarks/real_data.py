"""Where the benchmarks find the real recorded logs (the tests use tests/real_data.py)."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALFA_NAME = "alfa_carbonZ_2018-07-18-15-53-31_engine_failure.tlog"


def real_data_dir() -> Path:
    """``$COMPANION_REAL_DATA`` if set, else ``../shared/data/real`` beside the repository."""
    env = os.environ.get("COMPANION_REAL_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data" / "real"


def alfa_tlog() -> Path:
    """The real 10 Hz ArduPlane log (ALFA carbonZ, engine failure)."""
    return real_data_dir() / ALFA_NAME
