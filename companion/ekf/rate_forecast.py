"""The rate that carries the EKF attitude from the last IMU sample to an epoch (issue 13).

``DelayedAttitudeEstimator.attitude_at`` carries the attitude of the last IMU sample
``t_k`` to a later epoch ``t_k + s`` by eq. (16), ``q(t) = q(t_k) ⊗ exp(r(s))``. It used to
hold the last bias-corrected rate: ``r = (ω_k − b)·s``. That is the least-squares
forecast only if the rate is a random walk, i.e. its correlation stays 1 over the gap.
An aircraft's body rates are bounded and mean-reverting. On the real alfa_2hz flights
the correlation of consecutive 2.5 Hz roll-rate samples is 0.36-0.84, so at 0.3-0.4 s
after a sample the held rate overshoots.

Model each body axis as a first-order Gauss-Markov process about its running mean μ:
``ω(t) − μ`` has autocorrelation ``ρ(s) = e^{−β s}``. The conditional mean given the
last sample is then

    E[ω(t_k + u) | ω_k] = μ + e^{−β u}·(ω_k − μ)                                  (1)

and the forecast rotation over the gap (bias removed, first order as eq. 16):

    r(s) = (μ − b)·s + (ω_k − μ)·(1 − e^{−β s})/β                               (2)

With ``β → 0`` (ρ → 1, e.g. a fast IMU whose gap is a fraction of a correlated
interval) (2) is the held rate again. β comes from the lag-one correlation of
consecutive samples, ``ρ_h = c₁/c₀`` over the mean interval ``h̄``:
``β = −ln ρ_h / h̄``. The moments (μ, c₀, c₁, h̄) are kept per axis with exponential
forgetting over ``[ekf] output_rate_memory_s``. So nothing is tuned to a flight: the
gyro's own samples give the decay. Until ``MIN_PAIRS`` pairs are in, or with memory 0,
the rate is held as before.

Measured (``bench_rates.py --only real``, virtual roll after the AHRS loss, main →
this): the 10 Hz log's 2.5 Hz decimation 2.81 → 2.55°, its 5 Hz one 1.38 → 1.33°, the
worst alfa_2hz flight 3.44 → 3.25°. The 10 Hz log is unchanged. The alfa_2hz median
moves 2.60 → 2.61°, and four logs get worse by at most 0.08°. The simulated sweep at
10-250 Hz is unchanged in every printed figure (docs/ekf.md "Roll/pitch at 2.5 Hz: the
error budget").
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple


class RateForecast:
    """Per-axis Gauss-Markov forecast of the body rate over an output gap (module doc)."""

    #: sample pairs before the forecast replaces the held rate
    MIN_PAIRS = 20
    #: ρ_h is clipped to [RHO_MIN, RHO_MAX] (ρ ≤ 0: no memory beyond one sample)
    RHO_MIN = 0.02
    RHO_MAX = 0.999999

    __slots__ = ("memory_s", "_w", "_m0", "_m1", "_s00", "_s11", "_s01", "_h", "_pairs",
                 "_last", "_beta", "_mu")

    def __init__(self, memory_s: float) -> None:
        self.memory_s = float(memory_s)
        self.reset()

    def reset(self) -> None:
        self._w = 0.0
        self._m0 = [0.0, 0.0, 0.0]   # weighted means of ω_{k−1} and ω_k
        self._m1 = [0.0, 0.0, 0.0]
        self._s00 = [0.0, 0.0, 0.0]  # weighted second moments about the origin
        self._s11 = [0.0, 0.0, 0.0]
        self._s01 = [0.0, 0.0, 0.0]
        self._h = 0.0                # weighted sum of the intervals
        self._pairs = 0
        self._last = None
        self._beta = None
        self._mu = None

    def add(self, gyro: Sequence[float], dt: float) -> None:
        """One primary-IMU rate sample, ``dt`` after the previous one."""
        last, self._last = self._last, (gyro[0], gyro[1], gyro[2])
        if last is None or not dt > 0.0 or self.memory_s <= 0.0:
            return
        keep = math.exp(-dt / self.memory_s)
        self._w = self._w * keep + 1.0
        self._h = self._h * keep + dt
        for i in range(3):
            a, b = last[i], gyro[i]
            self._m0[i] = self._m0[i] * keep + a
            self._m1[i] = self._m1[i] * keep + b
            self._s00[i] = self._s00[i] * keep + a * a
            self._s11[i] = self._s11[i] * keep + b * b
            self._s01[i] = self._s01[i] * keep + a * b
        self._pairs += 1
        self._beta = None  # recomputed when asked

    def _model(self):
        if self._beta is None:
            w = self._w
            h = self._h / w
            beta, mu = [], []
            for i in range(3):
                m0, m1 = self._m0[i] / w, self._m1[i] / w
                c00 = self._s00[i] / w - m0 * m0
                c11 = self._s11[i] / w - m1 * m1
                c01 = self._s01[i] / w - m0 * m1
                rho = c01 / math.sqrt(c00 * c11) if c00 > 0.0 and c11 > 0.0 else 1.0
                rho = min(max(rho, self.RHO_MIN), self.RHO_MAX)
                beta.append(-math.log(rho) / h)
                mu.append(m1)
            self._beta, self._mu = tuple(beta), tuple(mu)
        return self._beta, self._mu

    def rotation(self, gyro: Sequence[float], bias: Sequence[float], gap: float) -> Tuple[float, float, float]:
        """Eq. (2): the rotation vector (rad, body) over ``gap`` s after the sample ``gyro``."""
        if self._pairs < self.MIN_PAIRS or self.memory_s <= 0.0:
            return ((gyro[0] - bias[0]) * gap, (gyro[1] - bias[1]) * gap, (gyro[2] - bias[2]) * gap)
        beta, mu = self._model()
        out = []
        for i in range(3):
            bs = beta[i] * gap
            decay = gap if bs < 1e-9 else -math.expm1(-bs) / beta[i]
            out.append((mu[i] - bias[i]) * gap + (gyro[i] - mu[i]) * decay)
        return out[0], out[1], out[2]
