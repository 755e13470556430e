"""A FIFO of fixed-width float rows held in one numpy array.

Why: the GNSS-fix validators fit or interpolate over their recent rows at every
fix; ``np.asarray(deque_of_tuples)`` rebuilt that array each time. Here the rows
already are an array (a view, no copy), and the values are the same doubles.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


class RowDeque:
    """Append on the right, pop on either end; ``array`` is a view of the rows in order."""

    def __init__(self, width: int, capacity: int = 32) -> None:
        self._buf = np.empty((capacity, width))
        self._lo = 0
        self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    def append(self, row: Sequence[float]) -> None:
        buf = self._buf
        if self._hi == buf.shape[0]:  # full at the right end: compact, grow if over half full
            n = self._hi - self._lo
            new = np.empty((2 * buf.shape[0], buf.shape[1])) if 2 * n > buf.shape[0] else buf
            new[:n] = buf[self._lo:self._hi]  # numpy copies overlapping ranges correctly
            self._buf = buf = new
            self._lo, self._hi = 0, n
        buf[self._hi] = row
        self._hi += 1

    def popleft(self) -> None:
        self._lo += 1

    def pop(self) -> None:
        self._hi -= 1

    def clear(self) -> None:
        self._lo = self._hi = 0

    def first(self, column: int = 0) -> float:
        return float(self._buf[self._lo, column])

    def second(self, column: int = 0) -> float:
        return float(self._buf[self._lo + 1, column])

    def last(self, column: int = 0) -> float:
        return float(self._buf[self._hi - 1, column])

    @property
    def array(self) -> np.ndarray:
        return self._buf[self._lo:self._hi]
