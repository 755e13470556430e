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
from bisect import bisect_left as _bisect_left, insort as _insort
from collections import deque
from statistics import median
from typing import Deque, Dict, List, Optional, Sequence, Tuple

# the flag names, the spec and the result live in validator_spec.py; re-exported
# here, where every caller has always imported them from
from .arrivals import ArrivalClock
from .validator_spec import (HARD_FLAGS, HIGH_ERRDENSITY, HIGH_NOISE, NO_DATA,  # noqa: F401
                             NON_FINITE, OUT_OF_RANGE, SOFT_FLAGS, STALE, TIMEOUT,
                             ValidatorResult, ValidatorSpec)

_SQRT6 = math.sqrt(6.0)
_NAN = math.nan
_isfinite = math.isfinite
_sqrt = math.sqrt


class SignalValidator:
    """Validates one (vector) signal from one stream.

    ``put`` only appends the sample to a pending list; the samples are processed
    in arrival order, each with its own time, the first time anything is asked
    (``check`` at the next epoch, or any counter/property): the same sequential
    maths as processing each on arrival, so every verdict names the same sample
    times, but one tight loop per epoch instead of several calls per sample
    (issue 15: the validators were a third of the health monitor's cost).
    """

    #: pending samples processed at once when nobody asks for this long
    MAX_PENDING = 512

    def __init__(self, name: str, spec: ValidatorSpec = ValidatorSpec()):
        self.name = name
        self.spec = spec
        self._samples = 0
        self._errors = 0
        self._late = 0
        self._pending: List[tuple] = []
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
        #: the finite values of ``_d2`` kept sorted (running median without a sort
        #: per sample) and how many NaNs ``_d2`` holds (then: sorted() as before)
        self._d2_sorted: List[float] = []
        self._d2_nan = 0
        self._ms: Optional[float] = None  # squared noise statistic
        self._baseline_ms: Optional[float] = None
        self._time_good_last: Optional[float] = None
        #: timeout_s() memo, cleared whenever _intervals changes (asked every epoch)
        self._timeout: Optional[float] = None
        #: when the stream was last heard from (arrivals.py): silence is counted from it
        self.arrivals = ArrivalClock()
        #: the shortest timeout_s() can ever return (below it, no need to ask)
        self._timeout_floor = min(spec.min_timeout_s, spec.max_timeout_s, spec.cap_timeout_s)
        #: per value count: (indices with a low bound, ... with a high bound,
        #: one scalar low or None, one scalar high or None)
        self._range_of: Dict[int, tuple] = {}
        s = spec
        lo_tuple, hi_tuple = isinstance(s.low, tuple), isinstance(s.high, tuple)
        #: the spec as _flush unpacks it (once per epoch per stream)
        self._consts = (
            s.stuck_eps, s.stuck_min_abs, s.stuck_eps == 0.0, _isfinite(s.noise_ratio),
            s.noise_floor, s.noise_ratio, s.noise_warmup_s, s.baseline_tau_s,
            s.errdensity_window, self._d2.maxlen, max(5, self._d2.maxlen // 2),
            self._intervals.maxlen, s.low if s.low is not None and not lo_tuple else None,
            s.high if s.high is not None and not hi_tuple else None,
            # classify() reduces to a finiteness test and one min/max per bound
            not lo_tuple and not hi_tuple and s.norm_low is None and s.norm_high is None)

    # -- input -------------------------------------------------------------------
    def put(self, time_s: float, values: Sequence[Optional[float]], stuck_gate: bool = True,
            range_values: Optional[Sequence[Optional[float]]] = None) -> None:
        """One sample at ``time_s`` (autopilot clock). ``None`` components count as
        non-finite: the message claimed the field and delivered nothing usable.
        ``stuck_gate=False`` says a repeat is expected now (a GPS at rest).
        ``range_values``: the values as sent, when ``values`` is a derived form
        (the AHRS's unwrapped yaw, whose noise is judged but whose range is not)."""
        pending = self._pending
        pending.append((time_s, values, stuck_gate, range_values))
        if len(pending) >= self.MAX_PENDING:
            self._flush()

    def heard(self, arrival_s: float) -> None:
        """The stream was alive at ``arrival_s`` (the receiver's newest autopilot time
        when a sample arrived): silence is counted from the later of this and the
        last sample's own time, so a GPS 300 ms behind the IMU is late, not silent."""
        self.arrivals.heard(arrival_s)
        if self.arrivals.changed:
            self._timeout = None

    @property
    def samples(self) -> int:
        self._flush()
        return self._samples

    @property
    def errors(self) -> int:
        self._flush()
        return self._errors

    @property
    def late(self) -> int:
        self._flush()
        return self._late

    def _ranges(self, n: int) -> tuple:
        """Range tests for an ``n``-component value (see ``_classify``)."""
        r = self._range_of.get(n)
        if r is None:
            s = self.spec
            lows = tuple((i, lo) for i, lo in enumerate(_bounds(s.low, n)) if lo is not None) \
                if s.low is not None else ()
            highs = tuple((i, hi) for i, hi in enumerate(_bounds(s.high, n)) if hi is not None) \
                if s.high is not None else ()
            lo1 = s.low if s.low is not None and not isinstance(s.low, tuple) else None
            hi1 = s.high if s.high is not None and not isinstance(s.high, tuple) else None
            r = self._range_of[n] = (lows, highs, lo1, hi1)
        return r

    def _classify(self, vals) -> Optional[str]:
        """NON_FINITE, OUT_OF_RANGE or None for one sample's (float) values."""
        for v in vals:
            if not _isfinite(v):
                return NON_FINITE
        s = self.spec
        lows, highs, lo1, hi1 = self._ranges(len(vals))
        if vals:
            # one scalar bound for every component: min/max (the values are finite)
            if lo1 is not None:
                if min(vals) < lo1:
                    return OUT_OF_RANGE
            else:
                for i, lo in lows:
                    if vals[i] < lo:
                        return OUT_OF_RANGE
            if hi1 is not None:
                if max(vals) > hi1:
                    return OUT_OF_RANGE
            else:
                for i, hi in highs:
                    if vals[i] > hi:
                        return OUT_OF_RANGE
        if s.norm_low is not None or s.norm_high is not None:
            norm = _sqrt(sum([v * v for v in vals]))
            if (s.norm_low is not None and norm < s.norm_low) or \
                    (s.norm_high is not None and norm > s.norm_high):
                return OUT_OF_RANGE
        return None

    def _flush(self) -> None:
        """Process the pending samples in order (what ``put`` did per sample before:
        intervals, classification, error density, stuck runs, noise statistic)."""
        pending = self._pending
        if not pending:
            return
        self._pending = []
        (eps, min_abs, exact, noise_on, floor, ratio, warmup, tau_b, dens_max, win_max, win_min,
         i_max, lo1, hi1, simple) = self._consts
        intervals, runs = self._intervals, self._runs
        recent, win, srt = self._recent, self._d2, self._d2_sorted
        classify = self._classify
        time_last, tfg, tgl = self._time_last, self._time_first_good, self._time_good_last
        value, repeats, repeat_since = self._value, self._repeats, self._repeat_since
        bad_run, last_bad, density = self._bad_run, self._last_bad_flag, self._density
        ms, baseline, d2_nan = self._ms, self._baseline_ms, self._d2_nan
        errors, late = self._errors, self._late
        self._samples += len(pending)
        new_interval = False
        for t, values, gate, rv in pending:
            if time_last is not None:
                dt = t - time_last
                if dt < 0.0:
                    # late or out-of-order (the time base makes reboots monotonic):
                    # counted, never moves this signal's clock back
                    late += 1
                    continue
                if 0.0 < dt < 10.0:
                    intervals.append(dt)  # (sorted only when the timeout is asked)
                    new_interval = True
                elif dt >= 10.0:
                    # long gap: the statistics start again
                    intervals.clear()
                    new_interval = True
                    value, repeats, repeat_since = None, 0, None
                    recent.clear()
                    win.clear()
                    srt.clear()
                    d2_nan = 0
                    ms = tfg = tgl = None
            time_last = t
            try:
                vals = tuple(map(float, values))
            except (TypeError, ValueError):  # a None component: the field came without a value
                vals = _floats(values)
            cv = vals if rv is None else _floats(rv)
            if simple:  # classify() for one scalar bound (or none) and no norm
                bad = None
                for v in cv:
                    if not _isfinite(v):
                        bad = NON_FINITE
                        break
                else:
                    if cv and ((lo1 is not None and min(cv) < lo1) or
                               (hi1 is not None and max(cv) > hi1)):
                        bad = OUT_OF_RANGE
            else:
                bad = classify(cv)
            if bad is not None:
                errors += 1
                bad_run += 1
                last_bad = bad
                density = min(density + 1, dens_max)
                continue
            bad_run = 0
            if density > 0:
                density -= 1
            if tfg is None:
                tfg = t
            # -- stuck: runs of identical values
            prev = value
            value = vals
            if exact and rv is None:
                # finite values (classified above): a == b is |a - b| <= 0
                same = bool(vals) and prev == vals
            else:
                same = bool(vals) and prev is not None and len(prev) == len(vals)
                if same:
                    for a, b in zip(prev, vals):
                        if not abs(a - b) <= eps:
                            same = False
                            break
            if same and gate and max([abs(v) for v in vals]) >= min_abs:
                if repeats == 0:
                    repeat_since = tgl
                repeats += 1
            else:
                if repeats and repeat_since is not None and tgl is not None:
                    runs.append(tgl - repeat_since)
                repeats = 0
                repeat_since = None
            # -- noise: running median of the summed |second difference| (a
            # high-pass that removes constant rates, so turns and climbs barely
            # register); learned baseline (EWMA, frozen while flagged)
            if vals and noise_on:
                recent.append(vals)
                if len(recent) == 3:
                    a3, b3, c3 = recent
                    if len(vals) == 1 and len(a3) == 1 and len(b3) == 1:
                        d2 = abs(a3[0] - 2.0 * b3[0] + c3[0]) / _SQRT6
                    elif len(vals) == 3 and len(a3) == 3 and len(b3) == 3:
                        # sum() of three, in its order (0 + x == x exactly)
                        d2 = (abs(a3[0] - 2.0 * b3[0] + c3[0]) + abs(a3[1] - 2.0 * b3[1] + c3[1])
                              + abs(a3[2] - 2.0 * b3[2] + c3[2])) / _SQRT6
                    else:
                        d2 = sum([abs(x - 2.0 * y + z) for x, y, z in zip(a3, b3, c3)]) / _SQRT6
                    if len(win) == win_max:
                        old = win[0]
                        if old != old:
                            d2_nan -= 1
                        else:
                            del srt[_bisect_left(srt, old)]
                    win.append(d2)
                    if d2 != d2:
                        d2_nan += 1
                    else:
                        _insort(srt, d2)
                    n = len(win)
                    if n >= win_min:
                        ordered = srt if not d2_nan else sorted(win)
                        i = n // 2
                        stat = ordered[i] if n % 2 == 1 else (ordered[i - 1] + ordered[i]) / 2
                        ms = stat * stat
                        if tgl is None:
                            dt = 0.0
                        else:  # min(max(t - tgl, 1e-3), 1.0)
                            dt = t - tgl
                            dt = 1e-3 if dt < 1e-3 else (1.0 if dt > 1.0 else dt)
                        flagged = False
                        if baseline is not None and tgl is not None and tgl - tfg >= warmup:
                            rms = _sqrt(ms)
                            flagged = rms > floor and rms > ratio * _sqrt(baseline)
                        if not flagged:
                            if baseline is None:
                                baseline = ms
                            else:
                                baseline += dt / (tau_b + dt) * (ms - baseline)
            tgl = t
        if new_interval:
            self._timeout = None
        self._time_last, self._time_first_good, self._time_good_last = time_last, tfg, tgl
        self._value, self._repeats, self._repeat_since = value, repeats, repeat_since
        self._bad_run, self._last_bad_flag, self._density = bad_run, last_bad, density
        self._ms, self._baseline_ms, self._d2_nan = ms, baseline, d2_nan
        self._errors, self._late = errors, late

    @property
    def repeats(self) -> int:
        self._flush()
        return self._repeats

    def stuck_hold_s(self) -> float:
        """Hold time that makes a run of identical values "stuck": ``stuck_min_s``,
        or ``stuck_run_factor`` × the longest recent run that ended by itself."""
        self._flush()
        longest = max(self._runs) if self._runs else 0.0
        return max(self.spec.stuck_min_s, self.spec.stuck_run_factor * longest)

    def _noise_flag(self) -> bool:
        s = self.spec
        if self._ms is None or self._baseline_ms is None or self._time_first_good is None \
                or self._time_good_last is None:
            return False
        if self._time_good_last - self._time_first_good < s.noise_warmup_s:
            return False
        rms = _sqrt(self._ms)
        return rms > s.noise_floor and rms > s.noise_ratio * _sqrt(self._baseline_ms)

    # -- output ------------------------------------------------------------------
    def timeout_s(self) -> float:
        """Silence that counts as a lost stream: ``clamp(k · median dt, min, max)``,
        raised for slow or irregular streams to ``interval_factor`` × their median
        and ``quantile_factor`` × the 90th percentile of their recent intervals
        (a 1 Hz stream with 1.3 s gaps must not time out at 1.0 s; issue 14), never
        above ``cap_timeout_s``."""
        self._flush()
        if self._timeout is None:
            s = self.spec
            n = len(self._intervals)
            if n < 3:
                # the stream's rate is not known yet: lenient (a 1 Hz stream's
                # first gaps reach 1.3 s)
                self._timeout = min(2.0 * s.max_timeout_s, s.cap_timeout_s)
            else:
                # sorted here, not per sample: a 50 Hz stream's timeout is asked only
                # after 0.3 s of silence (``_timeout_floor``), i.e. almost never
                ordered = sorted(self._intervals)
                med = _median_sorted(ordered)
                p90 = ordered[min(n - 1, int(0.9 * n))]
                base = min(max(s.timeout_factor * med, s.min_timeout_s), s.max_timeout_s)
                self._timeout = min(max(base, s.interval_factor * med, s.quantile_factor * p90,
                                        self.arrivals.timeout_floor(s.quantile_factor)),
                                    s.cap_timeout_s)
        return self._timeout

    def median_interval_s(self) -> Optional[float]:
        """Median sample interval of this stream (None before 3 intervals)."""
        self._flush()
        return median(self._intervals) if len(self._intervals) >= 3 else None

    @property
    def has_data(self) -> bool:
        return self._time_last is not None or bool(self._pending)

    @property
    def last_time_s(self) -> Optional[float]:
        self._flush()
        return self._time_last

    def silent_since_s(self) -> Optional[float]:
        """Since when the stream has said nothing: its last sample's time or, if
        later, when it was last :meth:`heard` from."""
        self._flush()
        last = self._time_last
        return None if last is None else max(last, self.arrivals.heard_s)

    def check(self, now_s: float) -> ValidatorResult:
        """Confidence and flags at ``now_s``."""
        flags, confidence = self.flags_at(now_s)
        if self._time_last is None:
            return ValidatorResult(confidence, flags)
        rms = _sqrt(self._ms) if self._ms is not None else None
        base = _sqrt(self._baseline_ms) if self._baseline_ms is not None else None
        return ValidatorResult(confidence, flags, rms, base)

    def flags_at(self, now_s: float) -> Tuple[Tuple[str, ...], float]:
        """``(flags, confidence)`` of :meth:`check` without the noise figures (the
        monitor asks every stream every epoch, and needs the figures only to
        describe a flag)."""
        if self._pending:
            self._flush()
        s = self.spec
        last = self._time_last
        if last is None:
            return (NO_DATA,), 0.0
        heard = self.arrivals.heard_s
        silence = now_s - (last if last > heard else heard)
        if silence <= self._timeout_floor:
            timed_out = False  # no timeout is shorter: not worth computing it now
        else:
            timeout = self._timeout
            timed_out = silence > (timeout if timeout is not None else self.timeout_s())
        stale = self._repeats >= s.stuck_repeats and self._repeat_since is not None and \
            self._time_good_last - self._repeat_since >= self.stuck_hold_s()
        bad = self._last_bad_flag if self._bad_run >= s.bad_run else None
        dense = self._density >= s.errdensity_window // 2
        noisy = self._ms is not None and self._baseline_ms is not None and self._noise_flag()
        confidence = 1.0 - self._density / s.errdensity_window
        if not (timed_out or stale or bad or dense or noisy):
            return (), max(0.0, min(1.0, confidence))  # the usual case
        flags = []
        if timed_out:
            flags.append(TIMEOUT)
        if stale:
            flags.append(STALE)
        if bad:
            flags.append(bad)
        if dense:
            flags.append(HIGH_ERRDENSITY)
        if noisy:
            flags.append(HIGH_NOISE)
        if timed_out or stale or (bad and bad in HARD_FLAGS):
            confidence = 0.0
        elif noisy:
            confidence *= 0.5
        return tuple(flags), max(0.0, min(1.0, confidence))


def _floats(values) -> Tuple[float, ...]:
    """The components as floats; ``None`` or anything that is not a number is NaN (a
    bad sample, counted: the loop runs at the epoch and must not stop half-way)."""
    try:
        return tuple([_float_or_nan(v) for v in values])
    except TypeError:  # not even a sequence
        return (_NAN,)


def _float_or_nan(v) -> float:
    if v is None:
        return _NAN
    try:
        return float(v)
    except (TypeError, ValueError):
        return _NAN


def _median_sorted(ordered: Sequence[float]) -> float:
    """``statistics.median`` of an already sorted sequence."""
    n = len(ordered)
    i = n // 2
    return ordered[i] if n % 2 == 1 else (ordered[i - 1] + ordered[i]) / 2


def _bounds(bound, n: int):
    """One bound per component of an ``n``-component value (a scalar applies to all)."""
    return bound if isinstance(bound, tuple) else (bound,) * n
