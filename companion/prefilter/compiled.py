"""Whether the compiled per-sample kernels (:mod:`.kernels`, numba) may be used yet.

Loading them takes ~0.3 s (import numba) + ~0.5 s (machine code from the cache), and
~3 s to compile them the first time on a machine. The live service loads them in a
thread at start (:func:`load_in_background`); until they are ready the pre-filter
takes its numpy path, which gives the same outputs (the fit bit for bit, the FIR to
rounding), so the first filtered samples never wait for a compiler. A replay or a
test that wants them calls :func:`load` (blocking); without it the numpy path runs,
so a replay stays deterministic.
"""

from __future__ import annotations

import logging
import threading
import time

log = logging.getLogger(__name__)

_ready = threading.Event()
#: the :mod:`.kernels` module once loaded (numba is imported with it)
kernels = None
_lock = threading.Lock()
_thread = None


def ready() -> bool:
    return _ready.is_set()


def load() -> None:
    """Load (or compile) the kernels now; they are used from then on."""
    with _lock:
        if _ready.is_set():
            return
        global kernels
        from . import kernels as k

        t0 = time.monotonic()
        k.warm_up()
        kernels = k
        _ready.set()
        log.info("pre-filter: compiled kernels ready in %.2f s", time.monotonic() - t0)


def load_in_background() -> None:
    """:func:`load` in a daemon thread (once); failures are logged, never raised (the
    numpy path stays in use)."""
    global _thread

    def run():
        try:
            load()
        except Exception as exc:  # noqa: BLE001 - the numpy path is always there
            log.warning("pre-filter kernels unavailable (%s); using the numpy path", exc)

    with _lock:
        if _thread is None and not _ready.is_set():
            _thread = threading.Thread(target=run, daemon=True, name="prefilter-kernels")
            _thread.start()
