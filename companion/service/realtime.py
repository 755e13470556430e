"""Real-time log playback: ``companion replay LOG --realtime [--speed X]``.

Plays a ``.tlog`` (or ``.bin``) at its own pace, times ``speed``, through the live
:class:`~.engine.Engine`, so MAVLink and Zenoh outputs look exactly as they would
on a vehicle: for SITL-less integration and dashboard testing. Receive times are
this machine's monotonic clock, as live.

With ``forward_log`` (default) the autopilot's own frames from the log are sent
out too (only those of the vehicle, never a ground station's commands), so a GCS
on ``mavlink_out`` sees the vehicle and our component side by side. A frame whose
every sample an injection drops (``--inject ahrs:loss@T``: the vehicle's ATTITUDE,
ATTITUDE_QUATERNION, AHRS2) is not forwarded: the GCS sees the loss too. Nothing is
requested from anyone (no stream requests: a log cannot answer them).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Optional, Sequence, Union

from .engine import Engine, zenoh_factory_from_config
from .runtime import Notifier, StopFlag

log = logging.getLogger("companion.service")

MAX_STAMP_JUMP_S = 10.0
DEFAULT_MAVLINK_OUT = "udpout:127.0.0.1:14551"


def run_realtime_replay(log_path: Union[str, Path], speed: float = 1.0, config=None,
                        injections: Sequence = (),
                        mavlink_out: Union[str, Sequence[str]] = DEFAULT_MAVLINK_OUT,
                        zenoh_config: Optional[str] = None, forward_log: bool = True,
                        stop: Optional[StopFlag] = None, install_signals: bool = True) -> int:
    """Play ``log_path`` out over MAVLink (every URL of ``mavlink_out``) and Zenoh;
    returns an exit code."""
    from mavlink_bridge.link import MavLink, load_signing_key
    from mavlink_bridge.logs import open_log

    from ..config import load_config

    if config is None:
        config = load_config()
    if not speed > 0:
        raise ValueError(f"--speed must be > 0, got {speed}")
    outs = [mavlink_out] if isinstance(mavlink_out, str) else list(mavlink_out or [DEFAULT_MAVLINK_OUT])
    stop = stop or StopFlag()
    if install_signals:
        stop.install()
    # a log cannot answer stream requests: ask nobody for anything
    config = dataclasses.replace(config, service=dataclasses.replace(config.service,
                                                                     request_streams=False))
    svc = config.service
    box = {}  # (a Zenoh setting that can never work raises here, before the link opens)
    factory = zenoh_factory_from_config(config, zenoh_config, lambda: box["e"].status(time.monotonic()))
    key = load_signing_key(svc.signing_key_file) if svc.signing_key_file else None
    link = MavLink(outs[0], component_id=svc.component_id, system_id=svc.system_id,
                   signing_key=key, signing_require=svc.signing_require,
                   signing_link_id=svc.signing_link_id, outputs=outs[1:],
                   flags=("--mavlink-out", "--mavlink-out"))
    removed = _ForwardFilter(injections).removed if injections else (lambda *_: False)
    engine = Engine(config, link=link, zenoh_factory=factory, injections=injections)
    box["e"] = engine
    source = open_log(Path(log_path))
    notifier = Notifier()
    notifier.notify("READY=1")
    if source.kind == "bin" and engine.sysid is None:
        engine.set_identity(1)  # DataFlash logs carry no MAVLink ids
    log.info("real-time playback of %s at %.2gx to %s", log_path, speed, ", ".join(outs))
    t0_log = t0_wall = last_stamp = None
    played = 0
    try:
        for msg, log_time in source:
            if stop:
                break
            # Pace by the receive stamps, skipping corrupt frames (their stamps are
            # garbage) and any stamp more than MAX_STAMP_JUMP_S off the last good one.
            good = (log_time == log_time and msg.get_type() != "BAD_DATA"
                    and (last_stamp is None or -1.0 < log_time - last_stamp < MAX_STAMP_JUMP_S))
            if good:
                last_stamp = log_time
                if t0_log is None:
                    t0_log, t0_wall = log_time, time.monotonic()
                due = t0_wall + (log_time - t0_log) / speed
                while not stop:
                    now = time.monotonic()
                    if now >= due:
                        break
                    engine.tick(now)
                    stop.event.wait(min(due - now, 0.02))
            now = time.monotonic()
            if source.kind == "bin":
                engine.on_samples(engine.decoder.decode(msg, now), now)
            else:
                engine.on_message(msg, now)
                if (forward_log and engine.target_component is not None
                        and msg.get_type() != "BAD_DATA"
                        and msg.get_srcSystem() == engine.target_system
                        and msg.get_srcComponent() == engine.target_component
                        and not removed(engine, msg, now)):
                    link.forward(msg.get_msgbuf())
            engine.tick(now)
            notifier.watchdog(now)
            played += 1
        engine.flush(time.monotonic())
    finally:
        notifier.notify("STOPPING=1")
        log.info("played %d messages; %d snapshots", played, engine.snapshots)
        engine.close()
        link.close()
        source.close()
    return 0


#: the vehicle's other attitude messages: silenced with its ATTITUDE (the pipeline's
#: AHRS), whether or not the pipeline reads them
AHRS_FOLLOWERS = ("ATTITUDE_QUATERNION", "AHRS2", "AHRS3")


class _ForwardFilter:
    """Which recorded vehicle frames an injected *loss* removes: the same injections
    on a decoder of their own, timed from the pipeline's first sample (as the
    pipeline's injector). A frame with no samples, or only perturbed ones, is still
    forwarded as recorded."""

    def __init__(self, injections):
        from mavlink_bridge.decode import Decoder

        from ..inject import Injector

        self.decoder = Decoder()
        self.injector = Injector(injections)
        self.ahrs_lost = False

    def removed(self, engine, msg, now: float) -> bool:
        start = engine.chain.injector.log_start_s()
        samples = self.decoder.decode(msg, now)
        if start is None:
            return False
        self.injector.set_log_start(start)
        mtype = msg.get_type()
        lost = bool(samples) and all(self.injector.apply(s) is None for s in samples)
        if mtype == "ATTITUDE":
            self.ahrs_lost = lost
        return lost or (mtype in AHRS_FOLLOWERS and self.ahrs_lost)


__all__ = ["run_realtime_replay"]
