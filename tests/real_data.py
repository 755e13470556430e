"""Where the real recorded logs live (../shared/data/real beside the repo)."""

import os
from pathlib import Path

import pytest


def _real_dir() -> Path:
    """../shared/data/real beside the checkout, or beside a parent (git worktrees)."""
    here = Path(__file__).resolve().parents[1]
    for base in here.parents:
        if (base / "shared" / "data" / "real").is_dir():
            return base / "shared" / "data" / "real"
    return here.parent / "shared" / "data" / "real"


REAL_DIR = _real_dir()
ALFA_TLOG = REAL_DIR / "alfa_carbonZ_2018-07-18-15-53-31_engine_failure.tlog"
PX4_ULG = REAL_DIR / "px4_auavx21_handheld_sample.ulg"
#: ten real Carbon-Z flights at ~2.5 Hz IMU / 4 Hz GPS, no air data (README there)
ALFA_2HZ_DIR = REAL_DIR / "alfa_2hz"


def require(path: Path) -> Path:
    """The path, or a clear skip when ../shared is absent — a failure under CI=true,
    where the data must be there."""
    if not path.exists():
        message = f"real data not found at {path} (../shared/data/real is absent)"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(message)
        pytest.skip(message)
    return path
