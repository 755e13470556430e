"""``companion run``: the long-running service process.

The main thread runs the pipeline: it reads a ``udpin`` link's socket itself
(:class:`PolledInput`), any other link through a receiver thread's inbox
(:class:`ThreadedInput`), then does the periodic work; a keep-alive thread sends
HEARTBEAT and the watchdog. There are no locks on the estimation path; Zenoh answers
status queries on its own threads from references the main loop swaps atomically.

systemd: ``READY=1`` once the link is open, ``WATCHDOG=1`` at half of
``WatchdogSec`` (from ``WATCHDOG_USEC``), ``STATUS=`` lines, ``STOPPING=1`` on
SIGTERM; all no-ops outside systemd. SIGTERM/SIGINT end the loop within one
receive timeout; the Zenoh liveliness token is undeclared on the way out.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import threading
import time
from collections import deque
from typing import Optional, Sequence

from . import design_store

# .engine (the pipeline: scipy, filterpy — most of the start-up's CPU) is imported by
# run_service once the link is open, so that the autopilot's frames wait in the socket
# meanwhile (the engine holds those before its HEARTBEAT): issue 15, restart time

log = logging.getLogger("companion.service")

RECV_TIMEOUT_S = 0.02
OPEN_RETRY_S = 2.0
#: frames held between the receiver thread and the pipeline (about 5 s at 5x a typical
#: 200 msg/s link); beyond it the OLDEST frames are dropped and counted, so a slow
#: pipeline degrades by losing old input, never by publishing stale outputs
INBOX_SIZE = 5_000
#: a main loop making no progress for this long stops the watchdog (systemd restarts us)
STALL_LIMIT_S = 30.0
#: wake-up period of the keep-alive thread (HEARTBEAT, watchdog, standby reads)
KEEPALIVE_PERIOD_S = 0.05
#: a polled link not read by the main loop for this long is drained by the keep-alive thread
STANDBY_S = 0.05


class Notifier:
    """sd_notify through the ``sdnotify`` package; silent when not under systemd."""

    def __init__(self) -> None:
        self._n = None
        if os.environ.get("NOTIFY_SOCKET"):
            try:
                import sdnotify

                self._n = sdnotify.SystemdNotifier()
                if self._n.socket is not None:
                    # never block the MAVLink loop on a slow reader: drop instead
                    self._n.socket.setblocking(False)
            except ImportError:  # pragma: no cover - it is a dependency
                log.warning("sdnotify not installed: no systemd readiness/watchdog")
        usec = os.environ.get("WATCHDOG_USEC")
        self.watchdog_period = int(usec) / 2e6 if usec and usec.isdigit() and int(usec) > 0 else None
        self._next_wd = 0.0

    def notify(self, text: str) -> None:
        if self._n is not None:
            self._n.notify(text)

    def watchdog(self, now: float) -> None:
        if self.watchdog_period is not None and now >= self._next_wd:
            self._next_wd = now + self.watchdog_period
            self.notify("WATCHDOG=1")


class StopFlag:
    """Set by SIGTERM/SIGINT (or by a caller, e.g. a test thread)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: Optional[int] = None

    def install(self) -> None:
        def handler(signum, _frame):
            self.signal = signum
            self.event.set()

        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, handler)

    def __bool__(self) -> bool:
        return self.event.is_set()


def open_link(url: str, config, stop: StopFlag, notifier: Notifier, outputs: Sequence[str] = ()):
    """Open the MAVLink connection (and the extra outputs), retrying (a TCP autopilot
    may not be up yet)."""
    from mavlink_bridge.link import MavLink, load_signing_key

    svc = config.service
    key = load_signing_key(svc.signing_key_file) if svc.signing_key_file else None
    while not stop:
        try:
            return MavLink(url, component_id=svc.component_id, system_id=svc.system_id,
                           signing_key=key, signing_require=svc.signing_require,
                           signing_link_id=svc.signing_link_id, outputs=outputs)
        except OSError as exc:  # a missing device, a refused connection: may pass
            # (a ValueError - a bad URL, no pyserial - never will: raised, exit 2)
            log.warning("%s; retrying in %.0f s", exc, OPEN_RETRY_S)
            notifier.notify(f"STATUS=waiting for {url}")
            notifier.watchdog(time.monotonic())
            stop.event.wait(OPEN_RETRY_S)
    return None


def run_service(mavlink_url: str, config, zenoh_config_file: Optional[str] = None,
                injections: Sequence = (), stop: Optional[StopFlag] = None,
                install_signals: bool = True, mavlink_out: Sequence[str] = ()) -> int:
    """Run until SIGTERM/SIGINT (or ``stop`` is set). Returns the exit code."""
    stop = stop or StopFlag()
    if install_signals:
        stop.install()
    notifier = Notifier()
    design_store.install()  # a restart reuses the pre-filter designs (seconds at 200 Hz)
    if config.prefilter.enabled and config.prefilter.compiled:
        # the compiled pre-filter kernels load (or, the first time, compile) during the
        # start-up, not at the first filtered IMU sample. Not deferred to after the first
        # output (tried, issue 15): numba's cache load holds the GIL for ~0.1-0.2 s at a
        # time, which then came out as an ATTITUDE latency spike
        from ..prefilter import compiled

        compiled.load_in_background()
    from .engine import Engine, zenoh_factory_from_config

    engine_box = {}
    # a Zenoh setting that can never work: ZenohConfigError, exit 2 (service.cli), at
    # once - not after a missing MAVLink device has been retried for as long as it takes
    factory = zenoh_factory_from_config(config, zenoh_config_file,
                                        lambda: engine_box["e"].status(time.monotonic()))
    link = open_link(mavlink_url, config, stop, notifier, outputs=mavlink_out)
    if link is None:
        return 0
    try:
        engine = Engine(config, link=link, zenoh_factory=factory, injections=injections)
    except BaseException:
        link.close()
        raise
    engine_box["e"] = engine
    log.info("listening on %s as component %d; %d output channels%s", mavlink_url,
             config.service.component_id, len(engine.registry),
             "".join(f"; also publishing to {u}" for u in mavlink_out))
    engine.external_heartbeat = True
    progress = {"t": time.monotonic()}
    if link.pollable:  # frames of streams the pipeline does not read are not parsed
        link.only_messages(engine.decoder.message_types)
    source = PolledInput(link, engine) if link.pollable else ThreadedInput(link, engine, stop)
    threads = [threading.Thread(target=_keepalive, args=(engine, notifier, stop, progress, source),
                                daemon=True, name="keepalive")]
    if isinstance(source, ThreadedInput):
        threads.append(threading.Thread(target=source.run, daemon=True, name="mavlink-rx"))
    for t in threads:
        t.start()
    notifier.notify("READY=1")
    notifier.notify(f"STATUS=listening on {mavlink_url}")
    last_status = ""
    profiler = _MainLoopProfiler.from_env()
    try:
        while not stop:
            batch = source.take(RECV_TIMEOUT_S)
            for msg, t_rx in batch:
                # per message: one queued behind a long step is judged when it runs
                engine.clock_now = time.monotonic()  # what is older publishes nothing (stale)
                engine.on_message(msg, t_rx)
                progress["t"] = time.monotonic()
            now = time.monotonic()
            progress["t"] = now
            depth = source.depth()
            engine.counters["inbox_depth"] = depth  # the backlog, reported in status
            if depth > engine.counters.get("inbox_depth_max", 0):
                engine.counters["inbox_depth_max"] = depth
            engine.tick(now, backlog=depth > 0)
            status = status_line(engine)
            if status != last_status:
                notifier.notify(f"STATUS={status}")
                last_status = status
    finally:
        stop.event.set()
        if profiler is not None:
            profiler.dump()
        for t in threads:
            t.join(timeout=2.0)
        notifier.notify("STOPPING=1")
        log.info("stopping (%s); counters: %s",
                 signal.Signals(stop.signal).name if stop.signal else "requested",
                 engine.counters_dict().get("service"))
        engine.close()
        link.close()
    return 0


class ThreadedInput:
    """Any link: a receiver thread reads it frame by frame into a bounded inbox with
    each frame's arrival time, so a slow pipeline step (a filter design, a GC pause)
    loses nothing; beyond INBOX_SIZE the oldest frames are dropped and counted."""

    def __init__(self, link, engine, stop: StopFlag, size: int = INBOX_SIZE) -> None:
        self.link, self.engine, self.stop = link, engine, stop
        self.inbox: "queue.Queue" = queue.Queue(maxsize=size)

    def run(self) -> None:
        """The receiver thread."""
        inbox = self.inbox
        while not self.stop:
            msg = self.link.recv(0.05)
            if msg is None:
                continue
            item = (msg, time.monotonic())
            while True:
                try:
                    inbox.put_nowait(item)
                    break
                except queue.Full:
                    try:
                        inbox.get_nowait()  # drop the oldest frame, keep the newest
                        self.engine.counters["inbox_dropped_oldest"] += 1
                    except queue.Empty:
                        pass

    def take(self, timeout_s: float) -> list:
        """The main loop's next batch: the first frame within ``timeout_s``, then all queued (≤ 500)."""
        batch = []
        try:
            batch.append(self.inbox.get(timeout=timeout_s))
            while len(batch) < 500:
                batch.append(self.inbox.get_nowait())
        except queue.Empty:
            pass
        return batch

    def depth(self) -> int:
        return self.inbox.qsize()

    def standby(self, now: float) -> None:
        """(the receiver thread reads all along)"""


class PolledInput:
    """A ``udpin`` link (``MavLink.pollable``): the main loop waits on the socket and
    reads every waiting datagram itself, with no receiver thread (issue 15: a thread
    woken per datagram and a queue hand-off per frame cost more CPU than the frames'
    decoding). While the main loop is busy (a pipeline step of more than STANDBY_S:
    a filter design, a GC pause) the keep-alive thread drains the socket into an inbox
    with the frames' arrival times (to STANDBY_S), so the kernel buffer never overflows and
    no frame is lost; the main loop takes the inbox first, then the socket, so frames stay
    in arrival order. Beyond INBOX_SIZE the oldest frames are dropped and counted."""

    def __init__(self, link, engine, size: int = INBOX_SIZE) -> None:
        self.link, self.engine, self.size = link, engine, size
        self.inbox: deque = deque()
        self._lock = threading.Lock()
        self._last_poll = time.monotonic()

    def take(self, timeout_s: float) -> list:
        """The main loop's next batch: every frame waiting, after at most ``timeout_s``."""
        if not self.inbox:
            self.link.wait_readable(timeout_s)
        with self._lock:
            self._last_poll = time.monotonic()
            batch = list(self.inbox)
            self.inbox.clear()
            self.link.read_datagrams(batch)
        return batch

    def depth(self) -> int:
        return len(self.inbox)

    def standby(self, now: float) -> None:
        """Keep-alive thread: drain the socket while the main loop has not read it for STANDBY_S."""
        if now - self._last_poll < STANDBY_S or not self._lock.acquire(blocking=False):
            return
        try:
            if time.monotonic() - self._last_poll < STANDBY_S:
                return
            inbox = self.inbox
            self.link.read_datagrams(inbox)
            over = len(inbox) - self.size
            if over > 0:  # keep the newest frames
                for _ in range(over):
                    inbox.popleft()
                self.engine.counters["inbox_dropped_oldest"] += over
        finally:
            self._lock.release()


def _keepalive(engine, notifier: Notifier, stop: StopFlag, progress: dict, source) -> None:
    """HEARTBEAT and the systemd watchdog from their own thread: a pipeline step that
    takes seconds must not silence us on the link or get us killed; a main loop
    stuck for STALL_LIMIT_S stops the watchdog, and systemd restarts the service.
    It also keeps a polled link's socket drained while the main loop is busy."""
    while not stop:
        now = time.monotonic()
        engine.heartbeat(now)
        if now - progress["t"] < STALL_LIMIT_S:
            notifier.watchdog(now)
        source.standby(now)
        stop.event.wait(KEEPALIVE_PERIOD_S)


class _MainLoopProfiler:
    """``COMPANION_PROFILE=FILE``: cProfile of the main loop (the pipeline thread), from
    the first SIGUSR1 (a benchmark sends it when its timed period starts, so the
    warm-up's filter designs stay out) to the end; the stats go to FILE (pstats)."""

    def __init__(self, path: str) -> None:
        import cProfile

        self.path = path
        self.prof = cProfile.Profile()
        self.started = False
        signal.signal(signal.SIGUSR1, self._start)

    @classmethod
    def from_env(cls) -> Optional["_MainLoopProfiler"]:
        path = os.environ.get("COMPANION_PROFILE")
        return cls(path) if path and threading.current_thread() is threading.main_thread() else None

    def _start(self, _signum, _frame) -> None:
        if not self.started:  # signal handlers run in the main thread: the loop's
            self.started = True
            self.prof.enable()

    def dump(self) -> None:
        """Write the stats; an unwritable FILE is logged, never raised: dump runs in
        the shutdown path, and an exception there skipped the engine's close (the
        process hung on its threads)."""
        if self.started:
            self.prof.disable()
            try:
                self.prof.dump_stats(self.path)
            except OSError as exc:
                log.error("COMPANION_PROFILE: cannot write %s: %s", self.path, exc)


def status_line(engine) -> str:
    if engine.target_system is None:
        return "waiting for an autopilot HEARTBEAT"
    if not engine.link_ok:
        return f"autopilot {engine.target_system}: link lost, inputs stale"
    if engine.freshness.paused:
        return f"autopilot {engine.target_system}: running, outputs paused (inputs late)"
    return f"autopilot {engine.target_system}: running"


__all__ = ["run_service", "StopFlag", "Notifier"]
