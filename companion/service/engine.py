"""The service engine: input (MAVLink messages or ready samples) → decoder → the
same :class:`~companion.chain.SampleChain` replay uses → MAVLink and Zenoh outputs.

Input-agnostic, so the live link (:mod:`.runtime`), the MAVSDK source and the
real-time log playback (:mod:`.realtime`) share it. It reads no clock itself: the
caller passes ``now`` (its monotonic time) to every call.

Behaviour on the link (docs/service.md):

* **Identity.** The first autopilot HEARTBEAT (``[service] target_system`` or any)
  fixes the vehicle: its system id becomes ours unless ``system_id`` is set, its
  ``autopilot`` field tells ArduPilot from PX4. Nothing is sent before that; the
  frames that arrived before it (≤ ``EARLY_HOLD_S``, e.g. while a restarted service was
  still importing) are held and, once the vehicle is known, its own are run in order.
* **Streams.** MAV_CMD_SET_MESSAGE_INTERVAL for every message the pipeline reads;
  if the autopilot refuses or does not answer within ``ACK_TIMEOUT_S`` (:mod:`.interval_acks`) and it is
  ArduPilot, REQUEST_DATA_STREAM as a fallback. Whatever arrives is used.
* **Link loss / reboot.** No message for ``link_timeout_s``: inputs are stale — no
  ATTITUDE or values are published (never stale values), HEARTBEAT says STANDBY,
  Zenoh health says ``link.connected = false``. When data returns (or the time base
  sees the autopilot clock restart) the streams are requested again.
* **Two rates.** ATTITUDE / ATTITUDE_QUATERNION go out from the core's fast path
  (every primary-IMU epoch, ≤ ``attitude_rate_hz``; at a slow epoch before its work,
  ``Core.fast_before_slow``); NAMED_VALUE, COMPANION_SNAPSHOT, STATUSTEXT and Zenoh
  from its slow path's snapshots (``[core] slow_rate_hz``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import Counter, deque
from typing import Callable, Dict, List, Optional, Sequence

from ..core import FastOutput, Snapshot
from ..health_types import SENSORS, SensorHealth
from ..chain import SampleChain
from ..samples import ImuSample, Sample
from . import payloads as P
from .freshness import OutputFreshness
from .interval_acks import IntervalAcks
# (moved to zenoh_feed.py, beside what it builds; still importable from here)
from .zenoh_feed import zenoh_factory_from_config  # noqa: F401

log = logging.getLogger("companion.service")

#: primary-IMU autopilot time going back by more than this is a reboot
REBOOT_BACKSTEP_S = 1.0
NAN3 = (math.nan, math.nan, math.nan)
#: frames held until an autopilot HEARTBEAT fixes the vehicle (sent at 1 Hz: ≤ ~1 s of
#: data): age limit and count (2 s of a 200 Hz IMU link with its other streams)
EARLY_HOLD_S = 2.0
EARLY_HOLD_MAX = 2_000
#: an input processed later than this after arrival publishes nothing (.freshness)
STALE_OUTPUT_S = 0.5


def live_config(config):
    """The config with the live reorder window in place of the replay one."""
    tb = dataclasses.replace(config.timebase, reorder_window_s=config.service.reorder_window_s,
                             adaptive_reorder_window_s=0.0)  # live: never held (issue 15)
    return dataclasses.replace(config, timebase=tb)


class Engine:
    """The live service's glue: decoded MAVLink in, the shared SampleChain, MAVLink/Zenoh outputs out."""
    def __init__(self, config, link=None, zenoh_factory: Optional[Callable[[], object]] = None,
                 injections: Sequence = (), decoder=None):
        from mavlink_bridge.decode import Decoder

        self.config = config
        self.svc = config.service
        self.link = link
        self.counters: Counter = Counter()
        self.zenoh = None
        if zenoh_factory is not None:
            from .zenoh_feed import ZenohConfigError, session_error_passes

            try:
                self.zenoh = zenoh_factory()
            except ZenohConfigError:
                raise  # a setting that can never work: the command exits 2 naming it
            except Exception as exc:  # Zenoh trouble must not stop MAVLink output …
                if not session_error_passes(exc):  # … unless it can never work
                    raise ZenohConfigError(f"zenoh: cannot open session: {exc}") from exc
                self.counters["zenoh_errors"] += 1
                log.error("zenoh: cannot open session (%s); continuing without Zenoh", exc)
        self._now = 0.0  # the caller's time of the input being processed (fast outputs)
        #: the live runtime's time at handing over a batch (None: no staleness check)
        self.clock_now: Optional[float] = None
        self.chain = self._new_chain(live_config(config), injections)
        self.registry = self.chain.core.registry
        self.decoder = decoder if decoder is not None else Decoder()
        # vehicle
        self.target_system: Optional[int] = self.svc.target_system or None
        self.target_component: Optional[int] = None
        self.autopilot: Optional[int] = None
        self.sysid: Optional[int] = self.svc.system_id or None
        # link state
        self.last_rx: Optional[float] = None
        self.link_ok = False
        self._acks = IntervalAcks()
        self._last_raw_imu_s: Optional[float] = None
        self._injections = tuple(injections)
        #: (frame, arrival time) before the vehicle is known (issue 15: restart time)
        self._early: deque = deque(maxlen=EARLY_HOLD_MAX)
        self.freshness = OutputFreshness(STALE_OUTPUT_S, self.counters)
        # outputs
        self.latest: Optional[Snapshot] = None
        self.health: Optional[Dict[str, SensorHealth]] = None
        self._rates = NAN3
        self._primary_imu: Optional[int] = None
        self._lim_att = P.RateLimiter(self.svc.attitude_rate_hz)
        self._lim_named = P.RateLimiter(self.svc.named_value_rate_hz)
        self._lim_snap = P.RateLimiter(self.svc.snapshot_rate_hz)
        self._lim_hb = P.RateLimiter(self.svc.heartbeat_rate_hz)
        self._lim_z = P.RateLimiter(config.zenoh.rate_hz)
        self._lim_zh = P.RateLimiter(config.zenoh.health_rate_hz)
        self._last_mask: Optional[tuple] = None
        self._no_health = {s: SensorHealth(s) for s in SENSORS}  # before the first snapshot
        self._health_src: Optional[tuple] = None  # (health dict, link_ok) _health_key is of
        self._health_key: Optional[tuple] = None
        self.snapshots = 0
        #: HEARTBEAT sent by the caller's keep-alive thread instead of tick()
        self.external_heartbeat = False
        #: called with (snapshot, now) after the outputs went out (benchmarks, tests)
        self.on_snapshot: Optional[Callable[[Snapshot, float], None]] = None
        if self.sysid is not None:
            self.set_identity(self.sysid)

    # -- input: MAVLink ------------------------------------------------------
    def on_message(self, msg, now: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["bad_frames"] += 1
            self.decoder.decode(msg, now)  # counted there too
            return
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src_comp == self.svc.component_id and src_sys in (self.sysid, self.target_system):
            # our own frames looped back by a router: never the autopilot's data
            self.counters["own_frames_ignored"] += 1
            return
        if mtype == "HEARTBEAT":
            from mavlink_bridge.link import is_autopilot_heartbeat

            if is_autopilot_heartbeat(msg):
                self._on_autopilot_heartbeat(msg, now)
        if self.target_component is None:
            self._early.append((msg, now))
            return
        if src_sys != self.target_system or src_comp != self.target_component:
            self.counters["ignored_other_source"] += 1
            return
        self._on_vehicle_frame(msg, mtype, now)

    def _on_vehicle_frame(self, msg, mtype: str, now: float) -> None:
        self._on_link_data(now)
        if mtype == "COMMAND_ACK":
            self._on_ack(msg)
            return
        self.on_samples(self.decoder.decode(msg, now), now)

    def _on_autopilot_heartbeat(self, msg, now: float) -> None:
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if self.target_system is not None and src_sys != self.target_system:
            return
        if self.target_component is not None and src_comp != self.target_component:
            return
        if self.target_component is None:
            from mavlink_bridge.link import autopilot_family

            self.target_system, self.target_component = src_sys, src_comp
            self.autopilot = msg.autopilot
            log.info("autopilot found: system %d component %d, %s (MAV_AUTOPILOT %d, MAV_TYPE %d)",
                     src_sys, src_comp, autopilot_family(msg.autopilot), msg.autopilot, msg.type)
            if self.sysid is None:
                self.set_identity(src_sys)
            # held frames decode as they would live (the decoder reads the HEARTBEAT later)
            self.decoder.autopilot, self.decoder.system_id = msg.autopilot, src_sys
            self._on_link_data(now)
            self.request_streams(now)
            self._run_early_frames(now)
        elif msg.autopilot != self.autopilot:
            self.autopilot = msg.autopilot

    def _run_early_frames(self, now: float) -> None:
        """The vehicle's frames held before its first HEARTBEAT, in arrival order (at
        most EARLY_HOLD_S old): a restarted service starts from data that was waiting."""
        early, self._early = self._early, deque(maxlen=EARLY_HOLD_MAX)
        for msg, t_rx in early:
            if msg.get_srcSystem() != self.target_system \
                    or msg.get_srcComponent() != self.target_component:
                self.counters["ignored_other_source"] += 1
            elif now - t_rx > EARLY_HOLD_S or msg.get_type() == "COMMAND_ACK":
                self.counters["early_frames_expired"] += 1  # (an ack held: to old requests)
            else:
                self.counters["early_frames_used"] += 1
                self._on_vehicle_frame(msg, msg.get_type(), t_rx)

    def attach_vehicle(self, system_id: int, component_id: int, autopilot: Optional[int]) -> None:
        """Fix the vehicle without a HEARTBEAT (MAVSDK found it for us)."""
        self.target_system, self.target_component, self.autopilot = system_id, component_id, autopilot
        self.decoder.autopilot = autopilot
        if self.sysid is None:
            self.set_identity(system_id)

    def on_vehicle_message(self, msg, now: float) -> None:
        """A message known to come from the vehicle (MAVSDK path): decode and run."""
        self._on_link_data(now)
        self.on_samples(self.decoder.decode(msg, now), now)

    def set_identity(self, sysid: int) -> None:
        """Our system id (the autopilot's, or 1 for a DataFlash log without ids)."""
        self.sysid = sysid
        if self.link is not None:
            self.link.set_system_id(sysid)
        if self.zenoh is not None:
            try:
                self.zenoh.bind(sysid)
            except Exception as exc:  # Zenoh trouble must not stop MAVLink output
                self.counters["zenoh_errors"] += 1
                log.error("zenoh: cannot declare keys (%s); continuing without Zenoh", exc)
                self.zenoh = None

    def _on_link_data(self, now: float) -> None:
        if not self.link_ok and self.last_rx is not None:
            log.info("autopilot link back after %.1f s; restarting the pipeline and "
                     "requesting streams again", now - self.last_rx)
            self.counters["link_regained"] += 1
            self.link_ok = True
            self._restart_pipeline(carry_health=True)
            self.request_streams(now)
        self.link_ok = True
        self.last_rx = now

    def _restart_pipeline(self, carry_health: bool = False) -> None:
        """Fresh time base, estimators and health after a link loss or reboot.

        A gap in the *link* is not a sensor failure: carrying the state over would
        have the health monitor time out every sensor and hold them RECOVERING for
        its recovery delay, with no outputs meanwhile. The registry is unchanged.
        After a link loss (same boot) the new monitor is told which sensors had reported
        and which had failed (``HealthMonitor.carry_over``): a failed GPS stays failed.
        """
        self.counters["pipeline_restarts"] += 1
        old = self.chain.core.components
        self.chain = self._new_chain(self.chain.config, self._injections)
        for comp in self.chain.core.components if carry_health and self.health else ():
            if hasattr(comp, "carry_over"):  # with the monitor it replaces (its references)
                prev = next((c for c in old if type(c) is type(comp)), None)
                comp.carry_over(self.health, prev)
        self._primary_imu = None
        self._rates = NAN3
        for lim in (self._lim_att, self._lim_named, self._lim_snap, self._lim_z):
            lim.reset()

    def _new_chain(self, config, injections) -> SampleChain:
        chain = SampleChain(config, injections, on_fast=self._publish_fast)
        # a slow epoch's ATTITUDE is the fast path's, sent before the slow epoch's work
        # (its latency, issue 15); with an IMU too slow for that, the slow epoch's own,
        # sent before the health monitor's work
        chain.core.fast_before_slow = True
        chain.core.fast_first = True
        return chain

    def _on_ack(self, msg) -> None:
        from mavlink_bridge.link import mavlink

        self._acks.on_ack(msg, mavlink)

    # -- input: samples ------------------------------------------------------
    def on_samples(self, samples: Sequence[Sample], now: float) -> None:
        for sample in samples:
            if isinstance(sample, ImuSample):
                if self._primary_imu is None:
                    self._primary_imu = sample.instance
                if sample.instance == self._primary_imu:
                    self._rates = sample.gyro_rad_s
                    self._check_reboot(sample.time_s, now)
            self._now = now
            for snap in self.chain.push(sample):
                self._publish(snap, now)

    def _check_reboot(self, raw_time_s: float, now: float) -> None:
        """Primary-IMU autopilot time went back by > REBOOT_BACKSTEP_S: the autopilot
        restarted. Restart the pipeline and ask for the streams again."""
        last = self._last_raw_imu_s
        if not math.isfinite(raw_time_s):
            return
        self._last_raw_imu_s = raw_time_s
        if last is None or raw_time_s >= last - REBOOT_BACKSTEP_S:
            return
        log.warning("autopilot clock restarted (%.1f s -> %.1f s): reboot; restarting the "
                    "pipeline and requesting streams again", last, raw_time_s)
        self.counters["autopilot_reboots"] += 1
        self._restart_pipeline()
        self.request_streams(now)

    # -- stream requests -----------------------------------------------------
    def request_streams(self, now: float) -> None:
        if self.link is None or not self.svc.request_streams or self.target_component is None:
            return
        sent = self.link.request_message_intervals(self.target_system, self.target_component,
                                                   self.autopilot, self.svc.imu_rate_hz,
                                                   self.svc.stream_rate_hz)
        self.counters["interval_requests"] += sent
        # from when they left (an input read late, e.g. held before the HEARTBEAT, is older)
        self._acks.sent_round(sent, now if self.clock_now is None else max(now, self.clock_now))

    def _check_acks(self, now: float, backlog: bool) -> None:
        from mavlink_bridge.link import MAV_AUTOPILOT_ARDUPILOTMEGA

        if not self._acks.needs_fallback(now, backlog):
            return
        if self.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and self.link is not None:
            self.counters["data_stream_requests"] += self.link.request_data_streams(
                self.target_system, self.target_component, self.svc.imu_rate_hz,
                self.svc.stream_rate_hz)

    # -- periodic ------------------------------------------------------------
    def heartbeat(self, now: float) -> None:
        """HEARTBEAT when due (any thread: the link serialises sends)."""
        if self.link is not None and self.link.ready and self._lim_hb.ready(now):
            self.link.send_heartbeat(P.system_status(self.health, self.link_ok))

    def tick(self, now: float, backlog: bool = False) -> None:
        """Periodic work. ``backlog``: input is queued but not processed yet, so a
        quiet spell is our own delay, not a lost link."""
        if (not backlog and self.last_rx is not None and self.link_ok
                and now - self.last_rx > self.svc.link_timeout_s):
            self.link_ok = False
            self.counters["link_lost"] += 1
            log.warning("no data from the autopilot for %.1f s: inputs stale, outputs paused",
                        now - self.last_rx)
            self._zenoh_health(now, force=True)
        self._check_acks(now, backlog)
        if not self.external_heartbeat:
            self.heartbeat(now)
        self._zenoh_health(now, force=False)

    # -- outputs -------------------------------------------------------------
    def flush(self, now: float) -> None:
        """End of input (a log played out): publish what the time base still holds."""
        self._now = now
        for snap in self.chain.flush():
            self._publish(snap, now)

    def _sends_attitude(self, snap) -> bool:
        """``[service] attitude_output``: while the autopilot's AHRS feeds the virtual
        roll/pitch, "fallback" sends no ATTITUDE, so clients that merge every component
        of a system (MAVSDK's Telemetry) see only the autopilot's (docs/service.md)."""
        mode = self.svc.attitude_output
        if mode == "fallback":
            return "ahrs" not in (snap.labels.get("roll_source"), snap.labels.get("pitch_source"))
        return mode == "always"

    def _publish(self, snap: Snapshot, now: float) -> None:
        self.latest = snap
        self.health = dict(snap.health)
        self.snapshots += 1
        t_ms = P.time_boot_ms(snap.time_s)
        fresh = not self._stale(now)
        link = self.link if self.link is not None and self.link.ready else None
        rates = tuple(self._rates)
        if link is not None:
            with link.batch():  # one write for the NAMED_VALUE set (issue 15)
                if fresh and self._lim_named.ready(snap.time_s):
                    for name, value, as_int in P.named_values(self.registry, snap):
                        if as_int:
                            link.send_named_int(t_ms, name, int(value))
                        else:
                            link.send_named_float(t_ms, name, value)
            if fresh and self._lim_snap.ready(snap.time_s):
                for page in P.snapshot_pages(self.registry, snap):
                    link.send_snapshot(page)
            for event in snap.events:
                severity, text = P.statustext(event, self.svc.statustext_prefix)
                link.send_statustext(severity, text)
        for event in snap.events:
            log.info("health: %s -> %s (%s)", event.sensor, event.state, event.reason)
        if self.zenoh is not None:
            sysid = self.sysid or 0
            for event in snap.events:
                self.zenoh.put("events", P.event_json(sysid, event))
            if fresh and self._lim_z.ready(snap.time_s):
                att_json = P.attitude_json(sysid, snap, rates)
                if att_json is not None:
                    self.zenoh.put("attitude", att_json)
                self.zenoh.put("estimates", P.estimates_json(sysid, snap))
            self._zenoh_health(now, force=bool(snap.events))
        if self.on_snapshot is not None:
            self.on_snapshot(snap, now)

    def _publish_fast(self, out: FastOutput) -> None:
        """The fast path's output (every epoch): ATTITUDE + ATTITUDE_QUATERNION."""
        link = self.link if self.link is not None and self.link.ready else None
        if link is None:
            return
        att = P.virtual_attitude(out) if self._sends_attitude(out) else None
        if att is None or self._stale(self._now) or not self._lim_att.ready(out.time_s):
            return
        roll, pitch, heading = att
        t_ms = P.time_boot_ms(out.time_s)
        rates = tuple(self._rates)
        with link.batch():  # the pair in one write (issue 15)
            link.send_attitude(t_ms, roll, pitch, math.nan if heading is None else heading, rates)
            if heading is not None:
                from mavlink_bridge.link import euler_to_quaternion

                link.send_attitude_quaternion(t_ms, euler_to_quaternion(roll, pitch, heading),
                                              rates)
        self.counters["attitude_sent"] += 1

    def _stale(self, arrived: float) -> bool:
        """The input that arrived at ``arrived`` is too old to publish from (counted)."""
        return self.freshness.stale(self.clock_now, arrived)

    def _zenoh_health(self, now: float, force: bool) -> None:
        if self.zenoh is None:
            return
        health = self.health
        if health is None:
            health = self._no_health
        # tick() calls this on every pass of the main loop; the verdicts only change
        # with a snapshot (a new dict) or the link state, so the key is kept until then
        src = self._health_src
        if src is None or src[0] is not health or src[1] != self.link_ok:
            self._health_src = (health, self.link_ok)
            self._health_key = (P.health_bitmask(health), self.link_ok,
                                tuple(h.state for h in health.values()))
        key = self._health_key
        changed = key != self._last_mask
        if force or changed or self._lim_zh.ready(now):
            self._last_mask = key
            self.zenoh.put("health", P.health_json(self.sysid or 0, health, self.latest,
                                                   self.link_state(now)))

    # -- status (Zenoh queryable; any thread) --------------------------------
    def link_state(self, now: Optional[float] = None) -> dict:
        from mavlink_bridge.link import autopilot_family

        age = None if (now is None or self.last_rx is None) else round(now - self.last_rx, 3)
        return {"connected": self.link_ok, "age_s": age, "target_system": self.target_system,
                "target_component": self.target_component,
                "autopilot": autopilot_family(self.autopilot) if self.autopilot is not None else None}

    def status(self, now: Optional[float] = None) -> dict:
        from ..config import config_to_dict

        snap = self.latest
        out = {"schema": P.SCHEMA_VERSION, "sysid": self.sysid, "link": self.link_state(now),
               "channels": P.channels_json(self.registry),
               "layout_crc": P.layout_crc(self.registry),
               "config": config_to_dict(self.config),
               "counters": self.counters_dict()}
        if snap is not None:
            out["snapshot"] = {"time_boot_s": round(snap.time_s, 6), "values": dict(snap.values),
                               "labels": dict(snap.labels),
                               "health": P.health_json(self.sysid or 0, snap.health, snap, {})["sensors"],
                               "bitmask": P.health_bitmask(snap.health)}
        else:
            out["snapshot"] = None
        return out

    def counters_dict(self) -> dict:
        out = {"service": dict(self.counters), "snapshots": self.snapshots,
               "decode": self.decoder.stats.to_dict() if hasattr(self.decoder, "stats") else {},
               "pipeline": self.chain.counters()}
        if self.link is not None:
            out["link"] = dict(self.link.counters)
            if self.link.signing:
                out["signing"] = self.link.signing_counters()
        return out

    def close(self) -> None:
        if self.zenoh is not None:
            self.zenoh.close()
            self.zenoh = None


__all__: List[str] = ["Engine", "live_config", "zenoh_factory_from_config"]
