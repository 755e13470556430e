"""Inertial cross-checks: gyro vs AHRS rates, accelerometer vs GPS, IMU vs second IMU."""

from __future__ import annotations

from typing import Optional

from .buffers import SampleBuffers
from .checkbase import (CheckStatus, CrossCheck, EpochInputs, VectorResidual, finite3,
                        nearest, quadratic_coefficient, slope_in_order)
from .geo import G, body_from_ned
from .models import AHRS_RATE
from .residuals import ResidualSpec


def _nearest_with_previous(hist, t: float):
    """(entry closest to ``t``, the entry just before it or None) of a time-ordered
    deque of (time, value), searched from the newest end."""
    best = older = None
    best_d = 0.0
    for item in reversed(hist):
        d = abs(item[0] - t)
        if best is None or d < best_d:
            best, best_d = item, d
        else:  # times fall from here on: this is the entry just before ``best``
            older = item
            break
    return best, older


class SkewSigma:
    """The part of a rate residual that time misalignment explains, low-passed as
    the residual is.

    Two rate streams sampled at the "same" stamp differ by ω(t) − ω(t − τ), τ the
    unknown relative latency (stamp skew, the autopilot's rate filter): for a
    linear ω over the sample interval T that is |ω̇|·|τ|, with ω̇ known only as
    the chord Δω/T of consecutive gyro samples. We take |τ| ≤ Δt = max(measured
    stamp skew, T/2): a stream sampled every T cannot place an event closer than
    that. So σ_skew = |Δω|/T · Δt per axis — at 50 Hz a few mrad/s, at 2.5 Hz half
    the rate change between samples (issue 14: a 2.5 Hz pitch-up, IMU 0.37 rad/s
    against ATTITUDE's 0.23 at the same stamp, 0.38 rad/s of change in 0.41 s, true
    latency 0.02 s). The residual check sees r̄ = LPF(r), so the bound it is
    judged against is the same low-pass of σ_skew: a one-sample spike keeps its
    allowance exactly as long as the filter remembers it. A bias or drift, constant
    between samples, adds nothing to Δω and is judged against the floor as before."""

    def __init__(self, tau_s: float, max_gap_s: float):
        self.tau_s, self.max_gap_s = tau_s, max_gap_s
        self.value: Optional[list] = None
        self.time_s: Optional[float] = None

    def update(self, t: float, raw: Optional[tuple]) -> tuple:
        if raw is None:
            return ()
        if self.value is None or self.time_s is None or not 0.0 <= t - self.time_s <= self.max_gap_s:
            self.value = list(raw)
        else:
            k = (t - self.time_s) / (self.tau_s + t - self.time_s)
            self.value = [v + k * (x - v) for v, x in zip(self.value, raw)]
        self.time_s = t
        return tuple(self.value)


class GyroVsAhrsRate(CrossCheck):
    """IMU gyro − the AHRS's body rates (ATTITUDE rollspeed…), per axis; the learned
    offset is the raw vs bias-corrected gyro difference; σ includes the rate change
    over the stamp misalignment (:class:`SkewSigma`)."""

    name, sources, unit = "gyro~ahrs_rate", ("gyro", "ahrs"), "rad/s"
    #: the AHRS's rates, not its attitude: a biased attitude leaves this quiet
    isolation_sources = ("gyro", AHRS_RATE)

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = VectorResidual(self.name, ("p", "q", "r"), spec)
        self.skew = SkewSigma(spec.filter_tau_s, spec.max_gap_s)
        #: this epoch's residual and raw σ_skew (None when not computable), for
        #: GyroVsAhrsRateSlow
        self.last_residual = None
        self.last_skew = None
        self.last_ahrs_rate = None
        self.last_ahrs_time: Optional[float] = None
        self.last_time: Optional[float] = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs, new_ahrs = epoch.ahrs, epoch.new_ahrs
        res = skew = None
        if new_ahrs and ahrs.rates_rad_s is not None and self.buf.gyro_hist:
            (t, w), older = _nearest_with_previous(self.buf.gyro_hist, ahrs.time_s)
            if abs(t - ahrs.time_s) <= 0.06 and finite3(ahrs.rates_rad_s):
                res = tuple(a - b for a, b in zip(w, ahrs.rates_rad_s))
                skew = _skew_bound(t, w, older, abs(t - ahrs.time_s))
        if res is None and not new_ahrs and ahrs is not None:
            return self.hold(now)
        self.last_residual, self.last_skew, self.last_time = res, skew, now
        self.last_ahrs_rate = ahrs.rates_rad_s if res is not None else None
        self.last_ahrs_time = ahrs.time_s if res is not None else None
        st = self.residual.update(now, res, self.skew.update(now, skew),
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


def _skew_bound(t: float, w, older, stamp_skew: float) -> tuple:
    """Raw σ_skew per axis: |Δω|/T · max(stamp skew, T/2), Δω and T the change and
    interval to the previous gyro sample (:class:`SkewSigma`)."""
    if older is None or not 0.0 < t - older[0] <= 2.0:
        return (0.0, 0.0, 0.0)
    interval = t - older[0]
    k = max(stamp_skew, 0.5 * interval) / interval
    return tuple(abs(a - b) * k for a, b in zip(w, older[1]))


class GyroVsAhrsRateSlow(CrossCheck):
    """The gyro − AHRS-rate residual low-passed over ≈4 s with a 0.004 rad/s floor:
    a scale error shows only as (k − 1)·ω, 0.026 rad/s for k = 1.5 in a 15° turn at
    50 m/s (ω = g tan φ / V, Kosacki & Tomczyk eq. 11), 2.6σ of the 0.6 s check's
    0.01 rad/s floor. Averaging over 4 s lowers the clean spread to ≤ 0.004 rad/s in
    the JSBSim flights (2.5-50 Hz) and ≤ 0.021 rad/s on the real 10 Hz log (learned
    σ ≈ 0.009 there), so σ can be tighter without false alarms. σ_skew is the fast
    check's, low-passed with this check's own time constant."""

    name, sources, unit = "gyro~ahrs_rate.slow", ("gyro", "ahrs"), "rad/s"
    isolation_sources = ("gyro", AHRS_RATE)  # rates only (GyroVsAhrsRate)

    def __init__(self, fast: GyroVsAhrsRate, spec: ResidualSpec):
        super().__init__()
        self.fast = fast
        self.residual = VectorResidual(self.name, ("p", "q", "r"), spec)
        self.skew = SkewSigma(spec.filter_tau_s, spec.max_gap_s)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if self.fast.last_time != now:
            return self.hold(now)
        st = self.residual.update(now, self.fast.last_residual,
                                  self.skew.update(now, self.fast.last_skew),
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class AccelVsGps(CrossCheck):
    """Mean specific force over 1 s − C_bn·(a_GPS − g), a_GPS from the slope of GPS
    velocity and the curvature of GPS altitude (f = C_bn (a − g), g = (0, 0, +g) NED)."""

    name, sources, unit = "accel~gps", ("accel", "gps", "ahrs"), "m/s²"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)
        #: this epoch's residual rotated with the AHRS attitude at the window's
        #: centre (None when not computable), for AccelBiasVsGps
        self.centred_residual = None
        self.last_time: Optional[float] = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if not epoch.gps_new:
            return self.hold(now)
        res, self.centred_residual = self._residual(epoch)
        self.last_time = now
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)

    def _residual(self, epoch: EpochInputs):
        """(residual with the latest attitude, residual with the window-centre one)."""
        ahrs = epoch.ahrs
        centred = None
        gps_hist = self.buf.gps_hist
        res = None
        # the history's times rise strictly (add_gps): the recent entries are a
        # tail, read from the newest end
        if not gps_hist or ahrs is None:
            return None, None
        t_last = gps_hist[-1][0]
        hist = []
        for h in reversed(gps_hist):
            if t_last - h[0] > 1.0:
                break
            if h[4] is not None:
                hist.append(h)
        hist.reverse()
        if len(hist) >= 3 and hist[-1][0] - hist[0][0] >= 0.6:
            t = [h[0] for h in hist]
            # the sums in order, as slope() over numpy scalars did before (a Python
            # whose sum() of exact floats compensates, 3.12+, would round differently)
            a_n = slope_in_order(t, [h[4] for h in hist])
            a_e = slope_in_order(t, [h[5] for h in hist])
            f_mean, f_n = _window_mean3(self.buf.accel_hist, t[0], t[-1])
            # vertical acceleration: curvature of GPS altitude over 2 s (GPS_RAW_INT
            # has no vertical velocity), a_d = −d²h/dt²
            alt_t, alt_h = [], []
            for h in reversed(gps_hist):
                if t_last - h[0] > 2.0:
                    break
                if h[3] is not None:
                    alt_t.append(h[0])
                    alt_h.append(h[3])
            a_d = 0.0
            if len(alt_t) >= 6:
                alt_t.reverse()
                alt_h.reverse()
                a_d = -2.0 * quadratic_coefficient(alt_t, alt_h)
            if f_n >= 3:
                a_ned = (a_n, a_e, a_d - G)
                exp = body_from_ned(ahrs.roll_rad, ahrs.pitch_rad, ahrs.yaw_rad, a_ned)
                res = (f_mean[0] - exp[0], f_mean[1] - exp[1], f_mean[2] - exp[2])
                # the latest attitude lags the window means by half a window: in a
                # 45° turn that rotates ~1 m/s² into the residual (clean JSBSim
                # flights); the slow check uses the attitude at the window's centre
                mid = nearest(self.buf.ahrs_hist, 0.5 * (t[0] + t[-1]))
                if mid is not None and abs(mid[0] - 0.5 * (t[0] + t[-1])) <= 0.3:
                    exp_c = body_from_ned(*mid[1], a_ned)
                    centred = (f_mean[0] - exp_c[0], f_mean[1] - exp_c[1], f_mean[2] - exp_c[2])
        return res, centred


def _mean3(rows) -> tuple:
    """Per-component mean of 3-vectors: the rows summed in order, then divided by
    their count (what ``np.mean(np.array(rows), axis=0)`` does, bit for bit)."""
    x = y = z = 0.0
    for a, b, c in rows:
        x += a
        y += b
        z += c
    n = len(rows)
    return x / n, y / n, z / n


def _window_mean3(hist, t0: float, t1: float):
    """(``_mean3(window(hist, t0, t1))``, the window's length) in one pass over the
    deque (the same rows in the same order, newest first; no list of them)."""
    x = y = z = 0.0
    n = 0
    for ts, v in reversed(hist):
        if ts < t0:
            break
        if ts <= t1:
            a, b, c = v
            x += a
            y += b
            z += c
            n += 1
    if n == 0:
        return None, 0
    return (x / n, y / n, z / n), n


class AccelBiasVsGps(CrossCheck):
    """The ``accel~gps`` residual averaged over several seconds (``filter_tau_s``
    4 s): turbulence and GPS-velocity noise average out, a bias does not, so a
    2 m/s² accelerometer bias - below 5σ of the 1 s check - is seen (issue 14)."""

    name, sources, unit = "accel~gps.slow", ("accel", "gps", "ahrs"), "m/s²"

    def __init__(self, fast: AccelVsGps, spec: ResidualSpec):
        super().__init__()
        self.fast = fast
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if self.fast.last_time != now:
            return self.hold(now)
        st = self.residual.update(now, self.fast.centred_residual,
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class ImuPairHalf(CrossCheck):
    """Primary − second IMU, accelerometer or gyro half (where the autopilot sends
    two IMUs). The halves are separate sources: a gyro-only fault in the second IMU
    must not be exonerated by its healthy accelerometer."""

    def __init__(self, buffers: SampleBuffers, part: str, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.part = part  # "accel" or "gyro"
        self.name = f"imu0~imu1.{part}"
        self.sources = (part, f"imu1_{part}")
        self.unit = "m/s²" if part == "accel" else "rad/s"
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> Optional[CheckStatus]:
        b = self.buf.imu1
        if b is None:
            return None  # no second IMU on this vehicle: the check does not exist
        res = None
        if now - b.time_s <= 0.5 and self.buf.accel_hist and self.buf.gyro_hist:
            if self.part == "accel":
                hist, other = self.buf.accel_hist, b.specific_force_m_s2
            else:
                hist, other = self.buf.gyro_hist, b.gyro_rad_s
            t, mine = nearest(hist, b.time_s)
            if abs(t - b.time_s) <= 0.03 and finite3(other):
                res = tuple(x - y for x, y in zip(mine, other))
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)

