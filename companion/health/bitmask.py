"""Health bitmask and summary for the outputs (MAVLink NAMED_VALUE_FLOAT, Zenoh, CSV).

``health_bitmask`` packs two bits per sensor, sensor ``i`` = ``SENSORS[i]``
(imu, accel, gyro, mag, gps, airspeed, baro, ahrs) at bits ``2i`` and ``2i+1``:

=====  =========================================================
code   meaning
=====  =========================================================
0      ok, unknown (no data seen yet) or absent (the vehicle has no such
       sensor): ``health_present_mask`` and ``health_absent_mask`` tell them apart
1      suspect (still used by the estimators)
2      failed (not used)
3      recovering (not used yet)
=====  =========================================================

16 bits in all, so the value is exact in a float32 NAMED_VALUE_FLOAT. Two plain
masks (one bit per sensor, bit ``i``) are published alongside for consumers that
only need "may I use it": ``health_failed_mask`` (failed or recovering, i.e. there
and not trusted) and ``health_suspect_mask``; ``health_present_mask`` marks sensors
that have produced data; ``health_absent_mask`` marks sensors the vehicle does not
have (issue 14: never failed, never in the failed mask). The 2-bit codes keep their
meaning: an absent sensor packs as 0, like an unknown one.
"""

from __future__ import annotations

from typing import Dict, Mapping

from ..health_types import SENSORS, HealthState, SensorHealth

STATE_CODE = {HealthState.OK: 0, HealthState.UNKNOWN: 0, HealthState.ABSENT: 0,
              HealthState.SUSPECT: 1, HealthState.FAILED: 2, HealthState.RECOVERING: 3}
CODE_STATE = {0: HealthState.OK, 1: HealthState.SUSPECT, 2: HealthState.FAILED,
              3: HealthState.RECOVERING}


def encode(health: Mapping[str, SensorHealth]) -> Dict[str, int]:
    """The packed field and the one-bit-per-sensor masks of one verdict set."""
    packed = failed = suspect = present = absent = 0
    for i, sensor in enumerate(SENSORS):
        h = health.get(sensor)
        state = h.state if h is not None else HealthState.UNKNOWN
        packed |= STATE_CODE[state] << (2 * i)
        if state.faulty:
            failed |= 1 << i
        if state is HealthState.SUSPECT:
            suspect |= 1 << i
        if state is HealthState.ABSENT:
            absent |= 1 << i
        elif state is not HealthState.UNKNOWN:
            present |= 1 << i
    return {"health_bitmask": packed, "health_failed_mask": failed,
            "health_suspect_mask": suspect, "health_present_mask": present,
            "health_absent_mask": absent}


def decode(packed: int) -> Dict[str, HealthState]:
    """Inverse of the packed field (unknown reads back as ok, by design)."""
    return {s: CODE_STATE[(int(packed) >> (2 * i)) & 3] for i, s in enumerate(SENSORS)}
