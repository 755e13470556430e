"""RowDeque (companion/ekf/row_deque.py) behaves as a deque of float rows, across compaction and growth."""

import random
from collections import deque

import numpy as np

from companion.ekf.row_deque import RowDeque


def test_matches_a_deque_of_tuples_under_random_operations():
    rng = random.Random(7)
    rows, ref = RowDeque(3, capacity=4), deque()
    for step in range(3000):
        op = rng.random()
        if op < 0.55 or not ref:
            row = (step * 0.1, rng.uniform(-1e3, 1e3), rng.gauss(0.0, 1.0))
            rows.append(row)
            ref.append(row)
        elif op < 0.85:
            rows.popleft()
            ref.popleft()
        elif op < 0.98:
            rows.pop()
            ref.pop()
        else:
            rows.clear()
            ref.clear()
        assert len(rows) == len(ref)
        if ref:
            np.testing.assert_array_equal(rows.array, np.asarray(ref))  # same doubles, same order
            assert rows.first() == ref[0][0] and rows.last(2) == ref[-1][2]
            if len(ref) > 1:
                assert rows.second(1) == ref[1][1]


def test_grows_past_its_capacity_and_keeps_every_row():
    rows = RowDeque(2, capacity=2)
    for i in range(100):
        rows.append((float(i), -float(i)))
    assert len(rows) == 100
    np.testing.assert_array_equal(rows.array[:, 0], np.arange(100.0))
    np.testing.assert_array_equal(rows.array[:, 1], -np.arange(100.0))
