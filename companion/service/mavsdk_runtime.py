"""``companion run --source mavsdk``: MAVSDK telemetry in, the same engine, Zenoh out
(and MAVLink out on ``--mavlink-out`` when given, since MAVSDK owns the input link).
"""

from __future__ import annotations

import logging
import time
from typing import Optional, Sequence

from .engine import Engine, zenoh_factory_from_config
from .runtime import Notifier, StopFlag, _status_line

log = logging.getLogger("companion.service")

RECV_TIMEOUT_S = 0.02


def run_mavsdk_service(url: str, config, zenoh_config_file: Optional[str] = None,
                       mavlink_out: Optional[str] = None, injections: Sequence = (),
                       stop: Optional[StopFlag] = None, install_signals: bool = True) -> int:
    from mavlink_bridge.link import MavLink, load_signing_key
    from mavlink_bridge.mavsdk_source import MavsdkSource

    stop = stop or StopFlag()
    if install_signals:
        stop.install()
    svc = config.service
    notifier = Notifier()
    link = None
    if mavlink_out:
        key = load_signing_key(svc.signing_key_file) if svc.signing_key_file else None
        link = MavLink(mavlink_out, component_id=svc.component_id, system_id=svc.system_id,
                       signing_key=key, signing_require=svc.signing_require,
                       signing_link_id=svc.signing_link_id)
    source = MavsdkSource(url, component_id=svc.component_id, system_id=svc.system_id,
                          connect_timeout_s=1.0)
    box = {}
    factory = zenoh_factory_from_config(config, zenoh_config_file, lambda: box["e"].status(time.monotonic()))
    engine = Engine(config, link=link, zenoh_factory=factory, injections=injections)
    box["e"] = engine
    notifier.notify("READY=1")
    last_status = ""
    try:
        source.open()
        notifier.notify(f"STATUS=waiting for an autopilot on {url} (MAVSDK)")
        while not stop and not source.wait_autopilot(0.5):
            notifier.watchdog(time.monotonic())
        if stop:
            return 0
        engine.attach_vehicle(source.system_id, 1, source.autopilot)
        while not stop:
            batch = source.get(RECV_TIMEOUT_S)
            for msg, t_rx in batch:
                engine.on_vehicle_message(msg, t_rx)
            now = time.monotonic()
            engine.tick(now)
            notifier.watchdog(now)
            status = f"{_status_line(engine)} (MAVSDK)"
            if status != last_status:
                notifier.notify(f"STATUS={status}")
                last_status = status
    finally:
        notifier.notify("STOPPING=1")
        engine.close()
        source.close()
        if link is not None:
            link.close()
    return 0
