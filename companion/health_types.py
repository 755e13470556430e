"""Health vocabulary shared by the health monitor, the frontend and the outputs."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Tuple

#: Sensors that have a health verdict, that ``--inject`` can target, and that the
#: bitmask reports. The order is the bit order of the health bitmask (README).
SENSORS: Tuple[str, ...] = ("imu", "accel", "gyro", "mag", "gps", "airspeed", "baro", "ahrs")


class HealthState(str, Enum):
    """A sensor's health state, as written to health_<sensor> columns and events."""

    OK = "ok"
    SUSPECT = "suspect"
    FAILED = "failed"
    RECOVERING = "recovering"
    UNKNOWN = "unknown"  # no data seen yet
    #: the vehicle does not have this sensor (no data while the others report, or a
    #: placeholder such as all-zero RAW_IMU mag fields): not a fault, never "failed"
    ABSENT = "absent"

    @property
    def usable(self) -> bool:
        """Whether estimators may use a sensor in this state."""
        return self in (HealthState.OK, HealthState.SUSPECT, HealthState.UNKNOWN)

    @property
    def faulty(self) -> bool:
        """Failed or recovering: the sensor is there and is not trusted."""
        return self in (HealthState.FAILED, HealthState.RECOVERING)


@dataclass(frozen=True)
class SensorHealth:
    """One sensor's verdict: state, confidence, flags and the reason in words."""

    sensor: str
    state: HealthState = HealthState.UNKNOWN
    confidence: float = 1.0
    flags: Tuple[str, ...] = ()
    reason: str = ""


@dataclass(frozen=True)
class HealthEvent:
    """A health transition: one line of ``events.jsonl`` and one STATUSTEXT."""

    time_s: float
    sensor: str
    state: str
    reason: str
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {"time_boot_s": round(self.time_s, 6), "sensor": self.sensor,
               "state": self.state, "reason": self.reason}
        out.update(self.extra)
        return out
