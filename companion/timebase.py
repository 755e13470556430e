"""One time base: every stream's samples, ordered, in monotonic autopilot time.

Streams arrive with their own ``time_boot_ms``/``time_usec``, jitter, gaps,
duplicates, reordering and autopilot reboots; some messages (VFR_HUD, WIND,
AHRS2, HEARTBEAT) carry no time at all. :class:`TimeAligner` turns that into one
ordered stream:

1. **Receive-time sanity.** The log (receive) time must move forward; a value that
   jumps by more than ``max_log_jump_s`` or is not finite is replaced by the last
   good one and counted (tlogs have garbage stamps next to corrupt frames).
2. **Clock offset.** ``offset = autopilot_time - receive_time`` is tracked over the
   timed samples (its running maximum over a short window: the least-delayed
   frames). Untimed samples get ``receive_time + offset`` (released on arrival:
   at most the newest autopilot time received).
3. **Clock discontinuities.** A timed sample whose offset disagrees with the
   current one by more than ``reboot_backstep_s`` (backwards) or
   ``max_forward_jump_s`` (forwards) opens a *candidate* clock. If the next
   ``CONFIRM`` timed samples agree with the candidate, it is a reboot (time went
   back: an epoch offset keeps output time monotonic) or a time jump (kept as a
   gap); otherwise the stray sample was an outlier and is dropped. Both counted.
4. **Release.** With ``reorder_window_s = 0`` (the default) every sample leaves
   on arrival, each stream in its own order: the primary IMU is never held back,
   and a slower stream (GPS, AHRS, air data, mag) whose samples arrive older than
   IMU data already released leaves as it is, with its own time stamp; the
   consumers fuse it at that time (``docs/ekf.md`` "Late measurements"). Only a
   sample older than what already left *its own* stream, or an exact duplicate,
   is dropped and counted (real links are FIFO per stream:
   ``benchmarks/bench_link_lateness.py``), and so is one more than ``max_late_s``
   older than the newest autopilot time received (a stalled stream's backlog). With ``reorder_window_s > 0`` samples
   instead wait that long (in output time) in a heap and leave in one global time
   order, the old behaviour, at the cost of that much latency for every output.

Pure: no clocks read, everything comes from the samples.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import math
from collections import Counter, deque
from typing import Deque, Dict, Iterable, List, Optional, Tuple

from .samples import Sample

_isfinite = math.isfinite
_log = logging.getLogger(__name__)

CONFIRM = 3
#: gap inserted between the last pre-reboot sample and the first one after it
REBOOT_GAP_S = 1.0
#: receive time may step back this much (reordered frames) before it is garbage
LOG_BACKSTEP_S = 5.0
#: receive time with no newer autopilot time than this is a gap of the link: an
#: untimed sample after it is not clamped back to the newest time from before it
LINK_GAP_S = 1.0


class TimeAligner:
    """Puts every stream's samples on one monotonic autopilot time (jitter, duplicates, jumps, reboots)."""

    def __init__(self, reorder_window_s: float = 0.0, max_forward_jump_s: float = 5.0,
                 reboot_backstep_s: float = 1.0, max_log_jump_s: float = 3600.0,
                 max_late_s: float = 0.5, adaptive_reorder_window_s: float = 0.0):
        self.reorder_window_s = reorder_window_s
        #: the reorder window taken once a stream overtakes itself (see _enqueue)
        self.adaptive_reorder_window_s = adaptive_reorder_window_s
        self.max_late_s = max_late_s
        self.max_forward_jump_s = max_forward_jump_s
        self.reboot_backstep_s = reboot_backstep_s
        self.max_log_jump_s = max_log_jump_s
        self.counters = Counter()
        self._last_log: Optional[float] = None
        #: receive time before a big forward step, until later stamps confirm the step
        self._log_before_jump: Optional[float] = None
        self._log_confirmations = 0
        #: a rejected receive time and how many rejected ones agreed with it since
        self._log_candidate: Optional[Tuple[float, int]] = None
        self._offset: Optional[float] = None  # autopilot raw time - receive time
        self._recent_offsets: Deque[float] = deque(maxlen=20)
        self._epoch_offset = 0.0  # added to raw autopilot time (reboots)
        #: a possible new autopilot clock: (offset, held [(raw, log_time, sample)])
        self._candidate: Optional[Tuple[float, List[Tuple[float, float, Sample]]]] = None
        self._heap: List[Tuple[float, int, Sample]] = []
        #: released on arrival (reorder_window_s = 0), handed out by the next _release
        self._ready: List[Sample] = []
        self._seq = 0
        self._newest = -math.inf
        #: receive time of the sample that set ``_newest``
        self._newest_log = -math.inf
        self._released: Dict[str, float] = {}
        #: newest output time enqueued per stream (delayed deliveries, duplicates)
        self._stream_newest: Dict[str, float] = {}
        self._last_out = -math.inf

    # -- public --------------------------------------------------------------
    def push(self, sample: Sample) -> List[Sample]:
        """Take one decoded sample (raw autopilot time, NaN if none); return the
        samples now ready (on arrival: each stream in order; with a reorder window:
        in global time order)."""
        log_time, last = sample.log_time_s, self._last_log
        step = log_time - last if last is not None else math.nan
        if 0.0 <= step <= self.max_forward_jump_s and step <= self.max_log_jump_s \
                and self._log_before_jump is None:
            # the usual receive time (a normal step forward): _sanitise_log_time's
            # outcome without its call (this runs for every sample)
            self._log_candidate = None
            if step > 0.0:
                self._last_log = log_time
        else:
            log_time = self._sanitise_log_time(log_time)
        raw = sample.time_s
        if _isfinite(raw):
            self._timed(raw, log_time, sample)
        elif self._offset is not None:
            time_s = log_time + self._offset + self._epoch_offset
            if time_s - self._newest > self.max_forward_jump_s:
                # Timed by a receive stamp far ahead of all data: a garbage stamp (or the
                # first frame after a gap); it cannot be placed, and would break ordering.
                self.counters["time_outlier"] += 1
            else:
                if self.reorder_window_s <= 0.0:
                    # Released now: it cannot be newer than the newest autopilot time
                    # received (a burst of frames shares one receive stamp, which would
                    # put it up to the burst's length ahead of the data around it).
                    # After a gap of the link the receive time says how far the
                    # clock moved: clamped to the time before the gap, the first
                    # untimed GPS fix after a 2 s dropout read as a 40 m jump.
                    elapsed = log_time - self._newest_log
                    time_s = min(time_s, self._newest + (elapsed if elapsed > LINK_GAP_S else 0.0))
                self._enqueue(time_s, log_time, sample)
        else:
            self.counters["untimed_before_clock"] += 1
        return self._release(final=False)

    def flush(self) -> List[Sample]:
        """End of input: everything still held, in order."""
        if self._candidate is not None:
            self.counters["time_outlier"] += len(self._candidate[1])
            self._candidate = None
        return self._release(final=True)

    def to_dict(self) -> dict:
        return dict(sorted(self.counters.items()))

    # -- receive time --------------------------------------------------------
    def _sanitise_log_time(self, log_time: float) -> float:
        last = self._last_log
        if not math.isfinite(log_time):
            self.counters["bad_log_time"] += 1
            return last if last is not None else 0.0
        if last is None:
            self._last_log = log_time
            return log_time
        step = log_time - last
        if -LOG_BACKSTEP_S <= step <= self.max_log_jump_s:
            if step > self.max_forward_jump_s:
                # A link gap, or one garbage stamp: remember the clock from before, so
                # that the next stamps can still prove the step was garbage.
                self._log_before_jump, self._log_confirmations = last, 0
            elif self._log_before_jump is not None:
                self._log_confirmations += 1
                if self._log_confirmations >= CONFIRM:
                    self._log_before_jump = None
            self._log_candidate = None
            if step > 0:
                self._last_log = log_time
            return log_time
        self.counters["bad_log_time"] += 1
        before = self._log_before_jump
        if before is not None and -LOG_BACKSTEP_S <= log_time - before <= self.max_forward_jump_s:
            # Back on the clock from before the forward step: that stamp was garbage
            # (without this, one bad stamp froze the receive time for the rest of the log).
            self._last_log, self._log_before_jump = max(before, log_time), None
            return log_time
        cand = self._log_candidate
        if cand is not None and -LOG_BACKSTEP_S <= log_time - cand[0] <= self.max_forward_jump_s:
            if cand[1] + 1 >= CONFIRM:
                # Consistent stamps far from the old clock: the receive clock stepped
                # (two sessions in one file). Follow it.
                self.counters["log_clock_step"] += 1
                self._rebase_offset(last - log_time)
                self._last_log, self._log_candidate, self._log_before_jump = log_time, None, None
                return log_time
            self._log_candidate = (max(cand[0], log_time), cand[1] + 1)
        else:
            self._log_candidate = (log_time, 1)
        return last

    def _rebase_offset(self, shift: float) -> None:
        """The receive clock stepped: the autopilot clock did not, so the offset
        between them moves by ``shift`` (else the step would look like a reboot)."""
        if self._offset is not None:
            self._offset += shift
            self._recent_offsets = deque((o + shift for o in self._recent_offsets),
                                         maxlen=self._recent_offsets.maxlen)

    # -- autopilot time ------------------------------------------------------
    def _timed(self, raw: float, log_time: float, sample: Sample) -> None:
        offset = raw - log_time
        if self._offset is None:
            self._accept_offset(offset)
            self._enqueue(raw + self._epoch_offset, log_time, sample)
            return
        key = _stream_id(sample)
        stream_newest = self._stream_newest.get(key)
        time_s = raw + self._epoch_offset
        if stream_newest is not None and time_s == stream_newest:
            # An exact repeat: drop it here, before it can touch the clock estimates.
            self.counters["duplicate"] += 1
            return
        delta = offset - self._offset
        if self._candidate is None and -self.reboot_backstep_s <= delta <= self.max_forward_jump_s \
                and time_s - self._newest <= self.max_forward_jump_s:
            # the usual case: no candidate clock, and this sample agrees with the
            # current one (_agrees, inline: this runs for every timed sample)
            self._accept_offset(offset)
            self._enqueue(time_s, log_time, sample, key)
            return
        if (delta < -self.reboot_backstep_s and stream_newest is not None
                and stream_newest < time_s <= self._newest + self.max_forward_jump_s):
            # Received late but newer than this stream's last sample: a buffered link
            # flushing its backlog, not a reboot (after a reboot a stream's time goes
            # back). Kept on the current clock; the release drops what is too late.
            self.counters["delayed_delivery"] += 1
            self._enqueue(time_s, log_time, sample, key)
            return
        if self._candidate is not None:
            cand_offset, held = self._candidate
            step = raw - held[-1][0]
            if (abs(offset - cand_offset) < self.reboot_backstep_s
                    and -self.reboot_backstep_s <= step <= self.max_forward_jump_s):
                held.append((raw, log_time, sample))
                if len(held) >= CONFIRM:
                    self._adopt_candidate(cand_offset, held)
                return
            if self._agrees(offset, raw):
                # Back on the old clock: the candidate was a stray stamp.
                self.counters["time_outlier"] += len(held)
                self._candidate = None
            else:
                # Neither clock: the held strays are dropped (counted), this one is held.
                self.counters["time_outlier"] += len(held)
                self._candidate = (offset, [(raw, log_time, sample)])
                return
        if self._agrees(offset, raw):
            self._accept_offset(offset)
            self._enqueue(time_s, log_time, sample, key)
        else:
            self._candidate = (offset, [(raw, log_time, sample)])

    def _agrees(self, offset: float, raw: float) -> bool:
        """Same clock as before: the offset to receive time holds, and the time does
        not leap ahead of everything seen (a DataFlash stamp moves both together)."""
        delta = offset - self._offset
        if not -self.reboot_backstep_s <= delta <= self.max_forward_jump_s:
            return False
        return raw + self._epoch_offset - self._newest <= self.max_forward_jump_s

    def _accept_offset(self, offset: float) -> None:
        recent = self._recent_offsets
        # Least-delayed frame = largest (autopilot - receive) offset in the window:
        # max(recent), kept running (this runs for every timed sample); it is
        # recomputed only when the sample leaving the window holds the maximum
        evicted = recent[0] if len(recent) == recent.maxlen else None
        recent.append(offset)
        current = self._offset
        if current is None or len(recent) == 1 or evicted == current:
            self._offset = max(recent)
        elif offset > current:
            self._offset = offset

    def _adopt_candidate(self, cand_offset: float, held: List[Tuple[float, float, Sample]]) -> None:
        old_offset = self._offset
        self._candidate = None
        self._recent_offsets.clear()
        first_raw = held[0][0]
        if cand_offset < old_offset - self.reboot_backstep_s:
            # Autopilot reboot: its clock restarted. Continue after what came before.
            # (Not any smaller offset: after a dropout of more than max_forward_jump_s
            # the offset is the same, a frame's delay a few ms apart, and that "reboot"
            # moved all later output time back by the dropout.)
            self.counters["autopilot_reboot"] += 1
            last = max(self._newest, self._last_out)
            self._epoch_offset = (last + REBOOT_GAP_S) - first_raw
        else:
            self.counters["time_jump"] += 1
        for raw, log_time, sample in held:  # log times were sanitised on arrival
            self._accept_offset(raw - log_time)
            self._enqueue(raw + self._epoch_offset, log_time, sample)

    # -- ordering ------------------------------------------------------------
    def _enqueue(self, time_s: float, log_time: float, sample: Sample,
                 key: Optional[str] = None) -> None:
        if time_s != sample.time_s or log_time != sample.log_time_s:
            sample = dataclasses.replace(sample, time_s=time_s, log_time_s=log_time)
        if time_s > self._newest:
            self._newest = time_s
            self._newest_log = log_time
        if key is None:
            key = _stream_id(sample)
        stream_newest = self._stream_newest
        if time_s > stream_newest.get(key, -math.inf):
            stream_newest[key] = time_s
        if self.reorder_window_s > 0.0:
            self._seq += 1
            heapq.heappush(self._heap, (time_s, self._seq, sample))
            return
        # On arrival: only this stream's own order is kept (no wait for the others).
        last = self._released.get(key)
        if last is not None and time_s <= last:
            self.counters["duplicate" if time_s == last else "late"] += 1
            if time_s < last and self.adaptive_reorder_window_s > 0.0:
                self._start_reordering()
            return
        if time_s < self._newest - self.max_late_s:
            # Far behind everything else (a radio flushing a stalled stream): too old to
            # fuse, and its consumers have already timed the stream out.
            self.counters["late"] += 1
            return
        self._released[key] = time_s
        if time_s > self._last_out:
            self._last_out = time_s
        self._ready.append(sample)

    def _start_reordering(self) -> None:
        """A stream overtook itself: the link is not FIFO per stream (real links are:
        ``bench_link_lateness.py``), and on arrival every sample older than its
        stream's newest is lost — 65 % of the IMU of the 10 Hz log with frames
        re-sorted by ±150 ms. From here on the samples wait
        ``adaptive_reorder_window_s`` and leave in one time order (the
        ``reorder_window_s`` path). Holding only the disordered stream measured
        worse: an IMU held behind the other streams reads as a late IMU (health
        'failed', EKF gaps). Counted ``reorder_adopted``; the live service keeps 0."""
        self.reorder_window_s = self.adaptive_reorder_window_s
        self.counters["reorder_adopted"] += 1
        _log.info("time base: a stream arrived out of its own order; from %.3f s on, "
                  "samples are re-sorted over %.2f s", self._newest, self.reorder_window_s)

    def _release(self, final: bool) -> List[Sample]:
        if self._ready:
            out, self._ready = self._ready, []
            return out
        out: List[Sample] = []
        horizon = math.inf if final else self._newest - self.reorder_window_s
        heap = self._heap
        while heap and heap[0][0] <= horizon:
            time_s, _, sample = heapq.heappop(heap)
            key = _stream_id(sample)
            last = self._released.get(key)
            if last is not None and time_s <= last:
                self.counters["duplicate" if time_s == last else "late"] += 1
                continue
            if time_s < self._last_out:
                self.counters["late"] += 1  # older than what already left: keep order strict
                continue
            self._released[key] = time_s
            self._last_out = time_s
            out.append(sample)
        return out


def _stream_id(sample: Sample) -> tuple:
    """The stream of :func:`~companion.samples.stream_key` (type, message, instance)
    as a tuple: no string is formatted per sample."""
    return sample.__class__, sample.source, getattr(sample, "instance", 0)


def align(samples: Iterable[Sample], **kwargs) -> List[Sample]:
    """Batch helper: every sample ``samples`` releases, in release order."""
    aligner = TimeAligner(**kwargs)
    out: List[Sample] = []
    for sample in samples:
        out.extend(aligner.push(sample))
    out.extend(aligner.flush())
    return out
