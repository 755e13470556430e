"""Simulated flights turned into ALFA-like tlogs (issue 13), at run time.

The issue's owner scores the product on real CMU ALFA Carbon-Z flights rebuilt like
``shared/data/real/alfa_2hz/`` (its README). This module makes flights of the same
*form* from the JSBSim simulator, so the product can be tried across winds, seeds and
manoeuvres that ten real flights do not cover, against a known truth:

* the simulator flies a scenario with RAW_IMU, ATTITUDE and GLOBAL_POSITION_INT at
  20 Hz on one schedule (no scheduler or link jitter, no link latency: the ALFA tlogs'
  receive time *is* the autopilot time), then :func:`alfa_like_frames` keeps
* RAW_IMU at ALFA's irregular ~2.5 Hz (intervals drawn from the histogram measured on
  the ten alfa_2hz flights, :data:`IMU_INTERVALS_MS`), magnetometer and temperature
  fields zero, each written with the same-time ATTITUDE just before it;
* GPS_RAW_INT + GLOBAL_POSITION_INT at ALFA's ~4.1 Hz (:data:`GPS_INTERVALS_MS`), both
  from the autopilot's fused velocity (as ALFA's recorded ``local_position/velocity``),
  the same time and velocity in both, position the integral of that velocity from the
  first fix (ALFA's position is synthesised that way), GPI ``hdg`` = 65535;
* the autopilot's HEARTBEAT at 1 Hz; nothing else (no SCALED_IMU2, SCALED_PRESSURE,
  VFR_HUD, WIND, VIBRATION, no GCS heartbeat).

What is *not* ALFA-like, and cannot be with this simulator: the aircraft is JSBSim's
c172p (flown here at 38 m/s, banks up to 40°, turn rates up to ~12°/s), not a 1.5 m
foam Carbon-Z (10-20 m/s, turn rates to ~30°/s, faster roll dynamics); a 14 m/s wind
is therefore a smaller share of the airspeed than on ALFA; the sim's gyro keeps its
turn-on bias (ALFA's is ArduPilot's bias-corrected rate).
"""

from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path
from typing import List, Sequence

import numpy as np

from companion.sim import load_scenario
from companion.sim.scenario import Manoeuvre, WindLayer
from companion.testing.perturb import Frame, edited, read_frames

#: RAW_IMU intervals of the ten alfa_2hz flights (ms: count), measured with pymavlink
IMU_INTERVALS_MS = {100: 1, 150: 2, 200: 14, 250: 121, 300: 370, 350: 606, 400: 784, 450: 640,
                    500: 294, 550: 76, 600: 24, 650: 2}
#: GPS_RAW_INT (= GLOBAL_POSITION_INT) intervals of the same flights
GPS_INTERVALS_MS = {100: 2, 150: 56, 200: 1215, 250: 2849, 300: 641, 350: 19}
SOURCE_HZ = 20.0  # every ALFA interval is a multiple of 50 ms
IAS_M_S = 38.0
ALT_M = 1200.0
EARTH_R = 6378137.0


def _m(kind, **kw):
    return Manoeuvre(kind=kind, ias_m_s=kw.pop("ias_m_s", IAS_M_S), **kw)


#: scenario name -> manoeuvre list (the list repeats if the flight is longer)
SCENARIOS = {
    # turns both ways at 30-40° with short level legs between them
    "turns": (_m("level", duration_s=15.0), _m("turn", bank_deg=30.0, turn_deg=180.0),
              _m("level", duration_s=10.0), _m("turn", bank_deg=40.0, turn_deg=-270.0),
              _m("level", duration_s=10.0), _m("turn", bank_deg=35.0, turn_deg=360.0)),
    # long straight legs: the wind circle cannot be learned from one course
    "straight": (_m("level", duration_s=60.0), _m("turn", bank_deg=25.0, turn_deg=180.0),
                 _m("level", duration_s=60.0)),
    # a loiter: the flight starts rolling into a circle at t = 0 and keeps circling
    "loiter": (_m("turn", bank_deg=35.0, turn_deg=3600.0),),
    # climb and descent (airspeed on elevator), with a turn between them
    "climb_descent": (_m("level", duration_s=10.0),
                      _m("climb", alt_m=ALT_M + 120.0, throttle=1.0, ias_m_s=34.0),
                      _m("turn", bank_deg=30.0, turn_deg=180.0),
                      _m("descent", alt_m=ALT_M - 60.0, throttle=0.1, ias_m_s=40.0),
                      _m("level", duration_s=20.0)),
    # ALFA's engine failure: power cut after a turn, then a glide (airspeed on elevator)
    "engine_out": (_m("level", duration_s=15.0), _m("turn", bank_deg=30.0, turn_deg=-180.0),
                   _m("level", duration_s=10.0),
                   _m("rpm_reduction", throttle=0.0, ramp_s=1.0, duration_s=60.0)),
    # the simulator's traffic-pattern circuit (four 90° turns, a descent, a go-around)
    "pattern": (_m("level", duration_s=10.0),
                _m("pattern", bank_deg=30.0, leg_s=15.0, direction="right", descent_m=60.0)),
}
WIND_SPEEDS_M_S = (0.0, 5.0, 10.0, 14.0)


def wind_from_deg(seed: int, k: int) -> float:
    """A wind direction per (seed, grid index): spread round the compass, not fixed."""
    return float((37 + 97 * seed + 71 * k) % 360)


def source_scenario(name: str, wind_m_s: float, wind_from: float, turbulence: str,
                    heading_deg: float):
    """The scenario flown for one grid cell (20 Hz streams on one schedule, see module doc)."""
    base = load_scenario("rate_sweep")
    tel = dataclasses.replace(base.telemetry, imu_hz=SOURCE_HZ, attitude_hz=SOURCE_HZ,
                              global_position_hz=SOURCE_HZ, gps_msg_hz=5.0, sample_jitter_s=0.0,
                              link_latency_s=0.0, link_jitter_s=0.0, gcs_heartbeat=False,
                              vibration_hz=0.0, vfr_hud_hz=1.0, wind_hz=1.0)
    sensors = dataclasses.replace(
        base.sensors, imu=dataclasses.replace(base.sensors.imu, second_instance=False),
        vibration=dataclasses.replace(base.sensors.vibration, low_active_below_rpm=0.0),
        gps=dataclasses.replace(base.sensors.gps, rate_hz=5.0))
    winds = (WindLayer(0.0, wind_m_s, wind_from),) if wind_m_s > 0 else ()
    return dataclasses.replace(
        base, name=f"alfa_like_{name}", sim=dataclasses.replace(base.sim, integration_hz=100.0),
        telemetry=tel, sensors=sensors, manoeuvres=SCENARIOS[name],
        initial=dataclasses.replace(base.initial, alt_msl_m=ALT_M, ias_m_s=IAS_M_S, payload_kg=0.0,
                                    heading_deg=heading_deg),
        atmosphere=dataclasses.replace(base.atmosphere, turbulence=turbulence, wind=winds))


def _draw_times(t0_ms: int, t1_ms: int, hist: dict, rng: random.Random) -> List[int]:
    values, weights = list(hist), list(hist.values())
    out, t = [], t0_ms
    while t <= t1_ms:
        out.append(t)
        t += rng.choices(values, weights)[0]
    return out


def _boot_ms(f: Frame) -> int:
    msg = f.msg
    return int(round(msg.time_usec / 1000.0)) if hasattr(msg, "time_usec") else int(msg.time_boot_ms)


class _Stream:
    """One 20 Hz source stream by autopilot time (ms), for picking the sample nearest a time."""

    def __init__(self, frames: Sequence[Frame]):
        self.frames = {_boot_ms(f): f for f in frames}
        self.keys = np.array(sorted(self.frames))

    def nearest(self, ms: int):
        i = int(np.clip(np.searchsorted(self.keys, ms), 1, self.keys.size - 1))
        k = int(self.keys[i - 1] if ms - self.keys[i - 1] <= self.keys[i] - ms else self.keys[i])
        return k, self.frames[k]


def alfa_like_frames(frames: Sequence[Frame], seed: int) -> List[Frame]:
    """The ALFA-like frames (module doc) from a 20 Hz source flight's frames."""
    rng = random.Random(seed)
    imu, att, gpi = (_Stream([f for f in frames if f.kind == kind])
                     for kind in ("RAW_IMU", "ATTITUDE", "GLOBAL_POSITION_INT"))
    gps_template = next(f for f in frames if f.kind == "GPS_RAW_INT")
    first = next(f for f in frames if f.kind == "RAW_IMU")
    offset = first.t - _boot_ms(first) / 1000.0  # log time = autopilot time + const (no link lag)
    out: List[Frame] = []

    def at(ms):
        return offset + ms / 1000.0

    for ms in _draw_times(int(imu.keys[0]), int(imu.keys[-1]), IMU_INTERVALS_MS, rng):
        k, f_imu = imu.nearest(ms)
        ka, f_att = att.nearest(k)
        if abs(ka - k) > 10:
            continue
        out.append(dataclasses.replace(edited(f_att, time_boot_ms=k), t=at(k)))
        out.append(dataclasses.replace(edited(f_imu, xmag=0, ymag=0, zmag=0, temperature=0), t=at(k)))
    pos = None
    last = None
    for ms in _draw_times(int(gpi.keys[0]), int(gpi.keys[-1]), GPS_INTERVALS_MS, rng):
        k, f = gpi.nearest(ms)
        m = f.msg
        v = np.array([m.vx, m.vy, m.vz], float) / 100.0
        if pos is None:
            pos = np.array([math.radians(m.lat * 1e-7), math.radians(m.lon * 1e-7), m.alt / 1000.0])
        else:  # the integral of the recorded velocity (trapezoid), as ALFA's position
            dt = (k - last[0]) / 1000.0
            vm = 0.5 * (v + last[1])
            pos = pos + dt * np.array([vm[0] / EARTH_R, vm[1] / (EARTH_R * math.cos(pos[0])), -vm[2]])
        last = (k, v)
        lat, lon, alt = int(round(math.degrees(pos[0]) * 1e7)), int(round(math.degrees(pos[1]) * 1e7)), \
            int(round(pos[2] * 1000.0))
        cog = int(round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100.0)) % 36000
        gps = edited(gps_template, time_usec=k * 1000, fix_type=3, lat=lat, lon=lon, alt=alt, eph=120,
                     epv=200, vel=int(round(math.hypot(v[0], v[1]) * 100.0)), cog=cog, satellites_visible=10,
                     alt_ellipsoid=0, h_acc=0, v_acc=0, vel_acc=0)
        out.append(dataclasses.replace(gps, t=at(k)))
        rel = m.relative_alt + (alt - m.alt)
        out.append(dataclasses.replace(edited(f, lat=lat, lon=lon, alt=alt, relative_alt=rel, hdg=65535),
                                       t=at(k)))
    out.extend(f for f in frames if f.kind == "HEARTBEAT" and f.msg.get_srcSystem() != 255)
    return sorted(out, key=lambda f: f.t)  # stable: ATTITUDE stays just before its RAW_IMU


def alfa_like_from_tlog(src: Path, seed: int) -> List[Frame]:
    """Read a source flight's tlog and return its ALFA-like frames."""
    return alfa_like_frames(read_frames(src), seed)
