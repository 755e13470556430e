"""``companion run --source mavsdk``: MAVSDK telemetry in, the same engine, Zenoh out,
and MAVLink out on every ``--mavlink-out`` (MAVSDK owns the input link).

Stream requests: the pymavlink path's SET_MESSAGE_INTERVAL set and rates, sent through
MAVSDK once the autopilot is found and again after a link loss; the answers are logged
once they are in (or after ``REQUEST_LOG_AFTER_S``); on ArduPilot, anything short of
all accepted adds the REQUEST_DATA_STREAM fallback, as on the pymavlink path.
"""

from __future__ import annotations

import logging
import time
from typing import Optional, Sequence

from mavlink_bridge.link import MAV_AUTOPILOT_ARDUPILOTMEGA

from .engine import Engine, zenoh_factory_from_config
from .runtime import Notifier, StopFlag, status_line

log = logging.getLogger("companion.service")

RECV_TIMEOUT_S = 0.02
#: MAVSDK retries a command a few times (about 3 s in all) before giving up on it
REQUEST_LOG_AFTER_S = 5.0


class _StreamRequests:
    """Sends the stream requests through the source and logs the answers once."""

    def __init__(self, source, svc, engine):
        self.source, self.svc, self.engine = source, svc, engine
        self.sent = 0
        self.deadline: Optional[float] = None

    def send(self, now: float) -> None:
        if not self.svc.request_streams:
            return
        self.sent = self.source.request_streams(self.svc.imu_rate_hz, self.svc.stream_rate_hz)
        self.engine.counters["interval_requests"] += self.sent
        self.deadline = now + REQUEST_LOG_AFTER_S

    def check(self, now: float) -> None:
        if self.deadline is None:
            return
        counts = self.source.request_counts()
        if sum(counts.values()) < self.sent and now < self.deadline:
            return
        self.deadline = None
        counts["unanswered"] += max(0, self.sent - sum(counts.values()))
        for key, value in counts.items():
            self.engine.counters[f"interval_{key}"] += value
        log.info("SET_MESSAGE_INTERVAL (MAVSDK): %d accepted, %d refused, %d unanswered",
                 counts["accepted"], counts["refused"], counts["unanswered"])
        if counts["accepted"] < self.sent and self.source.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
            self.engine.counters["data_stream_requests"] += self.source.request_data_streams(
                self.svc.imu_rate_hz, self.svc.stream_rate_hz)


def run_mavsdk_service(url: str, config, zenoh_config_file: Optional[str] = None,
                       mavlink_out: Sequence[str] = (), injections: Sequence = (),
                       stop: Optional[StopFlag] = None, install_signals: bool = True) -> int:
    """Run with MAVSDK as the input until SIGTERM/SIGINT (or ``stop``); the exit code."""
    from mavlink_bridge.link import MavLink, load_signing_key
    from mavlink_bridge.mavsdk_source import AUTOPILOT_COMPONENT, MavsdkSource

    stop = stop or StopFlag()
    if install_signals:
        stop.install()
    svc = config.service
    notifier = Notifier()
    if isinstance(mavlink_out, str):
        mavlink_out = [mavlink_out]
    box = {}
    # before any link opens: a Zenoh setting that can never work exits 2 at once
    factory = zenoh_factory_from_config(config, zenoh_config_file, lambda: box["e"].status(time.monotonic()))
    link = None
    if mavlink_out:
        key = load_signing_key(svc.signing_key_file) if svc.signing_key_file else None
        link = MavLink(mavlink_out[0], component_id=svc.component_id, system_id=svc.system_id,
                       signing_key=key, signing_require=svc.signing_require,
                       signing_link_id=svc.signing_link_id, outputs=mavlink_out[1:],
                       flags=("--mavlink-out", "--mavlink-out"))
    else:
        log.warning("--source mavsdk without --mavlink-out: no MAVLink output (Zenoh only)")
    engine = Engine(config, link=link, zenoh_factory=factory, injections=injections)
    box["e"] = engine
    if link is None and engine.zenoh is None and factory is not None:
        # Zenoh was the only output and its session failed: a service with no output at
        # all must not look alive (exit 1: systemd restarts it, the session may open then)
        log.error("zenoh: no session and no --mavlink-out: no output at all; exiting (1)")
        return 1
    source = MavsdkSource(url, component_id=svc.component_id, system_id=svc.system_id,
                          connect_timeout_s=1.0)
    requests = _StreamRequests(source, svc, engine)
    notifier.notify("READY=1")
    last_status = ""
    try:
        source.open()
        notifier.notify(f"STATUS=waiting for an autopilot on {url} (MAVSDK)")
        while not stop and not source.wait_autopilot(0.5):
            notifier.watchdog(time.monotonic())
        if stop:
            return 0
        engine.attach_vehicle(source.system_id, AUTOPILOT_COMPONENT, source.autopilot)
        requests.send(time.monotonic())
        while not stop:
            batch = source.get(RECV_TIMEOUT_S)
            was_ok = engine.link_ok or engine.last_rx is None
            for msg, t_rx in batch:
                engine.on_vehicle_message(msg, t_rx)
            now = time.monotonic()
            if batch and not was_ok:
                requests.send(now)  # the link came back: ask again, as the pymavlink path
            requests.check(now)
            engine.tick(now)
            notifier.watchdog(now)
            status = f"{status_line(engine)} (MAVSDK)"
            if status != last_status:
                notifier.notify(f"STATUS={status}")
                last_status = status
    finally:
        notifier.notify("STOPPING=1")
        if source.ignored:
            log.info("MAVSDK: not the autopilot's, ignored: %s", dict(source.ignored))
        engine.close()
        source.close()
        if link is not None:
            link.close()
    return 0
