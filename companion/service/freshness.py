"""Whether an input is still fresh enough to publish from, and telling the operator
when the service stops keeping up.

An input processed more than ``limit_s`` after it arrived (held, or queued behind a
long step) updates the state but publishes nothing: stale values on the link would be
worse than none. A steady backlog would then silence every output, so the pause is
logged when it starts and when it ends, and shown in the service's status line."""

from __future__ import annotations

import logging
from collections import Counter

log = logging.getLogger("companion.service")


class OutputFreshness:
    """The stale-input rule of the live outputs, with its pause announced once."""

    __slots__ = ("limit_s", "counters", "paused", "_skipped_at_pause", "_worst_lag_s")

    def __init__(self, limit_s: float, counters: Counter):
        self.limit_s = limit_s
        self.counters = counters
        #: outputs are being withheld (the last input checked was stale)
        self.paused = False
        self._skipped_at_pause = 0
        self._worst_lag_s = 0.0

    def stale(self, clock_now, arrived: float) -> bool:
        """The input that arrived at ``arrived`` is older than ``limit_s`` at
        ``clock_now`` (None: no clock, never stale); each withheld output is counted
        (``stale_outputs_skipped``: an ATTITUDE, or a snapshot's output set)."""
        lag = 0.0 if clock_now is None else clock_now - arrived
        if lag > self.limit_s:
            self.counters["stale_outputs_skipped"] += 1
            self._worst_lag_s = max(self._worst_lag_s, lag)
            if not self.paused:
                self.paused = True
                self._skipped_at_pause = self.counters["stale_outputs_skipped"] - 1
                self.counters["output_pauses"] += 1
                log.warning("inputs %.2f s late (limit %.2f s): outputs paused until the "
                            "service catches up (state still updated)", lag, self.limit_s)
            return True
        if self.paused:
            self.paused = False
            log.warning("outputs resumed: %d withheld while inputs were up to %.2f s late",
                        self.counters["stale_outputs_skipped"] - self._skipped_at_pause,
                        self._worst_lag_s)
            self._worst_lag_s = 0.0
        return False
