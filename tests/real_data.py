"""Where the real recorded logs live (../shared/data/real beside the repo)."""

from pathlib import Path

import pytest

REAL_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
ALFA_TLOG = REAL_DIR / "alfa_carbonZ_2018-07-18-15-53-31_engine_failure.tlog"
PX4_ULG = REAL_DIR / "px4_auavx21_handheld_sample.ulg"


def require(path: Path) -> Path:
    """The path, or a clear skip when ../shared is absent (never the case in CI)."""
    if not path.exists():
        pytest.skip(f"real data not found at {path} (../shared/data/real is absent)")
    return path
