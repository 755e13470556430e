"""Replay look-ahead for the pre-filter: whole windows of IMU samples filtered at once.

A log replay knows the samples before the core sees them, so nothing forces the
pre-filter to filter one sample per call (~100 numpy calls on 3-element arrays per
IMU sample). :class:`ImuLookahead` sits in front of the core: it holds the samples
on their way in for ``window_s`` of sample time, hands the window to every
:class:`~.component.PrefilterComponent` (:meth:`~.component.PrefilterComponent.prime`:
one vectorised call per segment), then pushes the samples into the core in their
order. The pre-filter's outputs and every snapshot are those of the per-sample path
(the FIR within rounding); only the wall-clock moment a snapshot leaves changes, so
this is for replay only: a live link must not wait for its own future.
"""

from __future__ import annotations

from typing import Iterator, List

from ..core import Core, Snapshot
from ..samples import Sample
from .component import PrefilterComponent

#: never hold more samples than this, whatever their time stamps say
MAX_HELD = 20000


class ImuLookahead:
    """Holds the core's input for ``window_s`` of sample time, primes the pre-filter
    with it, then pushes it on: ``push``/``flush`` yield the snapshots completed."""

    def __init__(self, core: Core, window_s: float = 1.0):
        self.core = core
        self.window_s = float(window_s)
        self.prefilters = [c for c in core.components if isinstance(c, PrefilterComponent)]
        self._held: List[List[Sample]] = []
        self._count = 0
        self.windows = 0

    def push(self, batch: List[Sample]) -> Iterator[Snapshot]:
        """Hold one batch of samples (those the time base released together); at the
        end of a window, push the held batches into the core, yielding each batch's
        snapshots once the core has taken the whole batch (lazy: consume it)."""
        if self.hold(batch):
            yield from self.flush()

    def hold(self, batch: List[Sample]) -> bool:
        """Hold one batch (not empty); True when the window is complete and
        :meth:`flush` is due (what :meth:`push` does, without a generator per batch)."""
        held = self._held
        held.append(batch)
        self._count += len(batch)
        # (a non-finite or out-of-order time never ends a window early: the count does)
        return batch[-1].time_s - held[0][0].time_s >= self.window_s or self._count >= MAX_HELD

    def flush(self) -> Iterator[Snapshot]:
        """Release everything held (end of a window, or of the log)."""
        held, self._held, self._count = self._held, [], 0
        if not held:
            return
        self.windows += 1
        window = [s for batch in held for s in batch]
        for prefilter in self.prefilters:
            prefilter.prime(window, self.core.cache)
        push = self.core.push
        for batch in held:
            if len(batch) == 1:  # the common case: one sample released at a time
                snap = push(batch[0])
                if snap is not None:
                    yield snap
                continue
            snaps = [snap for snap in map(push, batch) if snap is not None]
            yield from snaps
