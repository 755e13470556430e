"""The autopilot's telemetry: which messages, at which rates, with which timing.

Two profiles mirror real autopilots:

* ``ardupilot``: HEARTBEAT (type 1 fixed wing, autopilot 3), RAW_IMU + SCALED_IMU2 +
  SCALED_PRESSURE at ``imu_hz`` (10-50 Hz), GPS_RAW_INT per fix, ATTITUDE,
  GLOBAL_POSITION_INT, VFR_HUD, WIND;
* ``px4``: HEARTBEAT (autopilot 12), HIGHRES_IMU at ``imu_hz`` (100-250 Hz, carrying
  mag and pressures), ATTITUDE, GPS_RAW_INT, GLOBAL_POSITION_INT, VFR_HUD.

Timing: a message's own time field is the simulated autopilot clock (boot time + sim
time) of the step it samples; the sample steps carry scheduler jitter; the tlog
timestamp is ``start_epoch + boot time + link latency`` (a base plus exponential
jitter), so log time is always a little after the autopilot time, as on a real link.
Each stream's link is FIFO (a frame never overtakes an earlier one of its stream: the
real 10 Hz tlog has no reordered frame in any stream, ``bench_link_lateness.py``);
streams still overtake one another, as a slow stream's stamp is older than its send.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np

from .scenario import Scenario


def epoch_seconds(iso: str) -> float:
    return datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()


def schedule(n_steps: int, dt: float, rate_hz: float, jitter_s: float,
             rng: np.random.Generator, offset_s: float = 0.0) -> np.ndarray:
    """Step indices of a periodic stream, with Gaussian scheduler jitter (kept below a
    third of the period, strictly increasing)."""
    period = 1.0 / rate_hz
    t = np.arange(offset_s, n_steps * dt, period)
    if jitter_s > 0:
        t = t + np.clip(rng.normal(0.0, jitter_s, t.size), -period / 3, period / 3)
    idx = np.clip(np.round(t / dt).astype(np.int64), 0, n_steps - 1)
    keep = np.concatenate([[True], np.diff(idx) > 0]) if idx.size else idx.astype(bool)
    return idx[keep]


def link_times(t_boot_s: np.ndarray, sc: Scenario, rng: np.random.Generator) -> np.ndarray:
    tel = sc.telemetry
    lat = tel.link_latency_s + rng.exponential(tel.link_jitter_s, t_boot_s.size) if tel.link_jitter_s > 0 \
        else np.full(t_boot_s.size, tel.link_latency_s)
    # FIFO: a frame waits for the one before it (queueing), it does not overtake it
    return np.maximum.accumulate(epoch_seconds(sc.sim.start_epoch) + t_boot_s + lat)


HEARTBEAT_CONSTANTS = {
    # MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, armed + custom mode, AUTO (10), ACTIVE
    "ardupilot": {"type": 1, "autopilot": 3, "base_mode": 0x80 | 0x10 | 0x08 | 0x01,
                  "custom_mode": 10, "system_status": 4},
    # MAV_AUTOPILOT_PX4, AUTO.MISSION: main mode 4, sub mode 4 packed in custom_mode
    "px4": {"type": 1, "autopilot": 12, "base_mode": 0x80 | 0x10 | 0x08 | 0x01,
            "custom_mode": (4 << 16) | (4 << 24), "system_status": 4},
    # the ground station: MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
    "gcs": {"type": 6, "autopilot": 8, "base_mode": 0, "custom_mode": 0, "system_status": 0},
}
