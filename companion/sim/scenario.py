"""Scenarios as data: a TOML file describes aircraft, start state, atmosphere, sensor
parameters, telemetry profile, the manoeuvre list and scheduled sensor failures.

Every section is a frozen dataclass with documented defaults; an unknown key or a
wrongly typed value is a :class:`ScenarioError` naming the key (no silent default).
Built-in scenarios live in ``companion/sim/scenarios/*.toml``; ``load_scenario(name)``
accepts a built-in name or a path to a TOML file.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, List, Mapping, Optional, Tuple, Union, get_args, get_origin, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario problem, with the offending key in the message."""


# --------------------------------------------------------------------------- sections

@dataclass(frozen=True)
class SimSection:
    """Scenario ``[sim]``: integration and control rates, boot time."""
    #: fixed JSBSim integration rate; every sensor rate must divide it
    integration_hz: float = 200.0
    #: autopilot control-loop rate (a divisor of integration_hz)
    control_hz: float = 50.0
    #: autopilot uptime when the simulated flight starts (time_boot at t=0)
    boot_time_s: float = 90.0
    #: tlog timestamp of boot time 0, ISO-8601 UTC
    start_epoch: str = "2026-01-01T00:00:00Z"
    #: unrecorded settling time before t = 0 (wind fades in, autopilot trims)
    preroll_s: float = 30.0
    #: flight length when neither the caller nor the manoeuvre list sets one
    default_duration_s: float = 300.0


@dataclass(frozen=True)
class InitialSection:
    """Scenario ``[initial]``: where and how the flight starts."""

    lat_deg: float = 47.3977
    lon_deg: float = 8.5456
    alt_msl_m: float = 900.0
    terrain_msl_m: float = 430.0
    heading_deg: float = 90.0
    ias_m_s: float = 50.0
    #: extra load (passenger + baggage) on the c172p's second seat point mass; with it
    #: the aircraft weighs ~2210 lb and climbs at a C172-like 4-5 m/s at full power
    payload_kg: float = 150.0


@dataclass(frozen=True)
class WindLayer:
    """A steady wind at one altitude (interpolated between layers)."""

    alt_msl_m: float = 0.0
    speed_m_s: float = 0.0
    #: direction the wind blows FROM, degrees true (meteorological convention)
    from_deg: float = 270.0


@dataclass(frozen=True)
class AtmosphereSection:
    """Scenario ``[atmosphere]``: wind layers and turbulence."""
    #: steady wind, linearly interpolated in altitude between layers
    wind: Tuple[WindLayer, ...] = ()
    #: "calm", "light", "moderate" (JSBSim MIL-F-8785C Dryden, turb-type 3) or "severe"
    turbulence: str = "calm"
    #: JSBSim random seed offset (the flight seed is added), for turbulence
    turbulence_seed: int = 0


@dataclass(frozen=True)
class TelemetrySection:
    """Scenario ``[telemetry]``: autopilot profile and message rates."""
    #: "ardupilot" (RAW_IMU/SCALED_IMU2/SCALED_PRESSURE...) or "px4" (HIGHRES_IMU ...)
    profile: str = "ardupilot"
    imu_hz: float = 10.0
    attitude_hz: float = 10.0
    gps_msg_hz: float = 5.0
    vfr_hud_hz: float = 4.0
    global_position_hz: float = 4.0
    wind_hz: float = 2.0
    #: ArduPilot's VIBRATION message (ardupilot profile only); 0 = not sent
    vibration_hz: float = 2.0
    heartbeat_hz: float = 1.0
    #: AOA_SSA (angle of attack / sideslip, ardupilotmega dialect) rate; 0 = not sent.
    #: Models a vane (or the autopilot's estimate): truth + noise, sensors.ahrs.aoa_noise_deg
    aoa_ssa_hz: float = 0.0
    #: autopilot scheduler jitter of sample times, std in seconds (quantised to
    #: integration steps, clipped to a third of the period). The real ArduPlane log in
    #: shared/data/real has RAW_IMU intervals of 43-158 ms (1st-99th percentile) at 10 Hz.
    sample_jitter_s: float = 0.01
    #: link/receive latency added to tlog timestamps: base plus exponential jitter
    #: (the real log's receive lag varies with ~10 ms std)
    link_latency_s: float = 0.005
    link_jitter_s: float = 0.008
    system_id: int = 1
    component_id: int = 1
    #: a ground station's HEARTBEAT (sysid 255, MAV_TYPE_GCS) in the log, as real tlogs have
    gcs_heartbeat: bool = True


@dataclass(frozen=True)
class VibrationSection:
    """Scenario ``[sensors.vibration]``: engine-order vibration on the accelerometers."""
    #: shaft orders (multiples of RPM/60) and their amplitudes before the IMU low-pass,
    #: m/s^2 per axis (x, y, z). Order 2 = blade passing of a 2-blade propeller.
    orders: Tuple[float, ...] = (1.0, 2.0)
    amp_x_m_s2: Tuple[float, ...] = (0.3, 0.6)
    amp_y_m_s2: Tuple[float, ...] = (0.2, 0.3)
    amp_z_m_s2: Tuple[float, ...] = (0.6, 1.2)
    #: amplitudes scale as (rpm / reference_rpm) ** rpm_exponent
    reference_rpm: float = 2300.0
    rpm_exponent: float = 1.0
    #: gyro g-sensitivity to vibration: rad/s per m/s^2
    gyro_sensitivity_rad_s_per_m_s2: float = 0.002
    #: low-frequency structural vibration during RPM reduction (Alam, ch. 4: "vibration
    #: frequencies go down all the way to 0.5 Hz"). Empirical: active while RPM is
    #: below low_active_below_rpm; its frequency follows RPM linearly between the two
    #: anchor points (low_rpm -> low_hz); amplitude in m/s^2 (z axis, x gets half).
    low_active_below_rpm: float = 0.0
    low_rpm: Tuple[float, float] = (1000.0, 2000.0)
    low_hz: Tuple[float, float] = (0.5, 4.0)
    low_amp_m_s2: float = 1.5


@dataclass(frozen=True)
class ImuSection:
    """Scenario ``[sensors.imu]``: IMU noise, biases and low-pass."""

    accel_noise_density: float = 0.003        # m/s^2/sqrt(Hz)
    gyro_noise_density: float = 0.0002         # rad/s/sqrt(Hz)
    accel_bias_sigma: float = 0.05             # m/s^2, turn-on bias (per axis)
    gyro_bias_sigma: float = 0.002             # rad/s, turn-on bias
    accel_bias_instability: float = 0.005      # m/s^2, Gauss-Markov std
    gyro_bias_instability: float = 0.0003      # rad/s, Gauss-Markov std
    bias_correlation_s: float = 100.0
    accel_scale_sigma: float = 0.005           # fraction
    gyro_scale_sigma: float = 0.005
    misalignment_sigma_deg: float = 0.3
    #: anti-alias / driver low-pass on the raw IMU before sampling (2nd order)
    accel_lpf_hz: float = 20.0
    gyro_lpf_hz: float = 20.0
    temperature_c: float = 35.0
    #: a second IMU instance (SCALED_IMU2) is emitted with its own errors (ArduPilot)
    second_instance: bool = True


@dataclass(frozen=True)
class MagSection:
    """Scenario ``[sensors.mag]``: Earth field and calibration errors of the magnetometer."""
    #: Earth field at the site (WMM-like defaults for central Europe)
    field_gauss: float = 0.48
    inclination_deg: float = 63.5
    declination_deg: float = 3.0
    #: residual calibration errors: hard iron (gauss) and soft-iron matrix deviation
    hard_iron_gauss: Tuple[float, float, float] = (0.01, -0.008, 0.012)
    soft_iron_sigma: float = 0.02
    noise_gauss: float = 0.003


@dataclass(frozen=True)
class GpsSection:
    """Scenario ``[sensors.gps]``: GPS rate, latency and errors."""

    rate_hz: float = 5.0
    latency_s: float = 0.15
    pos_noise_m: float = 0.3            # white
    pos_drift_m: float = 1.2            # Gauss-Markov std
    pos_drift_correlation_s: float = 60.0
    alt_noise_factor: float = 1.6       # vertical / horizontal
    vel_noise_m_s: float = 0.08
    satellites: int = 14
    hdop: float = 0.8


@dataclass(frozen=True)
class AirDataSection:
    """Scenario ``[sensors.airdata]``: pitot-static noise, offsets and lag."""

    diff_pressure_noise_pa: float = 1.5
    diff_pressure_offset_pa: float = 0.5
    static_noise_pa: float = 3.0
    static_offset_pa: float = 20.0
    static_lag_s: float = 0.15
    climb_rate_noise_m_s: float = 0.1
    climb_rate_lag_s: float = 0.5


@dataclass(frozen=True)
class AhrsSection:
    """Scenario ``[sensors.ahrs]``: the autopilot attitude's error and delay."""
    #: the autopilot's attitude = truth + slowly varying error + white noise, late by delay_s
    roll_pitch_error_deg: float = 0.4
    yaw_error_deg: float = 1.5
    error_correlation_s: float = 20.0
    noise_deg: float = 0.05
    delay_s: float = 0.02
    wind_error_m_s: float = 0.6
    aoa_noise_deg: float = 0.3


@dataclass(frozen=True)
class SensorsSection:
    """Scenario ``[sensors]``: every simulated sensor's section."""

    imu: ImuSection = field(default_factory=ImuSection)
    vibration: VibrationSection = field(default_factory=VibrationSection)
    mag: MagSection = field(default_factory=MagSection)
    gps: GpsSection = field(default_factory=GpsSection)
    airdata: AirDataSection = field(default_factory=AirDataSection)
    ahrs: AhrsSection = field(default_factory=AhrsSection)


MANOEUVRE_KINDS = ("level", "turn", "climb", "descent", "throttle", "rpm_reduction", "pattern")


@dataclass(frozen=True)
class Manoeuvre:
    """One scripted manoeuvre. Which fields matter depends on ``kind``:

    * ``level``: hold ``heading_deg`` (default: current), ``alt_m`` and ``ias_m_s``
      for ``duration_s``.
    * ``turn``: coordinated turn at ``bank_deg`` through ``turn_deg`` (+ right, - left),
      altitude and speed held.
    * ``climb`` / ``descent``: fixed ``throttle``, airspeed on elevator, until ``alt_m``.
    * ``throttle``: altitude held, throttle fixed at ``throttle`` for ``duration_s``.
    * ``rpm_reduction``: throttle ramps to ``throttle`` over ``ramp_s``, held for
      ``duration_s`` (airspeed on elevator, so the aircraft glides), then restored.
    * ``pattern``: a traffic-pattern circuit: upwind, crosswind, downwind (power
      reduced abeam), base and final with descent, then a go-around climb.
    """

    kind: str = "level"
    duration_s: Optional[float] = None
    heading_deg: Optional[float] = None
    alt_m: Optional[float] = None
    ias_m_s: Optional[float] = None
    bank_deg: float = 30.0
    turn_deg: float = 90.0
    throttle: Optional[float] = None
    ramp_s: float = 4.0
    #: pattern only: leg length (s), turn direction ("left"/"right"), height change
    leg_s: float = 30.0
    direction: str = "left"
    descent_m: float = 120.0


FAILURE_KINDS = ("gps_outage", "pitot_stuck", "pitot_drift", "mag_interference",
                 "gyro_bias_step", "ahrs_loss")


@dataclass(frozen=True)
class Failure:
    """A sensor failure scheduled in the data itself (recorded in the truth sidecar).

    * ``gps_outage``: no fix (fix_type 1, few satellites) from ``start_s`` for ``duration_s``.
    * ``pitot_stuck``: differential pressure frozen at its value at ``start_s``.
    * ``pitot_drift``: differential pressure drifts from its value at ``start_s`` at
      ``rate`` Pa/s (negative: a slowly blocking pitot with an open drain).
    * ``mag_interference``: an extra body-frame field ``vector`` (gauss).
    * ``gyro_bias_step``: ``vector`` rad/s added to the gyro.
    * ``ahrs_loss``: the autopilot stops sending ATTITUDE.
    """

    kind: str
    start_s: float
    duration_s: Optional[float] = None
    rate: float = -2.0
    vector: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def active(self, t_s: float) -> bool:
        end = float("inf") if self.duration_s is None else self.start_s + self.duration_s
        return self.start_s <= t_s < end


@dataclass(frozen=True)
class Scenario:
    """A complete simulated flight: aircraft, sections, manoeuvres and failures."""

    name: str = "unnamed"
    description: str = ""
    aircraft: str = "c172p"
    duration_s: Optional[float] = None
    sim: SimSection = field(default_factory=SimSection)
    initial: InitialSection = field(default_factory=InitialSection)
    atmosphere: AtmosphereSection = field(default_factory=AtmosphereSection)
    telemetry: TelemetrySection = field(default_factory=TelemetrySection)
    sensors: SensorsSection = field(default_factory=SensorsSection)
    manoeuvres: Tuple[Manoeuvre, ...] = (Manoeuvre(kind="level", duration_s=60.0),)
    failures: Tuple[Failure, ...] = ()

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- parsing

def _build(cls, data: Any, where: str):
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: expected a table, got {type(data).__name__}")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _coerce(hint, value, where: str):
    origin = get_origin(hint)
    if origin is Union:
        args = [a for a in get_args(hint) if a is not type(None)]
        return None if value is None else _coerce(args[0], value, where)
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{where}: expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true/false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def scenario_from_dict(data: Mapping[str, Any], default_name: str = "unnamed") -> Scenario:
    data = dict(data)
    # TOML arrays of tables: [[manoeuvre]] and [[failure]] (singular reads better there)
    if "manoeuvre" in data:
        data["manoeuvres"] = data.pop("manoeuvre")
    if "failure" in data:
        data["failures"] = data.pop("failure")
    data.setdefault("name", default_name)
    sc = _build(Scenario, data, "scenario")
    validate(sc)
    return sc


def validate(sc: Scenario) -> None:
    """Cross-field checks: rates divide the integration rate, kinds are known."""
    rate = sc.sim.integration_hz
    tel = sc.telemetry
    if tel.profile not in ("ardupilot", "px4"):
        raise ScenarioError(f"telemetry.profile: {tel.profile!r} is not 'ardupilot' or 'px4'")
    for name in ("control_hz",):
        _check_divides(rate, getattr(sc.sim, name), f"sim.{name}")
    _check_divides(rate, tel.imu_hz, "telemetry.imu_hz")
    _check_divides(rate, sc.sensors.gps.rate_hz, "sensors.gps.rate_hz")
    for name in ("attitude_hz", "gps_msg_hz", "vfr_hud_hz", "global_position_hz", "wind_hz",
                 "heartbeat_hz"):
        if not 0 < getattr(tel, name) <= rate:
            raise ScenarioError(f"telemetry.{name}: must be in (0, integration_hz]")
    if not 0 <= tel.vibration_hz <= rate:
        raise ScenarioError("telemetry.vibration_hz: must be in [0, integration_hz]")
    if not 0 <= tel.aoa_ssa_hz <= rate:
        raise ScenarioError("telemetry.aoa_ssa_hz: must be in [0, integration_hz]")
    if sc.atmosphere.turbulence not in TURBULENCE_LEVELS:
        raise ScenarioError(f"atmosphere.turbulence: {sc.atmosphere.turbulence!r} not in "
                            f"{sorted(TURBULENCE_LEVELS)}")
    if not sc.manoeuvres:
        raise ScenarioError("manoeuvre: a scenario needs at least one [[manoeuvre]]")
    for i, m in enumerate(sc.manoeuvres):
        if m.kind not in MANOEUVRE_KINDS:
            raise ScenarioError(f"manoeuvre[{i}].kind: {m.kind!r} not in {MANOEUVRE_KINDS}")
        if not 0 <= m.bank_deg <= 60:
            raise ScenarioError(f"manoeuvre[{i}].bank_deg: must be within 0..60")
        if m.direction not in ("left", "right"):
            raise ScenarioError(f"manoeuvre[{i}].direction: 'left' or 'right'")
    for i, f in enumerate(sc.failures):
        if f.kind not in FAILURE_KINDS:
            raise ScenarioError(f"failure[{i}].kind: {f.kind!r} not in {FAILURE_KINDS}")
    v = sc.sensors.vibration
    if not (len(v.orders) == len(v.amp_x_m_s2) == len(v.amp_y_m_s2) == len(v.amp_z_m_s2)):
        raise ScenarioError("sensors.vibration: orders and amp_*_m_s2 must have equal lengths")


def _check_divides(rate: float, sub: float, where: str) -> None:
    if sub <= 0:
        raise ScenarioError(f"{where}: must be positive")
    ratio = rate / sub
    if abs(ratio - round(ratio)) > 1e-9:
        raise ScenarioError(f"{where}: {sub} Hz must divide sim.integration_hz ({rate} Hz)")


#: name -> (JSBSim turb-type, MIL-F-8785C severity index, wind at 20 ft in knots)
TURBULENCE_LEVELS = {
    "calm": (0, 0, 0.0),
    "light": (3, 1, 15.0),
    "moderate": (3, 3, 30.0),
    "severe": (3, 5, 45.0),
}


def builtin_names() -> List[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def load_scenario(name_or_path: Union[str, Path, Scenario, None] = "pattern") -> Scenario:
    """A built-in scenario by name, or a TOML file by path (or a Scenario as is)."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if name_or_path is None:
        name_or_path = "pattern"
    path = Path(name_or_path)
    if not path.suffix and (BUILTIN_DIR / f"{path.name}.toml").exists():
        path = BUILTIN_DIR / f"{path.name}.toml"
    if not path.exists():
        raise ScenarioError(f"no scenario {str(name_or_path)!r}: not a file and not one of "
                            f"the built-ins {builtin_names()}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    return scenario_from_dict(data, default_name=path.stem)
