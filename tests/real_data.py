"""Where the real recorded logs live, and what a test does when they are absent.

``../shared/data/real`` beside the repository (CI lays it there), or
``$COMPANION_REAL_DATA`` when set (a checkout elsewhere, e.g. a git worktree).
Absent data is a failure under CI (``CI=true``: the suite must not pass without
its real logs) and a skip with the path in the reason elsewhere.
"""

import functools
import os
from pathlib import Path

import pytest

REAL_DIR = Path(os.environ.get("COMPANION_REAL_DATA")
                or Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real")
ALFA_TLOG = REAL_DIR / "alfa_carbonZ_2018-07-18-15-53-31_engine_failure.tlog"
PX4_ULG = REAL_DIR / "px4_auavx21_handheld_sample.ulg"
#: ten real Carbon-Z flights at ~2.5 Hz IMU / 4 Hz GPS, no air data (README there)
ALFA_2HZ_DIR = REAL_DIR / "alfa_2hz"


def require(path: Path) -> Path:
    """``path`` if it exists; else fail under CI, skip (naming the path) elsewhere."""
    if not path.exists():
        message = (f"real data not found at {path} (../shared/data/real beside the repository, "
                   "or $COMPANION_REAL_DATA)")
        if os.environ.get("CI") == "true":
            pytest.fail(message + ": under CI the real logs must be there")
        pytest.skip(message)
    return path


def needs(*paths: Path):
    """Decorator: :func:`require` every path before the test runs."""
    def decorate(test):
        @functools.wraps(test)
        def wrapper(*args, **kwargs):
            for path in paths:
                require(path)
            return test(*args, **kwargs)
        return wrapper
    return decorate


def replay_tlog(path: Path, chain):
    """(snapshots, decoder) of a tlog pushed message by message through ``chain``
    (a :class:`companion.chain.SampleChain`) with the project's decoder, as the
    service does; the chain is flushed at the end."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder, snaps, source = Decoder(), [], open_log(path)
    try:
        for msg, log_time in source:
            for sample in decoder.decode(msg, log_time):
                snaps.extend(chain.push(sample))
    finally:
        source.close()
    snaps.extend(chain.flush())
    return snaps, decoder
