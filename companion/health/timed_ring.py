"""A bounded history of ``(time, value)`` pairs that is also two numpy arrays.

The baro history is read two ways: its newest entry (``baro~gps_alt``) and a time
window of it as arrays for a least-squares slope (``baro~gps_climb``, ~150 samples
at 50 Hz over 3 s, five times a second). A deque of tuples made that a Python walk
and a Python slope per evaluation (issue 15); here the window is a slice found by
bisection and the slope is numpy's (``checkbase.array_slope``). The deque-like part (``append``, ``[-1]``,
``len``, iteration, ``clear``) is what every other reader uses.
"""

from __future__ import annotations

from typing import Iterator, Tuple

import numpy as np

class TimedRing:
    """The last ``maxlen`` ``(t, x)`` pairs, oldest first, kept in two float arrays
    (``t`` rising as appended: the caller drops out-of-order samples)."""

    def __init__(self, maxlen: int, capacity: int = 0):
        self.maxlen = maxlen
        cap = max(capacity, 2 * maxlen)
        self._t = np.empty(cap)
        self._x = np.empty(cap)
        self._head = self._tail = 0

    def __len__(self) -> int:
        return self._tail - self._head

    def __bool__(self) -> bool:
        return self._tail > self._head

    def append(self, item: Tuple[float, float]) -> None:
        if self._tail == len(self._t):  # full buffer: move the kept part to the front
            n = self._tail - self._head
            self._t[:n] = self._t[self._head:self._tail]
            self._x[:n] = self._x[self._head:self._tail]
            self._head, self._tail = 0, n
        i = self._tail
        self._t[i], self._x[i] = item
        self._tail = i + 1
        if i + 1 - self._head > self.maxlen:
            self._head += 1

    def clear(self) -> None:
        self._head = self._tail = 0

    def __getitem__(self, i: int) -> Tuple[float, float]:
        n = self._tail - self._head
        if not -n <= i < n:
            raise IndexError("TimedRing index out of range")
        j = self._head + (i if i >= 0 else n + i)
        return float(self._t[j]), float(self._x[j])

    def __iter__(self) -> Iterator[Tuple[float, float]]:
        return iter(list(zip(self._t[self._head:self._tail].tolist(),
                             self._x[self._head:self._tail].tolist())))

    def __reversed__(self) -> Iterator[Tuple[float, float]]:
        return reversed(list(self))

    def window(self, t0: float, t1: float) -> Tuple[np.ndarray, np.ndarray]:
        """Views of the times and values with ``t0 <= t <= t1``."""
        t = self._t[self._head:self._tail]
        lo, hi = int(t.searchsorted(t0, "left")), int(t.searchsorted(t1, "right"))
        return t[lo:hi], self._x[self._head + lo:self._head + hi]

