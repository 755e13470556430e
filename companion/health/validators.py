"""Per-signal validators: one job per signal, time passed in (never read from a clock).

In the spirit of PX4's ``DataValidator`` (``put(timestamp, value, error_count)`` in,
``confidence(timestamp)`` in [0, 1] plus named error flags out), with differences
that matter for replay and for irregular MAVLink streams:

* the timeout adapts to the stream's own rate: ``timeout = clamp(k · median(dt))``,
  so a 2.5 Hz ATTITUDE stream and a 50 Hz IMU stream share one spec;
* "stuck" needs both a count of identical samples *and* a minimum hold time, and can
  be gated off while the value rests near zero (airspeed on the ground);
* the noise level is a running RMS-equivalent of the high-passed signal, compared
  against a baseline the validator learns while the signal is healthy (PX4 keeps the
  RMS but does not judge it). The high-pass is the second difference
  ``x[k] − 2x[k−1] + x[k−2]`` (for white noise of std σ its std is √6·σ, so dividing
  by √6 gives σ back), which cancels constant rates: a first-order high-pass let
  every turn entry through and flagged clean manoeuvring flights as noisy. The
  "running RMS" is a running *median* of |Δ²x| over ``noise_window`` samples
  (median(|n|) = 0.674σ for Gaussian noise, same scale for the baseline, so the
  ratio is unaffected), so a short manoeuvre transient cannot raise it;
* error density as PX4: +1 per bad sample (non-finite, out of range), −1 per good
  one, capped at the window; confidence = 1 − density / window.

A single bad sample (one corrupted frame) only raises the error density; a hard
NON_FINITE / OUT_OF_RANGE finding needs ``bad_run`` consecutive bad samples.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from statistics import median
from typing import Deque, Optional, Sequence, Tuple

_SQRT6 = math.sqrt(6.0)

NO_DATA = "no_data"
TIMEOUT = "timeout"
STALE = "stuck"
NON_FINITE = "non_finite"
OUT_OF_RANGE = "out_of_range"
HIGH_NOISE = "high_noise"
HIGH_ERRDENSITY = "high_error_density"

#: flags that fail a sensor at once (hard failures); the rest need persistence
HARD_FLAGS = frozenset({TIMEOUT, STALE, NON_FINITE, OUT_OF_RANGE})
SOFT_FLAGS = frozenset({HIGH_NOISE, HIGH_ERRDENSITY})


@dataclass(frozen=True)
class ValidatorSpec:
    """How one signal is judged. Units are those of the signal's values."""

    #: timeout = clamp(timeout_factor · median sample interval, min, max)
    timeout_factor: float = 4.0
    min_timeout_s: float = 0.3
    max_timeout_s: float = 1.2
    #: slow streams: the timeout is at least interval_factor × the median interval
    #: and quantile_factor × the 90th percentile interval, up to cap_timeout_s
    interval_factor: float = 2.0
    quantile_factor: float = 1.5
    cap_timeout_s: float = 5.0
    #: stuck: this many consecutive repeats (identical to the previous sample) ...
    stuck_repeats: int = 3
    #: ... held at least this long (and stuck_run_factor × the longest recent run
    #: of repeats that ended by itself: sample-and-hold streams)
    stuck_min_s: float = 0.3
    stuck_run_factor: float = 3.0
    #: two samples are "identical" when every component differs by <= this
    stuck_eps: float = 0.0
    #: a repeat only counts while max |value| >= this (a resting zero is not stuck)
    stuck_min_abs: float = 0.0
    #: physical range: one bound for every component, or a tuple of per-component
    #: bounds (None = unbounded)
    low: Optional[object] = None
    high: Optional[object] = None
    #: range of the vector norm (None = unchecked)
    norm_low: Optional[float] = None
    norm_high: Optional[float] = None
    #: noise: flagged when RMS(high-passed) > noise_ratio · baseline and > noise_floor
    noise_ratio: float = 4.0
    noise_floor: float = 0.0
    #: samples in the running median of the high-passed signal
    noise_window: int = 25
    baseline_tau_s: float = 60.0
    #: signal time before the noise baseline is trusted
    noise_warmup_s: float = 15.0
    errdensity_window: int = 20
    #: consecutive bad samples before NON_FINITE / OUT_OF_RANGE becomes a hard finding
    bad_run: int = 2


@dataclass(frozen=True)
class ValidatorResult:
    """Confidence and flags of one signal at one time."""

    confidence: float
    flags: Tuple[str, ...]
    noise_rms: Optional[float] = None
    noise_baseline: Optional[float] = None

    @property
    def hard(self) -> Tuple[str, ...]:
        return tuple(f for f in self.flags if f in HARD_FLAGS)

    @property
    def soft(self) -> Tuple[str, ...]:
        return tuple(f for f in self.flags if f in SOFT_FLAGS)


class SignalValidator:
    """Validates one (vector) signal from one stream."""

    def __init__(self, name: str, spec: ValidatorSpec = ValidatorSpec()):
        self.name = name
        self.spec = spec
        self.samples = 0
        self.errors = 0
        self.late = 0
        self._time_last: Optional[float] = None
        self._time_first_good: Optional[float] = None
        self._intervals: Deque[float] = deque(maxlen=41)
        self._value: Optional[Tuple[float, ...]] = None
        self._repeats = 0
        self._repeat_since: Optional[float] = None
        #: how long recent runs of identical values lasted before the value changed:
        #: a sensor sampled-and-held inside a faster message (a PX4 baro inside
        #: sensor_combined) repeats by design, and only a much longer run is stuck
        self._runs: Deque[float] = deque(maxlen=20)
        self._bad_run = 0
        self._last_bad_flag: Optional[str] = None
        self._density = 0
        self._recent: Deque[tuple] = deque(maxlen=3)
        self._d2: Deque[float] = deque(maxlen=spec.noise_window)
        self._ms: Optional[float] = None  # squared noise statistic
        self._baseline_ms: Optional[float] = None
        self._time_good_last: Optional[float] = None
        #: timeout_s() memo, cleared whenever _intervals changes (asked every epoch)
        self._timeout: Optional[float] = None

    # -- input -------------------------------------------------------------------
    def put(self, time_s: float, values: Sequence[Optional[float]], stuck_gate: bool = True,
            range_values: Optional[Sequence[Optional[float]]] = None) -> None:
        """One sample at ``time_s`` (autopilot clock). ``None`` components count as
        non-finite: the message claimed the field and delivered nothing usable.
        ``stuck_gate=False`` says a repeat is expected now (a GPS at rest).
        ``range_values``: the values as sent, when ``values`` is a derived form
        (the AHRS's unwrapped yaw, whose noise is judged but whose range is not)."""
        self.samples += 1
        if self._time_last is not None:
            dt = time_s - self._time_last
            if dt < 0.0:
                # late or out-of-order (the time base makes reboots monotonic):
                # counted, never moves this signal's clock back
                self.late += 1
                return
            if 0.0 < dt < 10.0:
                self._intervals.append(dt)
                self._timeout = None
            elif dt >= 10.0:
                self._reset_stats()  # long gap: the statistics start again
        self._time_last = time_s
        vals = tuple(float(v) if v is not None else math.nan for v in values)
        bad = self._classify(vals if range_values is None else
                             tuple(float(v) if v is not None else math.nan for v in range_values))
        if bad is not None:
            self.errors += 1
            self._bad_run += 1
            self._last_bad_flag = bad
            self._density = min(self._density + 1, self.spec.errdensity_window)
            return
        self._bad_run = 0
        if self._density > 0:
            self._density -= 1
        if self._time_first_good is None:
            self._time_first_good = time_s
        self._update_stuck(time_s, vals, stuck_gate)
        self._update_noise(time_s, vals)
        self._time_good_last = time_s

    def _classify(self, vals) -> Optional[str]:
        s = self.spec
        if not all(math.isfinite(v) for v in vals):
            return NON_FINITE
        if s.low is not None and any(v < lo for v, lo in zip(vals, _bounds(s.low, vals))
                                     if lo is not None):
            return OUT_OF_RANGE
        if s.high is not None and any(v > hi for v, hi in zip(vals, _bounds(s.high, vals))
                                      if hi is not None):
            return OUT_OF_RANGE
        if s.norm_low is not None or s.norm_high is not None:
            norm = math.sqrt(sum(v * v for v in vals))
            if (s.norm_low is not None and norm < s.norm_low) or \
                    (s.norm_high is not None and norm > s.norm_high):
                return OUT_OF_RANGE
        return None

    @property
    def repeats(self) -> int:
        return self._repeats

    def _update_stuck(self, time_s: float, vals, gate: bool = True) -> None:
        s = self.spec
        prev = self._value
        self._value = vals
        same = bool(vals) and prev is not None and len(prev) == len(vals) and \
            all(abs(a - b) <= s.stuck_eps for a, b in zip(prev, vals))
        if same and gate and max(abs(v) for v in vals) >= s.stuck_min_abs:
            if self._repeats == 0:
                self._repeat_since = self._time_good_last
            self._repeats += 1
        else:
            if self._repeats and self._repeat_since is not None and self._time_good_last is not None:
                self._runs.append(self._time_good_last - self._repeat_since)
            self._repeats = 0
            self._repeat_since = None

    def stuck_hold_s(self) -> float:
        """Hold time that makes a run of identical values "stuck": ``stuck_min_s``,
        or ``stuck_run_factor`` × the longest recent run that ended by itself."""
        longest = max(self._runs) if self._runs else 0.0
        return max(self.spec.stuck_min_s, self.spec.stuck_run_factor * longest)

    def _update_noise(self, time_s: float, vals) -> None:
        """Noise statistic: median over ``noise_window`` samples of the summed
        |second difference| (a high-pass that removes constant rates, so turns and
        climbs barely register), learned baseline (EWMA, frozen while flagged)."""
        s = self.spec
        if not vals or not math.isfinite(s.noise_ratio):
            return
        hist = self._recent
        hist.append(vals)
        if len(hist) < 3:
            return
        a, b, c = hist[-3], hist[-2], hist[-1]
        d2 = sum(abs(x - 2.0 * y + z) for x, y, z in zip(a, b, c)) / _SQRT6
        win = self._d2
        win.append(d2)
        n = len(win)
        if n < max(5, win.maxlen // 2):
            return
        # statistics.median, inlined (runs on every sample of every stream)
        ordered = sorted(win)
        i = n // 2
        stat = ordered[i] if n % 2 == 1 else (ordered[i - 1] + ordered[i]) / 2
        self._ms = stat * stat
        dt = 0.0 if self._time_good_last is None else min(max(time_s - self._time_good_last, 1e-3), 1.0)
        if not self._noise_flag():
            a_b = dt / (s.baseline_tau_s + dt)
            if self._baseline_ms is None:
                self._baseline_ms = self._ms
            else:
                self._baseline_ms += a_b * (self._ms - self._baseline_ms)

    def _noise_flag(self) -> bool:
        s = self.spec
        if self._ms is None or self._baseline_ms is None or self._time_first_good is None \
                or self._time_good_last is None:
            return False
        if self._time_good_last - self._time_first_good < s.noise_warmup_s:
            return False
        rms = math.sqrt(self._ms)
        return rms > s.noise_floor and rms > s.noise_ratio * math.sqrt(self._baseline_ms)

    def _reset_stats(self) -> None:
        self._intervals.clear()
        self._timeout = None
        self._value = None
        self._repeats = 0
        self._repeat_since = None
        self._recent.clear()
        self._d2.clear()
        self._ms = None
        self._time_first_good = None
        self._time_good_last = None

    # -- output ------------------------------------------------------------------
    def timeout_s(self) -> float:
        """Silence that counts as a lost stream: ``clamp(k · median dt, min, max)``,
        raised for slow or irregular streams to ``interval_factor`` × their median
        and ``quantile_factor`` × the 90th percentile of their recent intervals
        (a 1 Hz stream with 1.3 s gaps must not time out at 1.0 s; issue 14), never
        above ``cap_timeout_s``."""
        if self._timeout is None:
            s = self.spec
            if len(self._intervals) < 3:
                # the stream's rate is not known yet: lenient (a 1 Hz stream's
                # first gaps reach 1.3 s)
                self._timeout = min(2.0 * s.max_timeout_s, s.cap_timeout_s)
            else:
                ordered = sorted(self._intervals)
                med = median(ordered)
                p90 = ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))]
                base = min(max(s.timeout_factor * med, s.min_timeout_s), s.max_timeout_s)
                self._timeout = min(max(base, s.interval_factor * med, s.quantile_factor * p90),
                                    s.cap_timeout_s)
        return self._timeout

    def median_interval_s(self) -> Optional[float]:
        """Median sample interval of this stream (None before 3 intervals)."""
        return median(self._intervals) if len(self._intervals) >= 3 else None

    @property
    def has_data(self) -> bool:
        return self._time_last is not None

    @property
    def last_time_s(self) -> Optional[float]:
        return self._time_last

    def check(self, now_s: float) -> ValidatorResult:
        """Confidence and flags at ``now_s``."""
        s = self.spec
        if self._time_last is None:
            return ValidatorResult(0.0, (NO_DATA,))
        flags = []
        if now_s - self._time_last > self.timeout_s():
            flags.append(TIMEOUT)
        if self._repeats >= s.stuck_repeats and self._repeat_since is not None and \
                self._time_good_last - self._repeat_since >= self.stuck_hold_s():
            flags.append(STALE)
        if self._bad_run >= s.bad_run and self._last_bad_flag:
            flags.append(self._last_bad_flag)
        if self._density >= s.errdensity_window // 2:
            flags.append(HIGH_ERRDENSITY)
        if self._noise_flag():
            flags.append(HIGH_NOISE)
        if any(f in HARD_FLAGS for f in flags):
            confidence = 0.0
        else:
            confidence = 1.0 - self._density / s.errdensity_window
            if HIGH_NOISE in flags:
                confidence *= 0.5
        rms = math.sqrt(self._ms) if self._ms is not None else None
        base = math.sqrt(self._baseline_ms) if self._baseline_ms is not None else None
        return ValidatorResult(max(0.0, min(1.0, confidence)), tuple(flags), rms, base)


def _bounds(bound, vals):
    """One bound per component (a scalar applies to all)."""
    return bound if isinstance(bound, tuple) else (bound,) * len(vals)
