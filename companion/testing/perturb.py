"""Perturb real ``.tlog`` files the way the field does (issues 13/14), at run time.

A log from the field is rarely the clean 10 Hz recording a product is tuned on:
ground stations record receive times that jitter, links deliver a whole stream
late, a GCS logging two links writes every frame twice, telemetry drops out, stream
rates are whatever the operator set, sensors are missing and the vehicle may be a
multicopter. Each function here takes the frames of a real log
(:func:`read_frames`) and returns them changed that way; :func:`write_tlog` writes
a standard tlog (8-byte big-endian µs receive time + frame) in list order.

Frames are real: untouched ones keep their original bytes (checksums included);
an edited one is re-packed by pymavlink with its own system/component id, sequence
number and MAVLink version. Everything random takes a ``random.Random`` so a
variant is reproducible from its seed. Used by ``benchmarks/bench_robust.py`` and
``tests/test_robust*.py``; nothing here is committed data.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import struct
import sys
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Sequence

GPS_TYPES = ("GPS_RAW_INT", "GPS2_RAW", "GLOBAL_POSITION_INT")
IMU_TYPES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")
MAV_TYPE_FIXED_WING, MAV_TYPE_QUADROTOR = 1, 2
#: RMS noise of an IMU at rest in RAW_IMU units (mG, mrad/s)
REST_NOISE = {"acc": 8.0, "gyro": 3.0}


@dataclasses.dataclass
class Frame:
    """One tlog record: receive time (s), the pymavlink message, its wire bytes."""

    t: float
    msg: object
    data: bytes

    @property
    def kind(self) -> str:
        return self.msg.get_type()


def read_frames(path) -> List[Frame]:
    """Every good frame of a tlog, in file order (pymavlink robust parsing; bad data dropped)."""
    from pymavlink import mavutil

    mavutil.set_dialect("ardupilotmega")
    conn = mavutil.mavlogfile(str(path), robust_parsing=True)
    out = []
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                out.append(Frame(msg._timestamp, msg, bytes(msg.get_msgbuf())))
    finally:
        conn.close()
    return out


def write_tlog(frames: Iterable[Frame], dst) -> Path:
    """Write ``frames`` in list order as a standard tlog."""
    with open(dst, "wb") as fh:
        for f in frames:
            fh.write(struct.pack(">Q", int(round(f.t * 1e6))) + f.data)
    return Path(dst)


def repack(msg) -> bytes:
    """Wire bytes of an edited message: same ids, sequence number and MAVLink version."""
    module = sys.modules[type(msg).__module__]
    link = module.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
    link.seq = msg.get_seq()
    v1 = msg.get_msgbuf()[:1] == b"\xfe"
    return bytes(msg.pack(link, force_mavlink1=v1))


def edited(frame: Frame, **fields) -> Frame:
    """A copy of ``frame`` with message fields set and the frame re-packed."""
    msg = copy.copy(frame.msg)
    for name, value in fields.items():
        setattr(msg, name, value)
    return Frame(frame.t, msg, repack(msg))


def _by_time(frames: List[Frame]) -> List[Frame]:
    """Receive order: a tlog is written as frames arrive (stable for equal times)."""
    return sorted(frames, key=lambda f: f.t)


def span(frames: Sequence[Frame]) -> tuple:
    return frames[0].t, frames[-1].t


# -------------------------------------------------------------------- timing
def jitter(frames, rng: random.Random, amplitude_s: float, reorder: bool = False) -> List[Frame]:
    """Receive times ± ``amplitude_s`` (uniform). The records stay in file order (a
    logger whose stamps jitter, as the ROS receive times of the ALFA log), unless
    ``reorder``: then the frames are re-sorted by the new time, so frames of one
    stream also overtake each other (a link over several paths)."""
    out = [dataclasses.replace(f, t=f.t + rng.uniform(-amplitude_s, amplitude_s)) for f in frames]
    return _by_time(out) if reorder else out


def streams_late(frames, rng: random.Random, kinds=GPS_TYPES, lo_s=0.1, hi_s=0.3,
                 jitter_s=0.02) -> List[Frame]:
    """Each stream of ``kinds`` arrives late by its own delay, drawn once in
    [``lo_s``, ``hi_s``] (a GPS on a slower path than the IMU), plus up to
    ``jitter_s`` per frame; a stream stays FIFO, as on a real link."""
    delay = {k: rng.uniform(lo_s, hi_s) for k in kinds}
    out, last = [], {}
    for f in frames:
        if f.kind in delay:
            t = max(f.t + delay[f.kind] + rng.uniform(0.0, jitter_s), last.get(f.kind, -math.inf))
            last[f.kind] = t
            f = dataclasses.replace(f, t=t)
        out.append(f)
    return _by_time(out)


def duplicated(frames, rng: random.Random, lo_s=0.001, hi_s=0.03) -> List[Frame]:
    """Every frame twice: a ground station recording the same vehicle over two links."""
    return _by_time(list(frames) + [dataclasses.replace(f, t=f.t + rng.uniform(lo_s, hi_s)) for f in frames])


def dropouts(frames, windows: Sequence[tuple], kinds=None) -> List[Frame]:
    """Frames removed in each (start fraction of the log, length s) window — of
    every type, or only ``kinds``."""
    t0, t1 = span(frames)
    cut = [(t0 + a * (t1 - t0), t0 + a * (t1 - t0) + length) for a, length in windows]
    return [f for f in frames
            if (kinds is not None and f.kind not in kinds) or not any(lo <= f.t < hi for lo, hi in cut)]


# --------------------------------------------------------------------- rates
def thinned(frames, rates_hz: Dict[str, float]) -> List[Frame]:
    """Each type in ``rates_hz`` kept at that rate: the first frame of every 1/rate
    slot of receive time (10 Hz to 4 Hz keeps gaps of 0.3 and 0.2 s: a non-integer
    ratio, as stream rates set on a GCS give)."""
    slot = {}
    out = []
    for f in frames:
        rate = rates_hz.get(f.kind)
        if rate is not None:
            k = math.floor(f.t * rate)
            if slot.get(f.kind) == k:
                continue
            slot[f.kind] = k
        out.append(f)
    return out


# ------------------------------------------------------------------- sensors
def removed(frames, kinds: Sequence[str]) -> List[Frame]:
    return [f for f in frames if f.kind not in kinds]


def zero_mag(frames) -> List[Frame]:
    """The IMU messages' magnetometer fields all zero (a vehicle without a compass)."""
    return [edited(f, xmag=0, ymag=0, zmag=0) if f.kind in IMU_TYPES else f for f in frames]


def vehicle_type(frames, mav_type: int = MAV_TYPE_QUADROTOR) -> List[Frame]:
    """The autopilot's HEARTBEAT ``type`` rewritten (a GCS's own HEARTBEAT left as is)."""
    return [edited(f, type=mav_type) if f.kind == "HEARTBEAT" and f.msg.type == MAV_TYPE_FIXED_WING else f
            for f in frames]


# ------------------------------------------------------------ copter at rest
def _noise(values: Sequence[float], half: int = 5) -> List[float]:
    """The real signal minus its centred moving mean over 2·half+1 samples: the
    sensor's own noise and vibration, without the flight's motion."""
    n = len(values)
    out = []
    for i in range(n):
        window = values[max(0, i - half):min(n, i + half + 1)]
        out.append(values[i] - sum(window) / len(window))
    return out


def copter_at_rest(frames, rng: random.Random, duration_s: float = 300.0,
                   gaps_s: tuple = (0.33, 1.3)) -> List[Frame]:
    """A multicopter on the ground, built from a real log's frames: HEARTBEAT type 2
    at 1 Hz, RAW_IMU, ATTITUDE, GPS_RAW_INT, GLOBAL_POSITION_INT, SCALED_PRESSURE and
    VFR_HUD each at 1-3 Hz with jittered gaps of ``gaps_s``. The IMU is held level
    with the real IMU's noise sequence (each real sample minus its 1 s moving
    mean, in order, scaled to ``REST_NOISE``), the position, pressure and heading constant as a quantised sensor at
    rest reads them; the messages are re-packed real ones (same ids, versions)."""
    by_kind: Dict[str, List[Frame]] = {}
    for f in frames:
        by_kind.setdefault(f.kind, []).append(f)
    t_log0 = frames[0].t
    boot0 = 100.0
    out: List[Frame] = []

    def stream(kind, lo, hi, make):
        template = by_kind.get(kind)
        if not template:
            return
        t, i = rng.uniform(0.0, 0.3), 0
        while t < duration_s:
            src = template[i % len(template)]
            fields = make(boot0 + t, i, src.msg)
            delay = rng.uniform(0.002, 0.04)  # link delay: receive time after the stamp
            out.append(dataclasses.replace(edited(src, **fields), t=t_log0 + t + delay))
            t += rng.uniform(lo, hi)
            i += 1

    imu = by_kind.get("RAW_IMU", [])
    # the real residuals in flight are mostly motion and engine vibration (gyro
    # 0.15 rad/s RMS on the 10 Hz log), not what a parked vehicle reads: their
    # sequence is kept, scaled to a MEMS IMU's noise at rest (8 mG, 3 mrad/s RMS)
    noise = {}
    for name in ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"):
        seq = _noise([getattr(f.msg, name) for f in imu]) if imu else [0.0]
        rms = math.sqrt(sum(v * v for v in seq) / len(seq)) or 1.0
        noise[name] = [v * REST_NOISE[name[1:]] / rms for v in seq]
    mag0 = [getattr(imu[0].msg, a) for a in ("xmag", "ymag", "zmag")] if imu else [0, 0, 0]
    level = {"xacc": 0.0, "yacc": 0.0, "zacc": -1000.0, "xgyro": 0.0, "ygyro": 0.0, "zgyro": 0.0}

    def imu_fields(t, i, msg):
        k = i % max(len(imu), 1)
        fields = {name: int(round(level[name] + noise[name][k])) for name in level}
        fields.update(time_usec=int(t * 1e6), xmag=mag0[0] + rng.choice((-1, 0, 1)),
                      ymag=mag0[1] + rng.choice((-1, 0, 1)), zmag=mag0[2] + rng.choice((-1, 0, 1)))
        return fields

    yaw = 1.0
    gps = by_kind.get("GPS_RAW_INT", [])
    lat0, lon0 = (gps[0].msg.lat, gps[0].msg.lon) if gps else (405_914_601, -798_995_372)
    alt0 = gps[0].msg.alt if gps else 300_000

    stream("HEARTBEAT", 1.0, 1.0, lambda t, i, m: {"type": MAV_TYPE_QUADROTOR} if m.type == 1 else {})
    stream("RAW_IMU", gaps_s[0], gaps_s[1] * 0.35, imu_fields)
    stream("ATTITUDE", gaps_s[0], gaps_s[1], lambda t, i, m: {
        "time_boot_ms": int(t * 1e3), "roll": 0.01 + rng.gauss(0, 0.001), "pitch": -0.02 + rng.gauss(0, 0.001),
        "yaw": yaw + rng.gauss(0, 0.002), "rollspeed": rng.gauss(0, 0.002), "pitchspeed": rng.gauss(0, 0.002),
        "yawspeed": rng.gauss(0, 0.002)})
    stream("GPS_RAW_INT", 0.8, gaps_s[1], lambda t, i, m: {
        "time_usec": int(t * 1e6), "lat": lat0 + int(rng.gauss(0, 3)), "lon": lon0 + int(rng.gauss(0, 3)),
        "alt": alt0 + int(rng.gauss(0, 300)), "vel": int(abs(rng.gauss(0, 3))), "cog": 0})
    stream("GLOBAL_POSITION_INT", 0.8, gaps_s[1], lambda t, i, m: {
        "time_boot_ms": int(t * 1e3), "lat": lat0, "lon": lon0, "alt": alt0, "relative_alt": 0,
        "vx": int(rng.gauss(0, 3)), "vy": int(rng.gauss(0, 3)), "vz": int(rng.gauss(0, 3)),
        "hdg": int(math.degrees(yaw) * 100)})
    pressure = by_kind.get("SCALED_PRESSURE", [])
    p0 = pressure[0].msg.press_abs if pressure else 977.0
    stream("SCALED_PRESSURE", 0.8, gaps_s[1], lambda t, i, m: {
        "time_boot_ms": int(t * 1e3), "press_abs": p0, "press_diff": 0.0})
    stream("VFR_HUD", 0.8, gaps_s[1], lambda t, i, m: {
        "airspeed": 0.0, "groundspeed": 0.0, "heading": int(math.degrees(yaw)), "throttle": 0,
        "alt": alt0 / 1000.0, "climb": 0.0})
    return _by_time(out)


#: name -> transform(frames, rng) -> frames; the perturbations of bench_robust.py
Transform = Callable[[List[Frame], random.Random], List[Frame]]
