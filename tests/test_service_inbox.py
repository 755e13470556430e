"""The receiver thread's inbox: when the pipeline falls behind, the oldest frames go."""

import queue
from collections import Counter
from types import SimpleNamespace

from companion.service.runtime import StopFlag, ThreadedInput


class BurstLink:
    """Hands out frames 0..n-1 as fast as asked, then stops the receiver."""

    def __init__(self, n, stop):
        self.n, self.i, self.stop = n, 0, stop

    def recv(self, timeout):
        if self.i >= self.n:
            self.stop.event.set()
            return None
        self.i += 1
        return self.i - 1


def test_full_inbox_drops_the_oldest_frames_and_counts_them():
    stop = StopFlag()
    engine = SimpleNamespace(counters=Counter())
    source = ThreadedInput(BurstLink(12, stop), engine, stop, size=5)
    source.run()
    inbox = source.inbox
    kept = [inbox.get_nowait()[0] for _ in range(inbox.qsize())]
    assert kept == [7, 8, 9, 10, 11]  # the newest survive, in order
    assert engine.counters["inbox_dropped_oldest"] == 7
