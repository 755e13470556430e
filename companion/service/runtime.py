"""``companion run``: the long-running service process.

One thread does everything MAVLink (receive with a short timeout, then the periodic
work), so there are no locks on the estimation path; Zenoh answers status queries
on its own threads from references the main loop swaps atomically.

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
from typing import Optional, Sequence

from . import design_store
from .engine import Engine, zenoh_factory_from_config

log = logging.getLogger("companion.service")

RECV_TIMEOUT_S = 0.02
OPEN_RETRY_S = 2.0
#: frames held between the receiver thread and the pipeline (about 5 s at 5x a typical
#: 200 msg/s link); beyond it the OLDEST frames are dropped and counted, so a slow
#: pipeline degrades by losing old input, never by publishing stale outputs
INBOX_SIZE = 5_000
#: a main loop making no progress for this long stops the watchdog (systemd restarts us)
STALL_LIMIT_S = 30.0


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
        except (OSError, ValueError) as exc:
            if "pyserial" in str(exc):
                raise  # an incomplete install: retrying will not help
            log.warning("cannot open %s (%s); retrying in %.0f s", url, exc, OPEN_RETRY_S)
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
        # the compiled pre-filter kernels load (or, the first time, compile) while the
        # link opens and the autopilot is found, not at the first filtered IMU sample
        from ..prefilter import compiled

        compiled.load_in_background()
    link = open_link(mavlink_url, config, stop, notifier, outputs=mavlink_out)
    if link is None:
        return 0
    engine_box = {}
    factory = zenoh_factory_from_config(config, zenoh_config_file,
                                        lambda: engine_box["e"].status(time.monotonic()))
    engine = Engine(config, link=link, zenoh_factory=factory, injections=injections)
    engine_box["e"] = engine
    log.info("listening on %s as component %d; %d output channels%s", mavlink_url,
             config.service.component_id, len(engine.registry),
             "".join(f"; also publishing to {u}" for u in mavlink_out))
    engine.external_heartbeat = True
    inbox: "queue.Queue" = queue.Queue(maxsize=INBOX_SIZE)
    progress = {"t": time.monotonic()}
    threads = [threading.Thread(target=_receive, args=(link, inbox, stop, engine), daemon=True,
                                name="mavlink-rx"),
               threading.Thread(target=_keepalive, args=(engine, notifier, stop, progress),
                                daemon=True, name="keepalive")]
    for t in threads:
        t.start()
    notifier.notify("READY=1")
    notifier.notify(f"STATUS=listening on {mavlink_url}")
    last_status = ""
    try:
        while not stop:
            batch = []
            try:
                batch.append(inbox.get(timeout=RECV_TIMEOUT_S))
                while len(batch) < 500:
                    batch.append(inbox.get_nowait())
            except queue.Empty:
                pass
            for msg, t_rx in batch:
                engine.on_message(msg, t_rx)
                progress["t"] = time.monotonic()
            now = time.monotonic()
            progress["t"] = now
            depth = inbox.qsize()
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
        for t in threads:
            t.join(timeout=2.0)
        notifier.notify("STOPPING=1")
        log.info("stopping (%s); counters: %s",
                 signal.Signals(stop.signal).name if stop.signal else "requested",
                 engine.counters_dict().get("service"))
        engine.close()
        link.close()
    return 0


def _receive(link, inbox, stop: StopFlag, engine) -> None:
    """Receiver thread: read the link into the inbox with each frame's arrival time,
    so a slow pipeline step (a filter design, a GC pause) loses nothing."""
    while not stop:
        msg = link.recv(0.05)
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
                    engine.counters["inbox_dropped_oldest"] += 1
                except queue.Empty:
                    pass


def _keepalive(engine, notifier: Notifier, stop: StopFlag, progress: dict) -> None:
    """HEARTBEAT and the systemd watchdog from their own thread: a pipeline step that
    takes seconds must not silence us on the link or get us killed; a main loop
    stuck for STALL_LIMIT_S stops the watchdog, and systemd restarts the service."""
    while not stop:
        now = time.monotonic()
        engine.heartbeat(now)
        if now - progress["t"] < STALL_LIMIT_S:
            notifier.watchdog(now)
        stop.event.wait(0.05)


def status_line(engine: Engine) -> str:
    if engine.target_system is None:
        return "waiting for an autopilot HEARTBEAT"
    if not engine.link_ok:
        return f"autopilot {engine.target_system}: link lost, inputs stale"
    return f"autopilot {engine.target_system}: running"


__all__ = ["run_service", "StopFlag", "Notifier"]
