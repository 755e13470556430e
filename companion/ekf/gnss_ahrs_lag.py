"""How late the receiver's fixes are stamped, from the AHRS while it is there (issue 13).

:mod:`.gnss_nav_lag` measures a fix's lateness against the autopilot's navigation
velocity (GLOBAL_POSITION_INT). A log or link without that message still has the
autopilot's attitude (ATTITUDE) until the AHRS is lost — the case the virtual
attitude exists for. With a known attitude the specific force gives the inertial
acceleration in the navigation frame (the navigation equation, eq. 1 of
:mod:`.gnss_gravity`; g^n has no horizontal part), so over a GNSS interval
[t₁, t₂] of a fix pair stamped late by ``L``

    (v_h(t₂) − v_h(t₁))/Δt = [∫_{t₁−L}^{t₂−L} C_b^n(t) f^b(t) dt]_h / Δt + noise     (1)

(C_b^n from the AHRS interpolated at the IMU times, the integral trapezoidal over
the IMU samples). For every candidate ``L`` on a grid 0 … ``gnss_nav_lag_max_s``
the residual of (1) is summed over all pairs, with one horizontal rotation R(δψ)
fitted to all of them — the AHRS heading may be biased by degrees (a compass-less
AHRS, the alfa_2hz ``rudder`` flight: 7°), and in a turn a heading bias δψ and a
lag look alike (both turn the acceleration), except that the lag's effect χ̇·L
changes sign with the turn direction while δψ does not; the fitted rotation keeps
a biased heading from posing as a lag. The rotation that minimises the weighted
residual is 2-D Wahba's problem, closed form:

    J(L) = S_ww + S_ff(L) − 2·√(A(L)² + B(L)²),                                  (2)
    A = Σ k·w·f,   B = Σ k·(w_E f_N − w_N f_E),   S_ww = Σ k‖w‖²,   S_ff = Σ k‖f‖²

with w the GNSS acceleration of the pair, f(L) the mean rotated specific force,
k = 1/σ_w² (the two fixes' speed accuracy over Δt), summed over every pair while the
AHRS is there, without forgetting: the lag is a constant of the receiver, and with a
memory the information of the turns would fade in a long straight leg before the
loss. The lag is the parabolic minimum of J, accepted only when it fits
significantly better than no lag at all:

    (J(0) − J_min) / (J_min / n) ≥ gnss_ahrs_lag_min_information                 (3)

(χ²-like: J_min/n the residual variance per pair), with four guards (issue 13,
review20b) that keep noise from posing as a lag and one bad fix from hiding it:

* **Noise power removed from S_ff** (derived here). The mean of the specific force
  over [t₁−L, t₂−L] is read from the trapezoidal cumulative integral interpolated
  linearly at both ends, i.e. f(L) = Σ_j c_j(L) f_j / Δt with c_j half the overlap of
  the interval with each of sample j's two segments. White accelerometer noise of
  σ_f per axis therefore adds E‖f_noise(L)‖² = 2 σ_f² Σ_j c_j(L)²/Δt² to S_ff — a
  quantity that depends on where the ends fall between IMU samples: largest when they
  fall on samples, so off-grid candidates looked better under vibration (review20b:
  hover with vibration accepted a lag in every run; lag-free turns with 1 m/s² noise
  0.045 s). Each pair's S_ff(L) is taken with that expectation subtracted. σ_f comes
  from the IMU itself, the median of the squared second differences of successive
  samples of the body x and y axes (var(f_{k+1} − 2f_k + f_{k−1}) = 6σ_f² for white
  noise; a median because a manoeuvre's change is not noise; 0.4549 the median of χ²₁;
  not z: its vibration differs and it is mostly vertical). The cross terms A, B
  have no noise bias (w and the IMU noise are independent).
* **Quiet pairs skipped**: a pair whose GNSS acceleration and whose mean specific
  force over the whole window [t₁ − L_max, t₂] (not f(0): a choice by f(0) would
  favour L ≠ 0) are both within 3σ of their noise carries no lag information and only
  adds noise to J: not scored, counted (``quiet``).
* **Outliers rejected**: a pair whose residual r² = k‖w − R(δψ) f(L̂)‖² at the current
  best fit exceeds 5σ of a robust running scale (the median of the last
  ``SCALE_WINDOW`` residuals over 2 ln 2, the median of χ²₂, each weighted by its k so
  that pairs with a large reported speed accuracy do not pull it down; the reported speed
  accuracy alone until ``SCALE_WARMUP`` are in) is not scored, counted
  (``outliers``); the scale takes it clipped at the threshold, so a real change of the
  residual level widens the scale instead of rejecting every later pair. One GPS
  velocity spike otherwise stayed in J_min for good (review20b: +5 m/s on one fix
  switched the lag off for the whole flight).
* **Effective number of pairs** n = (Σk)²/Σk² (not the count: pairs with a large
  reported speed accuracy add nothing to J), at least ``gnss_ahrs_lag_min_pairs``
  before anything is accepted (a lag was accepted on 1 pair and frozen by an early
  AHRS loss).
* **A paired test against no lag**: statistic (3) is not calibrated when the
  candidates' noise differs (each window end sees other IMU samples, so J(L) − J(0)
  has a noise of its own growing as √n, and the null value of (3) grows with n). Per
  pair δ(L) = k(r²(L) − r²(0)), r² at the fit of its time (the noise power removed),
  is summed with its square; the best lag must also improve on no lag by
  ``MIN_IMPROVEMENT_Z`` standard errors of the mean δ.

Measured (docs/ekf.md "GNSS lag without GLOBAL_POSITION_INT", "Hardening the
AHRS-based lag"): the real 10 Hz tlog 0.122 s relative to the IMU clock (its GPS_RAW_INT is 0.16 s late against
GLOBAL_POSITION_INT, which is itself 0.02-0.06 s ahead of the IMU-integrated
velocity), the ten alfa_2hz flights none accepted (their best fit is at or below
0), JSBSim's receiver (``latency_s`` 0.15 s, GLOBAL_POSITION_INT removed) 0.150 s.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from typing import Deque, Optional, Sequence, Tuple

import numpy as np

from .gnss_lag import parabolic_minimum
from .gnss_nav_lag import NAV_LAG_STEP_S
from .row_deque import RowDeque

#: an IMU or attitude gap longer than this inside an interval: the pair is not used, s
MAX_GAP_S = 1.0
#: GNSS intervals outside this are not used (a missed fix doubles Δt: fine), s
MIN_DT_S, MAX_DT_S = 0.05, 1.5
#: the residual variance's floor per pair (χ² units): a noise-free flight stays finite
RESIDUAL_FLOOR = 1e-6
#: a pair is quiet when ‖w‖ and the window's mean ‖f‖ are both within this many σ
QUIET_SIGMAS = 3.0
#: a pair whose residual exceeds this many σ of the running scale is an outlier
OUTLIER_SIGMAS = 5.0
#: residuals the running scale is the median of; before SCALE_WARMUP, σ = the reported accuracy
SCALE_WINDOW, SCALE_WARMUP = 200, 20
#: squared IMU second differences σ_f is the median of (body x and y: 2 per sample)
NOISE_WINDOW = 2000
#: the best lag's per-pair improvement over no lag, in standard errors, to be accepted
MIN_IMPROVEMENT_Z = 3.0
#: medians of χ²₁ (σ_f from second differences) and χ²₂ (2-D residuals)
MEDIAN_CHI2_1, MEDIAN_CHI2_2 = 0.4549364, 2.0 * math.log(2.0)


class AhrsFixLag:
    """The receiver fixes' lateness against the AHRS-rotated specific force, eq. (1-3)."""

    def __init__(self, lags: Sequence[float], min_information: float, sigma_v_m_s: float,
                 min_pairs: float = 30.0) -> None:
        self.lags = np.asarray(lags, float)
        self._lag_max = float(self.lags.max())
        self.min_information = min_information
        self.min_pairs = min_pairs
        self.sigma_v = sigma_v_m_s
        #: False while the health monitor holds the AHRS failed: no attitude is taken
        self.ahrs_usable = True
        self._att = RowDeque(4)   # (t, roll, pitch, yaw unwrapped)
        self._imu = RowDeque(4)   # (t, f_x, f_y, f_z) body
        self._fixes: Deque[Tuple[float, float, float, float]] = deque()  # (t, v_N, v_E, σ_v)
        self._previous: Optional[Tuple[float, float, float, float]] = None
        n = self.lags.size
        self._a = np.zeros(n)
        self._b = np.zeros(n)
        self._sff = np.zeros(n)
        self._sww = 0.0
        self._k_sum = self._k2_sum = 0.0
        self._d1 = np.zeros(n)   # Σ δ(L), δ = k(r²(L) − r²(0)) per pair at its time's fit
        self._d2 = np.zeros(n)   # Σ δ(L)²
        #: the best lag's improvement over no lag in standard errors of the per-pair δ
        self.z = 0.0
        self._d2f = array("d", bytes(8 * NOISE_WINDOW))  # squared 2nd differences, body x, y
        self._d2f_n = 0                        # how many went in (the ring's write index mod size)
        self._tail: Tuple[float, ...] = ()     # (t, f_x, f_y) of the last two samples
        self._residuals = _Ring(SCALE_WINDOW, 2)  # (r², k)
        #: pairs scored; skipped as quiet (no excitation); rejected as outliers
        self.pairs = self.quiet = self.outliers = 0
        #: effective number of scored pairs (Σk)²/Σk²
        self.n_eff = 0.0
        self.lag_s: Optional[float] = None
        self.information = 0.0

    @classmethod
    def from_config(cls, config) -> "AhrsFixLag":
        n = int(round(config.gnss_nav_lag_max_s / NAV_LAG_STEP_S))
        return cls([i * NAV_LAG_STEP_S for i in range(n + 1)],
                   config.gnss_ahrs_lag_min_information, config.gnss_r_vel_m_s,
                   config.gnss_ahrs_lag_min_pairs)

    # ---------------------------------------------------------------- inputs
    def add_attitude(self, time_s: float, roll: float, pitch: float, yaw: float) -> None:
        """The autopilot's attitude (ATTITUDE), its own time; ignored while it is failed."""
        if not (self.ahrs_usable and math.isfinite(time_s) and math.isfinite(roll)
                and math.isfinite(pitch) and math.isfinite(yaw)):
            return
        att = self._att
        if att and time_s <= att.last():
            if time_s < att.last() - MAX_GAP_S:  # clock restarted: start over
                att.clear()
                self._imu.clear()
            else:
                return
        if att:  # unwrap the heading against the previous sample (linear interpolation)
            prev = att.last(3)
            yaw = prev + math.remainder(yaw - prev, 2.0 * math.pi)
        att.append((time_s, roll, pitch, yaw))
        self._trim(att, time_s)
        self._drain()

    def add_imu(self, time_s: float, f_body: Sequence[float]) -> None:
        """One primary IMU sample's specific force, body FRD."""
        imu = self._imu
        if imu and time_s <= imu.last():
            if time_s < imu.last() - MAX_GAP_S:
                imu.clear()
            else:
                return
        tail, fx, fy = self._tail, f_body[0], f_body[1]
        if len(tail) == 6 and 0.0 < time_s - tail[0] <= MAX_GAP_S:
            # body x, y: the horizontal plane's noise (vibration is anisotropic)
            for d2 in (fx - 2.0 * tail[4] + tail[1], fy - 2.0 * tail[5] + tail[2]):
                if math.isfinite(d2):  # a plain array: this runs at the IMU rate
                    self._d2f[self._d2f_n % NOISE_WINDOW] = d2 * d2
                    self._d2f_n += 1
        self._tail = tail[-3:] + (time_s, fx, fy)
        imu.append((time_s, f_body[0], f_body[1], f_body[2]))
        self._trim(imu, time_s)

    def add_fix(self, time_s: float, vn: float, ve: float, sigma_v: Optional[float]) -> None:
        """A receiver velocity with its stamp; its pair is scored once the AHRS and
        the IMU cover it."""
        if not (math.isfinite(time_s) and math.isfinite(vn) and math.isfinite(ve)):
            return
        if self._fixes and time_s <= self._fixes[-1][0]:
            if time_s >= self._fixes[-1][0] - MAX_GAP_S:
                return  # repeated or slightly out of order
            self._fixes.clear()  # the clock restarted
        s = sigma_v if sigma_v is not None and sigma_v > 0.0 else self.sigma_v
        self._fixes.append((time_s, vn, ve, s))
        while self._fixes and self._fixes[0][0] < time_s - 2.0 * MAX_DT_S:
            self._fixes.popleft()  # no AHRS comes for these (lost): frozen
        self._drain()

    def _trim(self, rows: RowDeque, time_s: float) -> None:
        keep = time_s - self._lag_max - 2.0 * MAX_DT_S - MAX_GAP_S
        while len(rows) > 2 and rows.second() < keep:
            rows.popleft()

    def _drain(self) -> None:
        att, imu, fixes = self._att, self._imu, self._fixes
        while fixes and att and imu and fixes[0][0] <= min(att.last(), imu.last()):
            cur = fixes.popleft()
            prev, self._previous = self._previous, cur
            if prev is not None and MIN_DT_S <= cur[0] - prev[0] <= MAX_DT_S:
                self._score(prev, cur)

    # --------------------------------------------------------------- eq. (1-3)
    def _score(self, prev, cur) -> None:
        t0, t1 = prev[0] - self._lag_max, cur[0]
        imu, att = self._imu.array, self._att.array
        if imu[0, 0] > t0 or att[0, 0] > t0:
            return
        lo = max(int(np.searchsorted(imu[:, 0], t0, side="right")) - 1, 0)
        hi = int(np.searchsorted(imu[:, 0], t1, side="left")) + 1
        rows = imu[lo:hi]
        ti = rows[:, 0]
        a_lo = max(int(np.searchsorted(att[:, 0], t0, side="right")) - 1, 0)
        ta = att[a_lo:, 0]
        ta = ta[ta <= t1 + MAX_GAP_S]  # (one row only: the AHRS stalled over the window)
        if (ti.size < 2 or np.max(np.diff(ti)) > MAX_GAP_S or ta.size < 2
                or np.max(np.diff(ta)) > MAX_GAP_S):
            return
        f_ned = _rotate_horizontal(rows[:, 1:4], np.interp(ti, att[:, 0], att[:, 1]),
                                   np.interp(ti, att[:, 0], att[:, 2]),
                                   np.interp(ti, att[:, 0], att[:, 3]))
        cum = np.zeros((ti.size, 2))
        np.cumsum(0.5 * (f_ned[1:] + f_ned[:-1]) * np.diff(ti)[:, None], axis=0, out=cum[1:])
        dt = cur[0] - prev[0]
        ends = np.concatenate((prev[0] - self.lags, cur[0] - self.lags))
        big = np.column_stack((np.interp(ends, ti, cum[:, 0]), np.interp(ends, ti, cum[:, 1])))
        n = self.lags.size
        f = (big[n:] - big[:n]) / dt                          # lags × 2
        w = np.array(((cur[1] - prev[1]) / dt, (cur[2] - prev[2]) / dt))
        var_w = (prev[3] ** 2 + cur[3] ** 2) / (dt * dt)      # per axis
        k = 1.0 / var_w
        var_f = self.accel_noise_var()
        gain = _interpolation_gain(ti, ends[:n], ends[n:]) / (dt * dt)  # Σc²/Δt² per lag
        # the whole window's mean force: its noise is common to every candidate
        span = cur[0] - prev[0] + self._lag_max
        f_all = (big[n] - big[n - 1]) / span
        var_all = var_f * float(_interpolation_gain(ti, ends[n - 1:n], ends[n:n + 1])[0]) / span ** 2
        q2 = QUIET_SIGMAS * QUIET_SIGMAS
        if float(w @ w) <= q2 * 2.0 * var_w and float(f_all @ f_all) <= q2 * 2.0 * var_all:
            self.quiet += 1
            return
        if self._is_outlier(k, w, f):
            self.outliers += 1
            return
        dot = w[0] * f[:, 0] + w[1] * f[:, 1]
        cross = w[1] * f[:, 0] - w[0] * f[:, 1]
        sff = np.einsum("ij,ij->i", f, f) - 2.0 * var_f * gain
        psi = np.arctan2(self._b, self._a) if self.pairs else np.zeros_like(dot)
        r2 = sff - 2.0 * (np.cos(psi) * dot + np.sin(psi) * cross)
        delta = k * (r2 - r2[0])
        self._d1 += delta
        self._d2 += delta * delta
        self._a += k * dot
        self._b += k * cross
        self._sff += k * sff
        self._sww += k * float(w @ w)
        self._k_sum += k
        self._k2_sum += k * k
        self.pairs += 1
        self._decide()

    def accel_noise_var(self) -> float:
        """σ_f² per horizontal axis from the IMU's squared second differences (median / (6·0.4549))."""
        if self._d2f_n < 20:
            return 0.0
        held = np.frombuffer(self._d2f, float)[:min(self._d2f_n, NOISE_WINDOW)]
        return float(np.median(held)) / (6.0 * MEDIAN_CHI2_1)

    def _is_outlier(self, k: float, w: np.ndarray, f: np.ndarray) -> bool:
        """Residual at the current best fit beyond OUTLIER_SIGMAS of the running scale;
        the scale takes every residual clipped at the threshold."""
        if self.pairs:
            i = int(np.argmin(self.cost()))
            psi = math.atan2(self._b[i], self._a[i])
        else:
            i, psi = 0, 0.0
        c, s = math.cos(psi), math.sin(psi)
        rotated = np.array((c * f[i, 0] - s * f[i, 1], s * f[i, 0] + c * f[i, 1]))
        r2 = k * float(np.sum((w - rotated) ** 2))
        res = self._residuals
        scale = _weighted_median(res.rows()) / MEDIAN_CHI2_2 if len(res) >= SCALE_WARMUP else 1.0
        limit = OUTLIER_SIGMAS * OUTLIER_SIGMAS * max(scale, RESIDUAL_FLOOR)
        res.append((min(r2, limit), k))
        return r2 > limit

    def cost(self) -> np.ndarray:
        """J(L) of eq. (2) over the grid (the rotation fitted per candidate)."""
        return self._sww + self._sff - 2.0 * np.hypot(self._a, self._b)

    def heading_offset_rad(self) -> float:
        """The fitted rotation δψ at the best candidate (the AHRS heading's bias
        against the GNSS acceleration, diagnostics)."""
        i = int(np.argmin(self.cost()))
        return math.atan2(self._b[i], self._a[i])

    def _decide(self) -> None:
        cost = self.cost()
        i = int(np.argmin(cost))
        self.n_eff = self._k_sum * self._k_sum / self._k2_sum
        floor = max(float(cost[i]), RESIDUAL_FLOOR * self.n_eff)
        self.information = float((cost[0] - cost[i]) / (floor / self.n_eff))
        m = self.pairs
        spread = max(self._d2[i] - self._d1[i] ** 2 / m, 0.0) * m / max(m - 1, 1)
        self.z = float(-self._d1[i] / math.sqrt(spread)) if spread > 0.0 else 0.0
        accepted = (i > 0 and self.n_eff >= self.min_pairs and self.z >= MIN_IMPROVEMENT_Z
                    and self.information >= self.min_information)
        self.lag_s = parabolic_minimum(self.lags, cost) if accepted else None


def _rotate_horizontal(f_body: np.ndarray, roll: np.ndarray, pitch: np.ndarray,
                       yaw: np.ndarray) -> np.ndarray:
    """The north and east rows of C_b^n (thesis eq. 14) times f^b, for every sample."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    fx, fy, fz = f_body[:, 0], f_body[:, 1], f_body[:, 2]
    north = cp * cy * fx + (-cr * sy + sr * sp * cy) * fy + (sr * sy + cr * sp * cy) * fz
    east = cp * sy * fx + (cr * cy + sr * sp * sy) * fy + (-sr * cy + cr * sp * sy) * fz
    return np.column_stack((north, east))


def _interpolation_gain(t: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Σ_j c_j² for the integral over [lo, hi] read from the trapezoidal cumulative
    integral interpolated linearly at both ends: c_j is half the overlap of the
    interval with each of sample j's two segments (one value per interval)."""
    overlap = np.clip(np.minimum(hi[:, None], t[None, 1:]) - np.maximum(lo[:, None], t[None, :-1]),
                      0.0, None)
    c = np.zeros((lo.size, t.size))
    c[:, :-1] += 0.5 * overlap
    c[:, 1:] += 0.5 * overlap
    return np.einsum("ij,ij->i", c, c)


class _Ring:
    """The last ``size`` rows of a fixed width, in a preallocated array."""

    def __init__(self, size: int, width: int) -> None:
        self._buf = np.zeros((size, width))
        self._n = self._i = 0

    def __len__(self) -> int:
        return self._n

    def append(self, row: Tuple[float, ...]) -> None:
        self._buf[self._i] = row
        self._i = (self._i + 1) % self._buf.shape[0]
        self._n = min(self._n + 1, self._buf.shape[0])

    def rows(self) -> np.ndarray:
        """The rows held (in no particular order)."""
        return self._buf[:self._n]


def _weighted_median(arr: np.ndarray) -> float:
    """The median of the first column weighted by the second."""
    order = np.argsort(arr[:, 0])
    cum = np.cumsum(arr[order, 1])
    return float(arr[order[int(np.searchsorted(cum, 0.5 * cum[-1]))], 0])
