"""The sample chain shared by replay and the live service.

decoded samples (raw autopilot time) → :class:`~companion.timebase.TimeAligner`
→ reference tap (the recorded attitude, before any injection) →
:class:`~companion.inject.Injector` → :class:`~companion.core.Core` → snapshots
(slow path, returned) and fast outputs (every IMU epoch, to ``on_fast``).

Still pure: the caller decodes MAVLink (``mavlink_bridge``) and owns all I/O.
"""

from __future__ import annotations

from typing import Callable, Iterable, Iterator, List, Optional, Sequence

from .core import Core, FastOutput, Snapshot
from .inject import Injection, Injector
from .pipeline import build_core
from .prefilter.lookahead import ImuLookahead
from .samples import AttitudeSample, GpsSample, Sample
from .timebase import TimeAligner

#: the recorded attitude used as reference, in order of preference
REFERENCE_SOURCES = ("ATTITUDE", "ATT", "ATTITUDE_QUATERNION")
#: the samples the reference tap takes (``_admit``)
_TAPPED = (AttitudeSample, GpsSample)


class SampleChain:
    """Time base, reference tap, injection and core in one: what replay and the live service push samples into."""

    def __init__(self, config=None, injections: Sequence[Injection] = (),
                 on_reference: Optional[Callable[[AttitudeSample], None]] = None,
                 core: Optional[Core] = None,
                 on_fast: Optional[Callable[[FastOutput], None]] = None):
        """``on_fast``: the fast path's sink (every epoch's virtual attitude, e.g. the
        service's ATTITUDE); the slow path's snapshots are what :meth:`push` returns."""
        from .config import load_config

        self.config = config or load_config()
        tb = self.config.timebase
        self.aligner = TimeAligner(reorder_window_s=tb.reorder_window_s,
                                   max_forward_jump_s=tb.max_forward_jump_s,
                                   reboot_backstep_s=tb.reboot_backstep_s,
                                   max_late_s=tb.max_late_s,
                                   adaptive_reorder_window_s=tb.adaptive_reorder_window_s)
        self.injector = Injector(injections)
        #: the log's origin (``injector.log_start_s``: injection times, the log-relative
        #: time of switch lines and the summary's ``log_start_time_boot_s``) is the first
        #: sample's time, with or without faults (the injector alone set it only with them)
        self._origin_unset = True
        self.core = core or build_core(self.config)
        if on_fast is not None:
            self.core.on_fast = on_fast
        self.on_reference = on_reference
        self._reference_source: Optional[str] = None
        self.samples_in = 0
        self.samples_lost = 0
        self.component_errors = 0
        #: replay only (:meth:`look_ahead`): the pre-filter's look-ahead window
        self.lookahead: Optional[ImuLookahead] = None

    def look_ahead(self, window_s: float) -> None:
        """Replay only: the pre-filter filters ``window_s`` of samples at once
        (prefilter/lookahead.py: same outputs); ``push`` and ``flush`` then return
        lazy iterators that must be consumed."""
        self.lookahead = ImuLookahead(self.core, window_s) if window_s > 0 else None

    def push(self, sample: Sample) -> List[Snapshot]:
        """One decoded sample in; the snapshots it completes out."""
        self.samples_in += 1
        if self.lookahead is not None:
            return self._ahead(self.aligner.push(sample))
        return self._process(self.aligner.push(sample))

    def feed(self, samples: Iterable[Sample]) -> Iterator[Snapshot]:
        """:meth:`push` of every sample in turn, as one lazy iterator: what a replay
        drives. The same snapshots, each yielded at the same point of the input as
        ``push`` yields it, without a call chain and a generator per sample (issue 15)."""
        ahead = self.lookahead
        if ahead is None:
            for sample in samples:
                yield from self.push(sample)
            return
        aligner_push, admit, hold = self.aligner.push, self._admit, ahead.hold
        injecting = bool(self.injector.faults)
        for sample in samples:
            self.samples_in += 1
            ready = aligner_push(sample)
            if not ready:
                continue
            if len(ready) == 1:
                seen = ready[0]
                if injecting or isinstance(seen, _TAPPED):  # (else _admit returns it as is)
                    seen = admit(seen)
                    if seen is None:
                        continue
                admitted = [seen]
            else:
                admitted = [seen for seen in map(admit, ready) if seen is not None]
                if not admitted:
                    continue
            if hold(admitted):
                yield from ahead.flush()

    def flush(self) -> List[Snapshot]:
        """Release the samples the time base still holds (end of a log)."""
        if self.lookahead is not None:
            return self._ahead(self.aligner.flush(), end=True)
        return self._process(self.aligner.flush())

    def _process(self, ready: List[Sample]) -> List[Snapshot]:
        out: List[Snapshot] = []
        for sample in ready:
            seen = self._admit(sample)
            if seen is None:
                continue
            snap = self.core.push(seen)
            if snap is not None:
                out.append(snap)
        return out

    def _ahead(self, ready: List[Sample], end: bool = False) -> Iterator[Snapshot]:
        """:meth:`_process` through the look-ahead, lazily: the snapshots of one
        batch of ``ready`` samples are yielded once the core has taken that batch, as
        without the look-ahead, so whoever reads the core's state beside its
        snapshots (the replay's flight statistics) sees the same state."""
        admitted = [seen for seen in map(self._admit, ready) if seen is not None]
        if admitted:
            yield from self.lookahead.push(admitted)
        if end:
            yield from self.lookahead.flush()

    def _admit(self, sample: Sample) -> Optional[Sample]:
        """Reference tap, then injection: the sample the core gets (None = dropped)."""
        if self._origin_unset:
            self._origin_unset = False
            if self.injector.log_start_s() is None:  # (unless set from elsewhere)
                self.injector.set_log_start(sample.time_s)
        if isinstance(sample, AttitudeSample):
            self._tap_reference(sample)
        elif isinstance(sample, GpsSample) and self.on_reference is not None:
            self.on_reference(sample)  # recorded GPS: the track/ground-speed reference
        if not self.injector.faults:
            return sample
        seen = self.injector.apply(sample)
        if seen is None:
            self.samples_lost += 1
        return seen

    def _tap_reference(self, sample: AttitudeSample) -> None:
        if self.on_reference is None or sample.source not in REFERENCE_SOURCES:
            return
        if self._reference_source is None:
            self._reference_source = sample.source
        if sample.source == self._reference_source:
            self.on_reference(sample)

    def counters(self) -> dict:
        return {"timebase": self.aligner.to_dict(), "samples_in": self.samples_in,
                "samples_dropped_by_injection": self.samples_lost, "epochs": self.core.epochs,
                "fast_epochs": self.core.fast_epochs}
