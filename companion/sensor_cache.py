"""The sensor cache: the latest sample of each kind, what the components read at
an epoch (and the pre-filter's output, :class:`FilteredImu`).

Part of the pure core (:mod:`companion.core` re-exports both classes); the core
stores every sample here after the components have observed it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Tuple

from .samples import (
    AeroAnglesSample,
    AirDataSample,
    AttitudeSample,
    GpsSample,
    ImuSample,
    MagSample,
    PRIMARY_AHRS_SOURCES,
    Sample,
    VehicleSample,
    WindSample,
)


@dataclass
class FilteredImu:
    """IMU after the pre-filter: values are late by ``delay_s`` (known exactly)."""

    time_s: float
    specific_force_m_s2: tuple
    gyro_rad_s: tuple
    accel_delay_s: float
    gyro_delay_s: float
    accel_bandwidth_hz: Optional[float] = None


class SensorCache:
    """The latest sample of each kind (primary instance), with the time it arrived.

    Air data arrives in pieces from several messages (VFR_HUD, SCALED_PRESSURE …),
    so each air-data field keeps its own latest value and time.
    """

    AIR_FIELDS = ("ias_m_s", "tas_m_s", "diff_pressure_pa", "static_pressure_pa",
                  "baro_alt_m", "climb_rate_m_s", "temperature_k")

    def __init__(self) -> None:
        self.imu: Optional[ImuSample] = None
        self.imu_all: Dict[int, ImuSample] = {}
        self.filtered_imu: Optional[FilteredImu] = None
        self.mag: Optional[MagSample] = None
        self.gps: Optional[GpsSample] = None
        self.gps_all: Dict[int, GpsSample] = {}
        self.aero: Optional[AeroAnglesSample] = None
        self.wind: Optional[WindSample] = None
        self.ahrs: Optional[AttitudeSample] = None
        self.ahrs_all: Dict[str, AttitudeSample] = {}
        self.vehicle: Optional[VehicleSample] = None
        self.air: Dict[str, tuple] = {}  # field -> (time_s, value, source)
        self.primary_imu_instance: Optional[int] = None
        self._primary_samples = 0
        #: (time_s, m/s): the true airspeed the frontend selected (source lock,
        #: IAS -> TAS); written by the frontend, read by the EKF's wind states
        self.true_airspeed: Optional[Tuple[float, float]] = None

    @staticmethod
    def takes_over(primary_last_s: Optional[float], primary_count: int, time_s: float) -> bool:
        """A new IMU instance's first sample at ``time_s`` becomes the primary: the
        primary is the IMU whose first sample is the earliest in time, not the first
        to arrive (samples are released on arrival): the choice of a time-ordered
        stream, so it does not depend on the link's frame order. (Also run ahead of
        :meth:`store` by the replay look-ahead, ``PrefilterComponent.prime``.)"""
        return primary_last_s is not None and time_s < primary_last_s and primary_count == 1

    @property
    def primary_imu_samples(self) -> int:
        """Samples of the primary IMU stored since it became the primary."""
        return self._primary_samples

    def store(self, sample: Sample) -> None:
        store = _STORE.get(type(sample))
        if store is None:  # a subclass of a sample type (or no sample): its base's
            store = next((f for cls, f in _STORE.items() if isinstance(sample, cls)), _ignore)
        store(self, sample)

    def _store_imu(self, sample: ImuSample) -> None:
        first = sample.instance not in self.imu_all
        self.imu_all[sample.instance] = sample
        if self.primary_imu_instance is None:
            self.primary_imu_instance = sample.instance
        elif first and self.takes_over(self.imu.time_s if self.imu is not None else None,
                                       self._primary_samples, sample.time_s):
            self.primary_imu_instance = sample.instance
            self._primary_samples = 0
        if sample.instance == self.primary_imu_instance:
            self._primary_samples += 1
            self.imu = sample

    def _store_gps(self, sample: GpsSample) -> None:
        self.gps_all[sample.instance] = sample
        if sample.instance == 0:
            self.gps = sample

    def _store_air(self, sample: AirDataSample) -> None:
        air = self.air
        for name in self.AIR_FIELDS:
            value = getattr(sample, name)
            # several messages carry a field: the newest in time wins, not the last
            # to arrive (streams are released on arrival, each late by its own link)
            if value is not None and (name not in air or not sample.time_s < air[name][0]):
                air[name] = (sample.time_s, value, sample.source)

    def _store_mag(self, sample: MagSample) -> None:
        if sample.instance == 0:
            self.mag = sample

    def _store_attitude(self, sample: AttitudeSample) -> None:
        self.ahrs_all[sample.source] = sample
        if sample.source in PRIMARY_AHRS_SOURCES:
            self.ahrs = sample

    def _store_aero(self, sample: AeroAnglesSample) -> None:
        self.aero = sample

    def _store_wind(self, sample: WindSample) -> None:
        self.wind = sample

    def _store_vehicle(self, sample: VehicleSample) -> None:
        self.vehicle = sample

    @staticmethod
    def fresh(sample, now_s: float, max_age_s: float):
        """``sample`` if it exists and is younger than ``max_age_s``, else ``None``."""
        if sample is None or now_s - sample.time_s > max_age_s:
            return None
        return sample


def _ignore(cache: SensorCache, sample) -> None:
    pass


#: sample type -> how the cache keeps it (a dispatch table: this runs for every sample)
_STORE = {ImuSample: SensorCache._store_imu, GpsSample: SensorCache._store_gps,
          AirDataSample: SensorCache._store_air, MagSample: SensorCache._store_mag,
          AttitudeSample: SensorCache._store_attitude, AeroAnglesSample: SensorCache._store_aero,
          WindSample: SensorCache._store_wind, VehicleSample: SensorCache._store_vehicle}
