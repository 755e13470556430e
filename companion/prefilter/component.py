"""Pipeline component: the pre-filter between the raw IMU and everything else.

``observe`` runs before the core caches the sample, so ``cache.filtered_imu`` is
always the filtered version of the IMU sample being stored. Accelerometers get the
adaptive variable-bandwidth filter (three axes sharing one bandwidth: the narrowest
any periodic axis asks for, so every axis's dominant vibration is attenuated >= 15
dB); gyros get the constant-bandwidth bank (thesis ch. 4 §3.4), so without periodic
vibration both have the same delay.

The sample rate is estimated from the timestamps (:mod:`.rate`: a robust line fit
of time against sample count, so scheduler jitter and late delivery do not move it);
the banks are designed once for it and re-designed only when the estimate stays more
than ``rate_tolerance`` off the design rate for ``rate_change_s`` (a real change of
the stream rate, not jitter); designs are cached per rate. A gap of more than
``gap_periods`` periods, time going backwards or a non-finite value resets the
filters. Until the rate is known, and below ``min_rate_hz`` (the real ArduPlane log
has a 10 Hz RAW_IMU: Nyquist 5 Hz leaves no room for a 10 Hz constant bank, and
vibration above Nyquist has already aliased: no filter after sampling can remove
it), samples pass through unfiltered with zero delay, and the diagnostic says why
(``mode`` = "bypass", ``bypass_reason``). Delays are reported in seconds of the
*measured* period: exact for the FIR's sample delay at the actual rate.

Block processing (``block_s`` > 0): the control path (rate, design, resets, counters)
stays per sample, but the raw samples are filtered in blocks of ``B = max(1,
floor(block_s · design rate))`` (one vectorised call per block: the filters give the
same outputs however the stream is cut). The core still hands samples one by one and
its consumers (the EKF's delayed fusion) take one filtered sample per IMU sample, so
each output is published ``B - 1`` samples after its own: at IMU sample ``i`` the
cache holds the output of sample ``i - B + 1`` with ``accel_delay_s`` / ``gyro_delay_s``
= its FIR delay + ``t_i - t_{i-B+1}`` (the latency blocks add, exact in the samples'
own times). A block never spans a reset or a re-design (it is flushed first); the
outputs still queued at a gap or a step back are superseded and dropped (counted).
With ``B = 1`` (the default ``block_s = 0``) this is the per-sample path exactly.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from typing import Deque, Dict, List, Optional

import numpy as np

from ..channels import Channel
from ..core import Component, EpochFrame, FilteredImu, SensorCache
from ..samples import ImuSample
from .adaptive import AdaptivePrefilter
from .config import PrefilterConfig
from .rate import RateEstimator

log = logging.getLogger(__name__)

#: effect of a duplicate timestamp: the previous filtered sample stands
_KEEP = object()

PREFILTER_CHANNELS = (
    Channel("accel_bandwidth", "hz", "accelerometer pre-filter -3 dB bandwidth in force",
            None, "acc_bw"),
    Channel("accel_delay", "s", "exact group delay of the filtered accelerometer", None,
            "acc_delay"),
)


class _BlockInfo:
    """The diagnostics of one filtered block, as columns; a sample's dict is built
    only when asked for (at a slow epoch), not per sample (issue 15)."""

    __slots__ = ("bypass", "reason", "design", "rates", "banks", "periodic", "dominant", "gyro_delays")

    def __init__(self, bypass, reason, design, rates, banks, periodic, dominant, gyro_delays):
        self.bypass, self.reason, self.design, self.rates = bypass, reason, design, rates
        self.banks, self.periodic, self.dominant, self.gyro_delays = banks, periodic, dominant, gyro_delays

    def row(self, k: int) -> Dict[str, object]:
        dom = self.dominant[k]
        return {
            "mode": "bypass" if self.bypass else "adaptive",
            "bypass_reason": self.reason if self.bypass else None,
            "rate_hz": self.rates[k], "design_rate_hz": self.design,
            "bank": self.banks[k], "periodic": self.periodic[k],
            "dominant_hz": dom if math.isfinite(dom) else None,
            "gyro_delay_s": self.gyro_delays[k],
        }


class _Row:
    """Sample ``k`` of a :class:`_BlockInfo` (plus the block latency, if any)."""

    __slots__ = ("block", "k", "latency")

    def __init__(self, block: _BlockInfo, k: int, latency: float = 0.0):
        self.block, self.k, self.latency = block, k, latency

    def as_dict(self) -> Dict[str, object]:
        info = self.block.row(self.k)
        if self.latency:
            info["block_latency_s"] = self.latency
        return info


def _finite3(v) -> bool:
    try:
        isfinite = math.isfinite
        return len(v) == 3 and isfinite(v[0]) and isfinite(v[1]) and isfinite(v[2])
    except TypeError:  # None, or something that is not three numbers
        return False


class PrefilterComponent(Component):
    """Core component: raw primary IMU in, filtered IMU with its exact delay out (``filtered_imu``)."""
    name = "prefilter"
    channels = PREFILTER_CHANNELS

    def __init__(self, config: PrefilterConfig = PrefilterConfig()):
        self.config = config
        self.rate = RateEstimator(config.rate_window, config.gap_periods)
        self._off_rate_since: Optional[float] = None  # estimate off the design since
        self._accel: Optional[AdaptivePrefilter] = None
        self._gyro: Optional[AdaptivePrefilter] = None
        self._design_hz: Optional[float] = None
        #: the published sample's diagnostics: a dict or a lazy :class:`_Row`
        self._info = {}
        self._bypass_reason: Optional[str] = None
        self.counters = {"samples": 0, "non_finite": 0, "gaps": 0, "backwards": 0,
                         "duplicates": 0, "redesigns": 0, "design_failures": 0,
                         "passthrough": 0}
        if config.block_s > 0.0:  # (kept out of the per-sample default's diagnostics)
            self.counters.update(blocks=0, dropped_at_reset=0)
        self._block = 1  # samples per block at the current design rate
        #: one slot per accepted sample, oldest first: [time_s, output or None]
        #: (output = (FilteredImu, info dict) or None for a non-finite sample)
        self._slots: Deque[list] = deque()
        #: raw samples not yet filtered: (slot, accel, gyro, rate_hz, period_s)
        self._pending: List[tuple] = []
        #: look-ahead (:meth:`prime`): (promised sample, its effect), oldest first
        self._primed: Deque[tuple] = deque()

    @property
    def _last_info(self) -> Dict[str, object]:
        info = self._info
        return info if isinstance(info, dict) else info.as_dict()

    # ------------------------------------------------------------------ helpers
    def _reset_filters(self) -> None:
        self._flush()
        for f in (self._accel, self._gyro):
            if f is not None:
                f.reset()

    def _ensure_design(self, rate_hz: float, time_s: float) -> None:
        if self._design_hz is not None:
            if abs(rate_hz / self._design_hz - 1.0) <= self.config.rate_tolerance:
                self._off_rate_since = None
                return
            # hysteresis: only a sustained change of the stream rate re-designs
            # (each re-design restarts the filters and the frequency fit)
            if self._off_rate_since is None:
                self._off_rate_since = time_s
            if time_s - self._off_rate_since < self.config.rate_change_s:
                return
        self._off_rate_since = None
        self._flush()  # a block never spans a re-design
        design_hz = round(rate_hz * 2.0) / 2.0  # 0.5 Hz grid (cache key)
        self._block = max(1, int(math.floor(self.config.block_s * design_hz + 1e-9)))
        self._design_hz = design_hz
        self.counters["redesigns"] += 1
        self._bypass_reason = (
            f"IMU at {design_hz:g} Hz is below min_rate_hz ({self.config.min_rate_hz:g} Hz): "
            f"its Nyquist frequency ({design_hz / 2:g} Hz) leaves no room for the constant "
            "bank, and vibration above it has already aliased (no filter after sampling "
            "can remove it); samples pass through with zero delay")
        try:
            self._accel = AdaptivePrefilter(design_hz, self.config, channels=3,
                                            min_amplitude=self.config.min_vibration_m_s2)
            self._gyro = AdaptivePrefilter(design_hz, self.config, channels=3, adaptive=False)
        except ValueError as exc:  # no design meets the spec at this rate: raw, zero delay
            log.warning("prefilter: no filter bank at %.1f Hz (%s); passing through", design_hz, exc)
            self.counters["design_failures"] += 1
            self._bypass_reason = f"no filter bank meets the spec at {design_hz:g} Hz ({exc})"
            fallback = PrefilterConfig(min_rate_hz=max(self.config.min_rate_hz, design_hz * 2.0))
            self._accel = AdaptivePrefilter(design_hz, fallback, channels=3)
            self._gyro = AdaptivePrefilter(design_hz, fallback, channels=3, adaptive=False)

    # ------------------------------------------------------------------ contract
    def observe(self, sample, cache: SensorCache) -> None:
        if not isinstance(sample, ImuSample):
            return
        primary = cache.primary_imu_instance
        if primary is not None and sample.instance != primary:
            return
        if self._primed:
            self._observe_primed(sample, cache)
            return
        effect = self._accept(sample, self._block)
        if effect is _KEEP:
            return  # the previous filtered sample stands
        if effect is None or isinstance(effect, FilteredImu):
            cache.filtered_imu = effect  # immediate: disabled, or a non-finite time
            return
        self._slots.append(effect)
        self._publish(cache)

    def prime(self, samples, cache: SensorCache) -> None:
        """Look-ahead (replay): ``samples`` are the next ones :meth:`observe` will get,
        in this order. Their primary-IMU samples run through the per-sample control
        path now and are filtered as one block per segment; :meth:`observe` then
        publishes each one's output at its own sample, with no added latency (the
        outputs of the per-sample path, the FIR within rounding). A sample other than
        the one promised breaks the contract: logged, counted, and the pre-filter
        starts afresh (as after a restart). Not with ``block_s`` > 0 or disabled."""
        if not self.config.enabled or self.config.block_s > 0.0:
            return
        # the cache's primary-IMU rule (SensorCache.store), run ahead: a sample is
        # observed when the primary *before* storing it is None or its instance
        primary = cache.primary_imu_instance
        seen = set(cache.imu_all)
        last_s = cache.imu.time_s if cache.imu is not None else None
        count = cache.primary_imu_samples
        for s in samples:
            if not isinstance(s, ImuSample):
                continue
            if primary is None or s.instance == primary:
                self._primed.append((s, self._accept(s, 1 << 30)))
            first = s.instance not in seen
            seen.add(s.instance)
            if primary is None:
                primary = s.instance
            elif first and cache.takes_over(last_s, count, s.time_s):
                primary, count = s.instance, 0
            if s.instance == primary:
                count += 1
                last_s = s.time_s
        self._flush()

    def _observe_primed(self, sample: ImuSample, cache: SensorCache) -> None:
        promised, effect = self._primed.popleft()
        if promised is not sample:
            log.error("prefilter: look-ahead broken (got a sample at %.3f s, promised %.3f s); "
                      "restarting the pre-filter", sample.time_s, promised.time_s)
            counters = self.counters
            self.__init__(self.config)
            self.counters = counters
            counters["lookahead_broken"] = counters.get("lookahead_broken", 0) + 1
            self.observe(sample, cache)
            return
        if effect is _KEEP:
            return
        if effect is None or isinstance(effect, FilteredImu):
            cache.filtered_imu = effect
            return
        if effect[1] is None:  # a non-finite sample
            cache.filtered_imu = None
            return
        cache.filtered_imu, self._info = effect[1]

    def _accept(self, sample: ImuSample, block: int):
        """The per-sample control path: counters, rate, resets, design; queues the raw
        sample for filtering (flushed once ``block`` are pending). Returns the effect
        on ``cache.filtered_imu``: ``_KEEP`` (a duplicate), an immediate value (a
        FilteredImu or None), or the sample's slot ``[time_s, output]``, filled once
        its block is filtered (output None = a non-finite sample)."""
        self.counters["samples"] += 1
        accel, gyro = sample.specific_force_m_s2, sample.gyro_rad_s
        if not self.config.enabled:
            ok = _finite3(accel) and _finite3(gyro)
            return FilteredImu(sample.time_s, tuple(accel), tuple(gyro), 0.0, 0.0) if ok else None
        try:
            time_ok = math.isfinite(sample.time_s)
        except TypeError:
            time_ok = False
        if not time_ok:
            self.counters["non_finite"] += 1
            return None
        status = self.rate.push(sample.time_s)
        if status == "duplicate":
            self.counters["duplicates"] += 1
            return _KEEP
        if status in ("gap", "backwards"):
            self.counters["gaps" if status == "gap" else "backwards"] += 1
            self._reset_filters()
            self._drop(len(self._slots))  # superseded: one slot per sample, these are old
        slot = [sample.time_s, None]
        if not (_finite3(accel) and _finite3(gyro)):
            self.counters["non_finite"] += 1
            self._reset_filters()
            return slot
        rate_hz = self.rate.rate_hz
        if rate_hz is None:  # warming up: raw, zero delay
            self.counters["passthrough"] += 1
            slot[1] = (FilteredImu(sample.time_s, tuple(accel), tuple(gyro), 0.0, 0.0),
                       {"mode": "warmup"})
            return slot
        self._ensure_design(rate_hz, sample.time_s)
        self._pending.append((slot, accel, gyro, rate_hz, self.rate.period_s))
        if len(self._pending) >= block:
            self._flush()
        return slot

    def _publish(self, cache: SensorCache) -> None:
        """The output due at this sample: that of the sample ``block - 1`` slots back,
        late by the time since then (block latency) on top of its FIR delay."""
        if len(self._slots) < self._block:
            cache.filtered_imu = None  # the first block is still filling
            return
        self._drop(len(self._slots) - self._block)  # the block shrank at a re-design
        now = self._slots[-1][0]
        time_s, out = self._slots.popleft()
        if out is None:  # a non-finite sample
            cache.filtered_imu = None
            return
        f, info = out
        lag = now - time_s
        if lag:
            f = FilteredImu(now, f.specific_force_m_s2, f.gyro_rad_s, f.accel_delay_s + lag,
                            f.gyro_delay_s + lag, f.accel_bandwidth_hz)
            info = dict(info, block_latency_s=lag) if isinstance(info, dict) else _Row(info.block, info.k, lag)
        cache.filtered_imu = f
        self._info = info

    def _drop(self, n: int) -> None:
        for _ in range(n):
            self._slots.popleft()
        if n:  # only with block_s > 0 (one sample per block has no queue)
            self.counters["dropped_at_reset"] += n

    def _flush(self) -> None:
        """Filter the pending raw samples in one call per sensor and fill their slots."""
        pending, self._pending = self._pending, []
        if not pending:
            return
        if "blocks" in self.counters:
            self.counters["blocks"] += 1
        if len(pending) == 1 and self.config.compiled:
            self._flush_one(pending[0])
            return
        info = self._accel.filter_info(np.array([p[1] for p in pending], dtype=float))
        y_gyro = self._gyro.filter(np.array([p[2] for p in pending], dtype=float)).tolist()
        y_acc = info.y.tolist()
        delays, bws = info.delay_s.tolist(), info.bandwidth_hz.tolist()
        banks, periodic, dominant = info.bank.tolist(), info.periodic.tolist(), info.dominant_hz.tolist()
        design = self._design_hz
        bypass = self._accel.passthrough
        gyro_samples = self._gyro.delay_s * design
        rates = [p[3] for p in pending]
        # delays in samples are exact; convert with the measured period
        gyro_delays = [gyro_samples * p[4] for p in pending]
        block = _BlockInfo(bypass, self._bypass_reason, design, rates, banks, periodic, dominant, gyro_delays)
        for k, p in enumerate(pending):
            slot, rate_hz = p[0], p[3]
            f = FilteredImu(slot[0], tuple(y_acc[k]), tuple(y_gyro[k]), delays[k] * design * p[4],
                            gyro_delays[k], bws[k] * rate_hz / design)
            slot[1] = (f, _Row(block, k))
        if bypass:
            self.counters["passthrough"] += len(pending)

    def _flush_one(self, p: tuple) -> None:
        """``_flush`` of a single sample (the live per-sample path) through the compiled
        kernels (:meth:`AdaptivePrefilter.filter_one`): the same slot contents."""
        slot, accel, gyro, rate_hz, period_s = p
        y_acc, delay, bw, bank, dominant, periodic = self._accel.filter_one(accel)
        y_gyro = self._gyro.filter_one(gyro)[0]
        design = self._design_hz
        gyro_delay = self._gyro.delay_s * design * period_s
        block = _BlockInfo(self._accel.passthrough, self._bypass_reason, design, [rate_hz], [bank],
                           [periodic], [dominant], [gyro_delay])
        slot[1] = (FilteredImu(slot[0], tuple(y_acc), tuple(y_gyro), delay * design * period_s,
                               gyro_delay, bw * rate_hz / design), _Row(block, 0))
        if self._accel.passthrough:
            self.counters["passthrough"] += 1

    def epoch(self, frame: EpochFrame) -> None:
        f = frame.cache.filtered_imu
        fresh = f is not None and abs(frame.time_s - f.time_s) <= 0.5
        frame.values["accel_bandwidth"] = f.accel_bandwidth_hz if fresh else None
        frame.values["accel_delay"] = f.accel_delay_s if fresh else None
        frame.diagnostics["prefilter"] = dict(self._last_info, counters=dict(self.counters))
