"""The pure estimation core: ordered samples in; a fast attitude output per IMU
epoch and a full snapshot per slow epoch out.

No sockets, no files, no wall clock: time comes only from the samples. The live
service and log replay drive this same class.

Two rates, as autopilots split their loops (see ``docs/architecture.md``):

1. ``Component.observe(sample, cache)`` for every component in order, for every
   sample (the pre-filter turns raw IMU into filtered IMU and the EKF propagates and
   fuses there; the health validators see every sample …); the sample then lands in
   the :class:`SensorCache`.
2. **Fast epoch** — each primary-IMU sample, at most ``max_rate_hz``: the components
   that have a fast part run ``fast_epoch(frame)`` (EKF → the frontend's virtual
   attitude, formed by :mod:`companion.estimators.output_predictor` between slow
   epochs) and a :class:`FastOutput` goes to ``on_fast`` (the service's ATTITUDE).
   Without an ``on_fast`` sink (a replay) only the epoch clock runs.
3. **Slow epoch** — every ``1/slow_rate_hz`` (10 Hz) of IMU time, and at
   ``min_rate_hz`` from any stream while the IMU is silent: an :class:`EpochFrame`
   is built and every component's ``epoch(frame)`` runs in order: pre-filter → EKF →
   analytical estimators + frontend → health. Each writes its channels into
   ``frame.values``. The frontend reads ``frame.health`` as left by the health
   monitor at the previous slow epoch (one epoch of lag, by design: no circular
   dependency). The frame is frozen into a :class:`Snapshot`, which the sinks
   consume (CSV, Zenoh, NAMED_VALUE, events); its virtual attitude is also that
   epoch's :class:`FastOutput`, so ``on_fast`` sees every epoch. The live service
   sets ``fast_before_slow``: a slow epoch's FastOutput is then the fast path's,
   sent before the slow epoch runs (its latency is a fast epoch's).

With ``slow_rate_hz == max_rate_hz`` every epoch is slow: the single-rate core of
before (``tests/test_core_rates.py`` checks the equivalence).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence

from .channels import Channel, ChannelRegistry
from .health_types import SENSORS, HealthEvent, HealthState, SensorHealth
from .samples import ImuSample, Sample
from .sensor_cache import _STORE, FilteredImu, SensorCache

log = logging.getLogger(__name__)


@dataclass
class EpochFrame:
    """Scratch space of one output epoch, filled by the components in order."""

    time_s: float
    log_time_s: float
    cache: SensorCache
    health: Mapping[str, SensorHealth]
    values: Dict[str, Optional[float]] = field(default_factory=dict)
    labels: Dict[str, str] = field(default_factory=dict)
    events: List[HealthEvent] = field(default_factory=list)
    diagnostics: Dict[str, object] = field(default_factory=dict)

    def usable(self, sensor: str) -> bool:
        """False once the health monitor has declared ``sensor`` failed."""
        verdict = self.health.get(sensor)
        return verdict is None or verdict.state.usable


@dataclass(frozen=True)
class Snapshot:
    """Everything computed at one output epoch; what every sink consumes."""

    time_s: float
    log_time_s: float
    values: Mapping[str, Optional[float]]
    labels: Mapping[str, str]
    health: Mapping[str, SensorHealth]
    events: Sequence[HealthEvent]
    diagnostics: Mapping[str, object]


@dataclass(frozen=True)
class FastOutput:
    """The fast path's output at one epoch: the virtual attitude for ATTITUDE.

    ``values``: ``roll``, ``pitch``, ``heading`` (and the EKF's ``ekf_*`` when fresh),
    SI, ``None`` = not available; ``labels``: the ``*_source`` labels of the last
    slow epoch (the selection is made there). ``slow``: this epoch also ran the slow
    path (the values are that snapshot's, or with ``Core.fast_before_slow`` the fast
    path's computed before it, and the labels those of the slow epoch before)."""

    time_s: float
    log_time_s: float
    values: Mapping[str, Optional[float]]
    labels: Mapping[str, str]
    slow: bool


class Component:
    """Contract of a core component (pre-filter, EKF, estimators, health …).

    Subclasses declare ``channels`` and override what they need. ``observe`` sees
    every sample before it is cached; ``epoch`` writes into the frame at slow
    epochs; ``fast_epoch`` (only where a component has a fast part) writes the few
    values of the fast path at the other IMU epochs.
    """

    name: str = "component"
    channels: Sequence[Channel] = ()
    #: label channels (strings), e.g. ``roll_source``
    labels: Sequence[str] = ()

    def observe(self, sample: Sample, cache: SensorCache) -> None:  # pragma: no cover - default
        pass

    def epoch(self, frame: EpochFrame) -> None:  # pragma: no cover - default
        pass

    def fast_epoch(self, frame: EpochFrame) -> None:  # pragma: no cover - default
        pass


#: samples of one instant stamped in ms and in µs differ by less than this, s
TIE_S = 1e-3


@dataclass(frozen=True)
class EpochPolicy:
    """When epochs run: fast on primary-IMU samples, at most ``max_rate_hz``; slow
    every ``1/slow_rate_hz`` of IMU time, and at ``min_rate_hz`` from any stream
    while the IMU is silent."""

    max_rate_hz: float = 50.0
    min_rate_hz: float = 10.0
    imu_silence_s: float = 0.25
    slow_rate_hz: float = 10.0


class SlotClock:
    """Epochs on a grid of ``period_s`` slots, each at the IMU sample nearest to its
    slot (up to half an IMU interval early): a jittered 50 Hz IMU still gives an epoch
    at every sample under a 50 Hz cap, a 10 Hz clock runs at every fifth one, over a
    25 Hz IMU at 0.08/0.12 s alternately — the clock's rate on average, never two
    epochs in one slot (a plain minimum gap of one period dropped about a third of
    the samples of a jittered IMU at the cap rate)."""

    __slots__ = ("period_s", "_due_s")

    def __init__(self, period_s: float):
        self.period_s = period_s
        self._due_s: Optional[float] = None

    def due(self, now: float, imu_period_s: Optional[float]) -> bool:
        """True when ``now`` (a primary-IMU sample time) takes the current slot."""
        period, slot = self.period_s, self._due_s
        early = 0.5 * min(imu_period_s or 0.0, period) + 0.001 * period
        if slot is not None and now < slot - early:
            return False
        late = slot is None or now - slot >= period  # a gap: restart the grid
        self._due_s = now + period if late else slot + period
        return True


#: ``Core.fast_before_slow`` needs an IMU at least this many times the slow rate
FAST_AHEAD_MIN_RATIO = 2.0

#: what ``Core._epoch_due`` answers
NO_EPOCH, FAST_EPOCH, SLOW_EPOCH = 0, 1, 2


class Core:
    """Runs the components over an ordered sample stream."""

    def __init__(self, components: Iterable[Component], policy: EpochPolicy = EpochPolicy()):
        self.components: List[Component] = list(components)
        self.policy = policy
        self.cache = SensorCache()
        self.registry = ChannelRegistry()
        self.label_names: List[str] = []
        for component in self.components:
            self.registry.extend(component.channels)
            for label in component.labels:
                if label not in self.label_names:
                    self.label_names.append(label)
        self.health: Dict[str, SensorHealth] = {s: SensorHealth(s) for s in SENSORS}
        self._fast_components = [c for c in self.components
                                 if type(c).fast_epoch is not Component.fast_epoch]
        self._fast_keys = tuple(k for k in FAST_CHANNELS if k in {c.name for c in self.registry})
        #: the components with an ``observe`` of their own (the default does nothing)
        self._observers = [c for c in self.components
                           if type(c).observe is not Component.observe]
        self._last_epoch_s: Optional[float] = None
        self._last_epoch_other = False  # the last epoch came from a non-IMU sample
        self._fast_clock = SlotClock(1.0 / policy.max_rate_hz)
        self._slow_clock = SlotClock(1.0 / policy.slow_rate_hz)
        self._last_imu_s: Optional[float] = None
        self._imu_period_s: Optional[float] = None
        self._labels: Mapping[str, str] = {}
        self._last_time_s: Optional[float] = None
        #: slow epochs (= snapshots)
        self.epochs = 0
        #: fast-only epochs (IMU epochs between slow ones)
        self.fast_epochs = 0
        #: the fast path's sink: called with every epoch's :class:`FastOutput`
        self.on_fast: Optional[Callable[[FastOutput], None]] = None
        #: a slow epoch's FastOutput leaves once the last fast part (frontend) ran its
        #: epoch, before health's; the same values and snapshots (issue 15)
        self.fast_first = False
        #: the live service (issue 15): a slow epoch at a primary-IMU sample sends the
        #: fast path's FastOutput, computed before any of the slow epoch's work (its
        #: latency is that of a fast epoch), while the IMU runs at least
        #: FAST_AHEAD_MIN_RATIO × the slow rate (slower, every epoch is slow and the fast
        #: path's value would be the last epoch's carried forward) — otherwise, and at
        #: epochs from other streams while the IMU is silent, the slow epoch's own goes
        #: out (after the frontend's epoch with ``fast_first``). Snapshots unchanged.
        self.fast_before_slow = False
        self.fast_ahead_min_ratio = FAST_AHEAD_MIN_RATIO
        self._fast_ahead_on = False
        self._last_fast_index = max((i for i, c in enumerate(self.components)
                                     if c in self._fast_components), default=None)
        #: "component.phase: Exception" -> count; reported in summary.json
        self.errors: Dict[str, int] = {}

    def push(self, sample: Sample) -> Optional[Snapshot]:
        """Feed one sample (each stream in its own time order; streams interleave as
        they arrived); returns a snapshot when an epoch is due."""
        # A sample older than others already seen (a late stream, released on arrival)
        # is cached and observed but never moves the epoch clock backwards.
        last = self._last_time_s
        if last is None or sample.time_s >= last:
            self._last_time_s = sample.time_s
        cache = self.cache
        for component in self._observers:
            try:
                component.observe(sample, cache)
            except Exception as exc:  # noqa: BLE001 - input must never kill the core
                self._component_failed(component, "observe", exc)
        store = _STORE.get(sample.__class__)  # SensorCache.store's table, one call less
        if store is None:
            cache.store(sample)
        else:
            store(cache, sample)
        due = self._epoch_due(sample)
        if due == SLOW_EPOCH:
            ahead = (self.on_fast is not None and self.fast_before_slow_active()
                     and self._is_primary_imu(sample))
            now = self._epoch_time(sample)
            if ahead:
                # the ATTITUDE first, from the fast path (the slow epoch's work after it)
                self._emit_fast(FastOutput(now, sample.log_time_s, self._fast_values(now, sample),
                                           self._labels, True))
            return self._run_epoch(sample, now, ahead)
        if due == FAST_EPOCH:
            if self.on_fast is None:
                self._skip_fast(sample)
            else:
                self._run_fast(sample)
        return None

    def fast_before_slow_active(self) -> bool:
        """``fast_before_slow`` and the IMU fast enough for it (see ``__init__``), with
        hysteresis: a 20 Hz IMU stamped in ms sits right at the default limit, and its
        smoothed period crossed it on every other sample (review18), flipping which
        value a slow epoch's ATTITUDE carries. On at ≤ 1.02× the limit, off above 1.1×."""
        period = self._imu_period_s
        if not self.fast_before_slow or period is None:
            return False
        load = period * self.fast_ahead_min_ratio * self.policy.slow_rate_hz
        self._fast_ahead_on = load <= (1.1 if self._fast_ahead_on else 1.02)
        return self._fast_ahead_on

    def _component_failed(self, component: Component, phase: str, exc: Exception) -> None:
        key = f"{component.name}.{phase}: {type(exc).__name__}"
        self.errors[key] = self.errors.get(key, 0) + 1
        if self.errors[key] == 1:
            log.exception("component %s failed in %s (further ones counted)", component.name, phase)

    def _is_primary_imu(self, sample: Sample) -> bool:
        return isinstance(sample, ImuSample) and sample.instance == self.cache.primary_imu_instance

    def _epoch_due(self, sample: Sample) -> int:
        now = self._last_time_s  # never below _last_epoch_s: the clock only moves forward
        last = self._last_epoch_s
        if isinstance(sample, ImuSample) and sample.instance == self.cache.primary_imu_instance:
            # An IMU epoch is at the IMU's own time: samples of other streams stamped
            # ahead of it (released on arrival) must not move the output's time.
            t = sample.time_s
            self._track_imu_period(t)
            # The same tick's IMU sample right after another stream of that tick made
            # a (min-rate) epoch: samples leave on arrival, and a ms stamp and a µs stamp
            # of one instant differ by float noise, so which came first is chance.
            # (Only released on arrival can an IMU sample be older than the last epoch.)
            tie = self._last_epoch_other and last is not None and last - TIE_S < t < last
            if last is not None and t <= last and not tie:
                return NO_EPOCH
            if not self._fast_clock.due(t, self._imu_period_s):
                return NO_EPOCH
            if self._slow_clock.due(t, self._imu_period_s):
                return SLOW_EPOCH
            return FAST_EPOCH
        imu = self.cache.imu
        imu_silent = imu is None or now - imu.time_s > self.policy.imu_silence_s
        if not imu_silent:
            return NO_EPOCH
        if last is None or now - last >= 1.0 / self.policy.min_rate_hz:
            return SLOW_EPOCH
        return NO_EPOCH

    def _track_imu_period(self, now: float) -> None:
        """Smoothed primary-IMU interval, for the epoch clocks."""
        last, self._last_imu_s = self._last_imu_s, now
        if last is None or not 0.0 < now - last < 1.0:
            return
        p = self._imu_period_s
        self._imu_period_s = now - last if p is None else p + 0.1 * (now - last - p)

    def _epoch_time(self, sample: Sample) -> float:
        imu = self._is_primary_imu(sample)
        now = sample.time_s if imu else self._last_time_s
        if self._last_epoch_s is not None and now <= self._last_epoch_s:
            now = self._last_epoch_s + 1e-6  # a tie (above): epochs strictly advance
        self._last_epoch_other = not imu
        return now

    def _run_fast(self, sample: Sample) -> None:
        """The fast path: EKF attitude and the virtual attitude, nothing else."""
        now = self._epoch_time(sample)
        values = self._fast_values(now, sample)
        self._last_epoch_s = now
        self.fast_epochs += 1
        if self.on_fast is not None:
            self._emit_fast(FastOutput(now, sample.log_time_s, values, self._labels, False))

    def _fast_values(self, now: float, sample: Sample) -> Dict[str, Optional[float]]:
        """The fast components' ``fast_epoch`` at ``now``: reads of the filters' state
        (nothing the slow path reads is changed, so running it before a slow epoch leaves
        that epoch's values as they were)."""
        frame = EpochFrame(time_s=now, log_time_s=sample.log_time_s,
                           cache=self.cache, health=self.health)
        for component in self._fast_components:
            try:
                component.fast_epoch(frame)
            except Exception as exc:  # noqa: BLE001 - the fast path must not stop the core
                self._component_failed(component, "fast_epoch", exc)
        return {k: _finite_or_none(v) for k, v in frame.values.items()}

    def _skip_fast(self, sample: Sample) -> None:
        """A fast epoch nobody reads (no ``on_fast`` sink: a replay writes the slow
        path only): its clock advances, its values are not computed (issue 15; the
        components' fast parts hold no state the slow path reads — the AHRS tracker
        catches up lazily, the EKF's attitude is read, not stepped, there)."""
        self._last_epoch_s = self._epoch_time(sample)
        self.fast_epochs += 1

    def _emit_fast(self, out: FastOutput) -> None:
        try:
            self.on_fast(out)
        except Exception as exc:  # noqa: BLE001 - a failing sink must not lose the snapshot
            key = f"on_fast: {type(exc).__name__}"
            self.errors[key] = self.errors.get(key, 0) + 1
            if self.errors[key] == 1:
                log.exception("the fast-output sink failed (further failures counted)")

    def _run_epoch(self, sample: Sample, now: float, emitted: bool = False) -> Snapshot:
        """A slow epoch; ``emitted``: its FastOutput already left (``fast_before_slow``)."""
        frame = EpochFrame(time_s=now, log_time_s=sample.log_time_s,
                           cache=self.cache, health=dict(self.health))
        emit = self.on_fast is not None and not emitted
        early = self._last_fast_index if emit and self.fast_first else None
        for i, component in enumerate(self.components):
            try:
                component.epoch(frame)
            except Exception as exc:  # noqa: BLE001 - one bad estimator must not stop the rest
                self._component_failed(component, "epoch", exc)
            if i == early:
                self._emit_slow_fast(now, sample, frame.values, dict(frame.labels))
        # A health component publishes its verdicts through frame.diagnostics.
        verdicts = frame.diagnostics.get("health")
        if isinstance(verdicts, Mapping):
            self.health.update(verdicts)
        self._last_epoch_s = now
        self.epochs += 1
        values = _finite_values(frame.values, self.registry)
        self._labels = labels = dict(frame.labels)
        snap = Snapshot(time_s=now, log_time_s=sample.log_time_s, values=values,
                        labels=labels, health=dict(self.health),
                        events=tuple(frame.events), diagnostics=dict(frame.diagnostics))
        if emit and early is None:
            self._emit_slow_fast(now, sample, values, labels)
        return snap

    def _emit_slow_fast(self, now: float, sample: Sample, values: Mapping, labels) -> None:
        """A slow epoch's FastOutput: its FAST_CHANNELS that are registry channels."""
        fast = {k: _finite_or_none(values.get(k)) for k in self._fast_keys}
        self._emit_fast(FastOutput(now, sample.log_time_s, fast, labels, True))


def _finite_values(values: Mapping, registry: ChannelRegistry) -> Dict[str, Optional[float]]:
    """``{name: _finite_or_none(values.get(name))}`` over the registry's channels, the
    common float case without a call (a snapshot has ~100 channels)."""
    out: Dict[str, Optional[float]] = {}
    get, isfinite = values.get, math.isfinite
    for ch in registry:
        name = ch.name
        v = get(name)
        if v is None:
            out[name] = None
        elif v.__class__ is float:
            out[name] = v if isfinite(v) else None
        else:
            out[name] = _finite_or_none(v)
    return out


def _finite_or_none(value) -> Optional[float]:
    if value is None:
        return None
    if value.__class__ is float:  # the common case, first (every channel of every epoch)
        return value if math.isfinite(value) else None
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


#: the channels a :class:`FastOutput` carries
FAST_CHANNELS = ("roll", "pitch", "heading", "ekf_roll", "ekf_pitch", "ekf_yaw")

__all__ = ["Component", "Core", "EpochFrame", "EpochPolicy", "FastOutput", "FilteredImu",
           "HealthState", "SensorCache", "SlotClock", "Snapshot"]
