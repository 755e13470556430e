"""IMU pre-integration down to the attitude filter's rate (``[ekf] filter_rate_hz``).

ArduPilot's EKF3 runs its filter on down-sampled IMU data: the IMU's delta angles are
accumulated between filter steps by quaternion composition ("accumulation using
quaternions prevents introduction of coning errors due to downsampling",
``NavEKF3_core::readIMUData``), and an output observer carries the filter state to
every IMU sample. The same split here: the real-time attitude is propagated at every
(sub-)sample by the free-running quaternion ``q_raw`` of :mod:`.delayed`
(``q_raw ← q_raw ⊗ exp(½(ω − b)·h)``, the output predictor of thesis Fig. 8.1), and
the EKF of eq. (15-16) predicts once per filter period with the rotation over it.

That rotation is taken from ``q_raw`` itself, ``r = Log(q_raw(t₀)* ⊗ q_raw(t₁))``:
the exact composition of the per-sample rotations, coning included, and bias-
corrected with the bias at each sample. Summing the rates instead (``Σ ω_i h_i``,
the mean rate of the first version) drops the non-commuting part of the rotation,
the coning term ``½ Σ_{i<j} θ_i × θ_j`` (Savage's coning correction; its two-sample
form ``(1/12)·θ_{k−1} × θ_k`` is what AP_InertialSensor adds per sample). The EKF's
control input is then ``ω̄ = r/T + b``, so that its ``(ω̄ − b_pred)·T`` is ``r`` plus
the bias change since the samples were integrated (first order, as in EKF3's
``delAng − b·dt``).

With one (sub-)sample per filter step — every IMU rate at or below the filter rate,
and the sub-steps of a long interval — the step is that sample's own rate and
interval, computed exactly as before this module (bit-identical outputs).

Also kept here: the raw rate's running integral at every sample, for the mean rate
over ``[t − 2τ, t]`` of the ω × v term on a pre-filtered accelerometer (only with
``compensate_filtered_accel``).
"""

from __future__ import annotations

import bisect
import math
from typing import List, Optional, Tuple

from .rotations import Quat, quat_conj, quat_mul

Vec3 = Tuple[float, float, float]


def rotvec_from_quat(q: Quat) -> Vec3:
    """The rotation vector (rad) of a unit quaternion, ``Log(q)``; inverse of
    ``rotations.quat_from_rotvec``, the shorter way round."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-9:
        k = 2.0 / w if w > 0.0 else 2.0  # sin(a/2) ≈ a/2
    else:
        k = 2.0 * math.atan2(s, w) / s
    return (x * k, y * k, z * k)


class FilterRateAccumulator:
    """Accumulates (sub-)steps until one filter period is covered; gives the step's
    control input (module doc)."""

    __slots__ = ("period_s", "dt", "gyro_dt", "q_extra", "count", "q_start")

    def __init__(self, rate_hz: float) -> None:
        #: 0 = one filter step per (sub-)sample
        self.period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.restart((1.0, 0.0, 0.0, 0.0))

    def restart(self, q_raw: Quat) -> None:
        """Nothing pending; the next step's rotation starts at ``q_raw``."""
        self.dt = 0.0
        self.gyro_dt = [0.0, 0.0, 0.0]
        self.q_extra = 0.0
        self.count = 0
        self.q_start = q_raw

    def add(self, gyro, dt: float, q_extra: float) -> bool:
        """One (sub-)step of ``dt`` at the mean raw rate ``gyro``; True when the filter
        period is covered (then call :meth:`take`)."""
        pg = self.gyro_dt
        pg[0] += gyro[0] * dt
        pg[1] += gyro[1] * dt
        pg[2] += gyro[2] * dt
        self.dt += dt
        self.q_extra += q_extra
        self.count += 1
        return not (self.dt < self.period_s * 0.999 or self.dt <= 0.0)

    def due(self, dt: float) -> bool:
        """True when a (sub-)step of ``dt`` would complete the period."""
        return self.dt + dt >= self.period_s * 0.999

    def take(self, q_raw: Quat, bias: Vec3) -> Tuple[Vec3, float, float]:
        """(raw control rate ω̄, span T, interpolation noise) of the step ending at
        ``q_raw`` (the bias-corrected quaternion after the last sample), and restart."""
        span = self.dt
        if self.count == 1:
            pg = self.gyro_dt  # one sample: its own rate (bit-identical to before)
            mean = (pg[0] / span, pg[1] / span, pg[2] / span)
        else:
            r = rotvec_from_quat(quat_mul(quat_conj(self.q_start), q_raw))
            mean = (r[0] / span + bias[0], r[1] / span + bias[1], r[2] / span + bias[2])
        q_extra = self.q_extra
        self.restart(q_raw)
        return mean, span, q_extra


class RateIntegral:
    """Running integral of the raw rate over sample times: mean rate over a window."""

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self.times: List[float] = []
        self.values: List[Vec3] = [(0.0, 0.0, 0.0)]

    def restart(self, time_s: Optional[float]) -> None:
        self.times = [] if time_s is None else [time_s]
        self.values = [(0.0, 0.0, 0.0)]

    def add(self, time_s: float, gyro, dt: float) -> None:
        c = self.values[-1]
        self.times.append(time_s)
        self.values.append((c[0] + gyro[0] * dt, c[1] + gyro[1] * dt, c[2] + gyro[2] * dt))
        if len(self.times) > 4096:
            keep = bisect.bisect_left(self.times, time_s - self.keep_s)
            del self.times[:keep]
            del self.values[:keep]

    def mean(self, start_s: float, end_s: float, default: Vec3) -> Vec3:
        """Mean raw rate over [start_s, end_s] (``default`` for an empty window)."""
        times, values = self.times, self.values
        if not times:
            return default
        i = max(bisect.bisect_left(times, start_s), 0)
        start_s = times[i] if i < len(times) else times[-1]
        span = end_s - start_s
        a, b = values[min(i, len(values) - 1)], values[-1]
        if span <= 0.0:
            return default
        return ((b[0] - a[0]) / span, (b[1] - a[1]) / span, (b[2] - a[2]) / span)


class FilterStep:
    """One attitude-filter step in the delayed estimator's buffer: its end time, mean
    rate, span, the free-running quaternion there and the pre-integration's extra Q."""

    __slots__ = ("time_s", "gyro", "dt", "q_raw", "q_extra")

    def __init__(self, time_s: float, gyro: Tuple[float, float, float], dt: float, q_raw: Quat,
                 q_extra: float = 0.0):
        self.time_s = time_s
        self.gyro = gyro
        self.dt = dt
        self.q_raw = q_raw
        self.q_extra = q_extra
