"""Issue 15: the health monitor's cheaper window arithmetic gives the plain results
bit for bit.

* ``_mean3`` (the accel~gps window mean in Python) equals ``np.mean(axis=0)``;
* ``ekf_sigmas``' direct read of the EKF's (roll, pitch, yaw) tuple equals the
  general look-up (per-axis keys first, then the tuple);
* a validator that skips computing its timeout below the shortest possible one
  reports a timeout exactly when ``now - last > timeout_s()``.
"""

from __future__ import annotations

import math
import random

import numpy as np

from companion.health.attitude_vote import ekf_sigmas
from companion.health.checks_inertial import _mean3
from companion.health.validators import TIMEOUT, SignalValidator, ValidatorSpec


def test_mean3_is_numpy_mean_bit_for_bit():
    rng = random.Random(9)
    for _ in range(300):
        n = rng.randint(1, 120)
        rows = [tuple(rng.gauss(0.0, 10.0) * 10 ** rng.randint(-3, 3) for _ in range(3))
                for _ in range(n)]
        assert _mean3(rows) == tuple(float(v) for v in np.mean(np.array(rows), axis=0))


class _Diag(dict):
    """A mapping that is not exactly a dict: takes ekf_sigmas' general path."""


def test_ekf_sigmas_tuple_fast_path_equals_general_lookup():
    for sig in [(0.01, 0.02, 0.3), (1, 0.5, float("nan")), (None, 0.1, math.inf),
                (0.0, -0.0, 2.5)]:
        d = {"time_s": 1.0, "attitude_sigma_rad": sig}
        assert ekf_sigmas(d) == ekf_sigmas(_Diag(d))
        with_axis = dict(d, pitch_sigma=0.7)  # a per-axis key wins over the tuple
        assert ekf_sigmas(with_axis) == ekf_sigmas(_Diag(with_axis))
        assert ekf_sigmas(with_axis)[1] == 0.7


def test_timeout_is_reported_exactly_past_the_timeout():
    for spec in (ValidatorSpec(), ValidatorSpec(min_timeout_s=0.05, max_timeout_s=0.4)):
        v = SignalValidator("x", spec)
        t = 0.0
        rng = random.Random(3)
        for _ in range(30):
            t += rng.uniform(0.02, 0.2)
            v.put(t, (rng.gauss(0.0, 1.0),))
        last = v.last_time_s
        for silence in np.linspace(0.0, 6.0, 601):
            now = last + float(silence)
            flags, _ = v.flags_at(now)
            assert (TIMEOUT in flags) == (now - last > v.timeout_s())
