"""A directory that keeps the pre-filter's designed filter banks across restarts.

Designing the bank for a 200 Hz IMU takes seconds (``companion.prefilter.design``);
after a ``kill -9`` systemd restarts us and we must publish again within 2 s. The
service therefore hands the design code this store. Location: ``$CACHE_DIRECTORY``
(systemd's ``CacheDirectory=companion``), else ``$XDG_CACHE_HOME/companion`` or
``~/.cache/companion``. Entries are written atomically (temp file + rename); any
problem reading or writing one is logged and the bank is simply designed again.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path
from typing import Optional

log = logging.getLogger(__name__)


def default_cache_dir() -> Path:
    base = os.environ.get("CACHE_DIRECTORY") or os.environ.get("XDG_CACHE_HOME")
    root = Path(base.split(":")[0]) if base else Path.home() / ".cache"
    return (root if os.environ.get("CACHE_DIRECTORY") else root / "companion") / "prefilter"


class DirectoryStore:
    """Pre-filter bank designs cached as files in one folder (warm restarts); write errors are counted, never raised."""
    def __init__(self, path: Path):
        self.path = Path(path)
        self.errors = 0

    def get(self, key: str) -> Optional[bytes]:
        try:
            return (self.path / f"{key}.bank").read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            self._error("read", exc)
            return None

    def put(self, key: str, blob: bytes) -> None:
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path, suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            os.replace(tmp, self.path / f"{key}.bank")
        except OSError as exc:
            self._error("write", exc)

    def _error(self, what: str, exc: OSError) -> None:
        self.errors += 1
        if self.errors == 1:
            log.warning("filter-design cache %s: cannot %s (%s); designing in memory only",
                        self.path, what, exc)


def install(path: Optional[Path] = None) -> DirectoryStore:
    """Make the pre-filter keep its designs in ``path`` (default: see module doc)."""
    from ..prefilter.design import use_design_store

    store = DirectoryStore(path or default_cache_dir())
    use_design_store(store)
    # the compiled pre-filter kernels (numba, imported on first use) cache their machine
    # code beside the designs: a restart loads it instead of compiling (~1-2 s)
    os.environ.setdefault("NUMBA_CACHE_DIR", str(store.path.parent / "numba"))
    return store
