"""``simulate()``: fly a scenario with JSBSim, sample the sensor models, write the
MAVLink 2 ``.tlog`` and the ``.truth.csv`` sidecar."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Union

import numpy as np

from .flight import TruthTrace, run_flight
from .scenario import Scenario, load_scenario, validate
from .sensors.ahrs import attitude_error_field, simulate_attitude, simulate_navigation
from .sensors.airdata import simulate_airdata
from .sensors.gps import simulate_gps
from .sensors.imu import simulate_imu, vibration_field, vibration_levels
from .sensors.mag import simulate_mag
from .telemetry import HEARTBEAT_CONSTANTS, link_times, schedule
from .truth import truth_rows, write_truth_csv

log = logging.getLogger(__name__)


@dataclass
class SimResult:
    """What :func:`simulate` produced."""

    tlog_path: Path
    truth_path: Path
    scenario: Scenario
    duration_s: float
    seed: int
    message_counts: Dict[str, int] = field(default_factory=dict)
    trace: Optional[TruthTrace] = field(default=None, repr=False)

    @property
    def boot_time_s(self) -> float:
        """Autopilot clock at the first recorded sample (flight time 0)."""
        return self.scenario.sim.boot_time_s

    def read_truth(self) -> Dict[str, np.ndarray]:
        """The truth sidecar as numpy arrays (see :func:`companion.sim.read_truth_csv`)."""
        from .truth import read_truth_csv

        return read_truth_csv(self.truth_path)


def truth_path_for(tlog_path: Union[str, Path]) -> Path:
    """FLIGHT.tlog -> FLIGHT.truth.csv (same folder)."""
    p = Path(tlog_path)
    stem = p.name[:-5] if p.name.endswith(".tlog") else p.name
    return p.with_name(stem + ".truth.csv")


def flight_duration(sc: Scenario, duration_s: Optional[float]) -> float:
    if duration_s is not None:
        return float(duration_s)
    if sc.duration_s is not None:
        return float(sc.duration_s)
    return float(sc.sim.default_duration_s)


def simulate(scenario: Union[str, Path, Scenario, None] = "pattern", duration_s: Optional[float] = None,
             seed: int = 0, out_path: Union[str, Path] = "flight.tlog",
             keep_trace: bool = False) -> SimResult:
    """Simulate one flight and write ``out_path`` (.tlog) and its ``.truth.csv``.

    ``scenario`` is a built-in name (see ``companion.sim.builtin_names()``), a TOML
    path or a :class:`Scenario`. ``duration_s`` overrides the scenario's length (the
    manoeuvre list repeats if it is shorter). The same seed gives the same files.
    """
    sc = load_scenario(scenario)
    validate(sc)  # a Scenario built in Python (replace()) skipped the TOML checks
    duration = flight_duration(sc, duration_s)
    if duration <= 0:
        raise ValueError("duration_s must be positive")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    trace = run_flight(sc, duration, seed)
    streams, truth = build_telemetry(sc, trace, seed)
    from mavlink_bridge.sim_writer import write_tlog  # MAVLink only at the edge

    counts = write_tlog(out_path, streams, sc.telemetry.system_id, sc.telemetry.component_id)
    truth_path = truth_path_for(out_path)
    write_truth_csv(truth_path, truth)
    log.info("simulated %.0f s of %s (seed %d): %s, %s", duration, sc.name, seed, out_path, truth_path)
    return SimResult(out_path, truth_path, sc, duration, seed, counts, trace if keep_trace else None)


def _rng(seed: int, stream: str) -> np.random.Generator:
    """An independent generator per sensor, stable when other sensors change."""
    key = [seed & 0xFFFFFFFF] + [ord(c) for c in stream]
    return np.random.default_rng(np.random.SeedSequence(key))


def _active(failures, kind, t):
    on = np.zeros(t.size, dtype=bool)
    for f in failures:
        if f.kind == kind:
            on |= (t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf))
    return on


def _latest(sample_idx: np.ndarray, at_idx: np.ndarray) -> np.ndarray:
    """Position in ``sample_idx`` of the latest sample at or before each ``at_idx``."""
    return np.clip(np.searchsorted(sample_idx, at_idx, side="right") - 1, 0, sample_idx.size - 1)


def build_telemetry(sc: Scenario, trace: TruthTrace, seed: int):
    """Sensor models -> per-message SI streams (for the tlog) and the truth columns."""
    from mavlink_bridge.sim_writer import TelemetryStream

    tel, sens, fails = sc.telemetry, sc.sensors, sc.failures
    n, dt, boot = trace.n, trace.dt, trace.boot_time_s
    t_of = lambda idx: trace["t"][idx] + boot  # noqa: E731  autopilot clock
    imu_idx = schedule(n, dt, tel.imu_hz, tel.sample_jitter_s, _rng(seed, "sched_imu"))
    vib = vibration_field(trace, sens.vibration, sens.imu.accel_lpf_hz, _rng(seed, "vibration"))
    imu0 = simulate_imu(trace, imu_idx, tel.imu_hz, sens.imu, vib, _rng(seed, "imu0"), fails,
                        sens.vibration.gyro_sensitivity_rad_s_per_m_s2)
    mag0 = simulate_mag(trace, imu_idx, sens.mag, _rng(seed, "mag0"), fails)
    air = simulate_airdata(trace, imu_idx, sens.airdata, _rng(seed, "air"), fails)
    t_imu = t_of(imu_idx)
    streams: List = []
    if tel.profile == "ardupilot":
        streams.append(TelemetryStream("RAW_IMU", t_imu, link_times(t_imu, sc, _rng(seed, "l_imu")), {
            "accel": imu0["accel"], "gyro": imu0["gyro"], "mag": mag0,
            "temperature_c": imu0["temperature_c"]}))
        if sens.imu.second_instance:
            imu1 = simulate_imu(trace, imu_idx, tel.imu_hz, sens.imu, vib, _rng(seed, "imu1"), fails,
                                sens.vibration.gyro_sensitivity_rad_s_per_m_s2)
            mag1 = simulate_mag(trace, imu_idx, sens.mag, _rng(seed, "mag1"), fails)
            streams.append(TelemetryStream("SCALED_IMU2", t_imu, link_times(t_imu, sc, _rng(seed, "l_imu2")), {
                "accel": imu1["accel"], "gyro": imu1["gyro"], "mag": mag1,
                "temperature_c": imu1["temperature_c"]}))
        streams.append(TelemetryStream("SCALED_PRESSURE", t_imu, link_times(t_imu, sc, _rng(seed, "l_press")),
                                       {k: air[k] for k in ("static_pressure_pa", "diff_pressure_pa",
                                                            "temperature_c")}))
    else:
        streams.append(TelemetryStream("HIGHRES_IMU", t_imu, link_times(t_imu, sc, _rng(seed, "l_imu")), {
            "accel": imu0["accel"], "gyro": imu0["gyro"], "mag": mag0,
            "static_pressure_pa": air["static_pressure_pa"], "diff_pressure_pa": air["diff_pressure_pa"],
            "pressure_alt_m": air["pressure_alt_m"], "temperature_c": air["temperature_c"]}))

    # GPS: one GPS_RAW_INT per fix (decimated to gps_msg_hz), stamped when reported
    gps = simulate_gps(trace, sens.gps, _rng(seed, "gps"), fails)
    every = max(1, int(round(sens.gps.rate_hz / tel.gps_msg_hz)))
    sel = np.arange(0, gps["report_idx"].size, every)
    t_gps = t_of(gps["report_idx"][sel])
    streams.append(TelemetryStream("GPS_RAW_INT", t_gps, link_times(t_gps, sc, _rng(seed, "l_gps")), {
        k: v[sel] for k, v in gps.items() if k not in ("meas_idx", "report_idx")}))

    # the autopilot's attitude, lost during ahrs_loss
    att_idx = schedule(n, dt, tel.attitude_hz, tel.sample_jitter_s, _rng(seed, "sched_att"), 0.003)
    att_err = attitude_error_field(trace, sens.ahrs, _rng(seed, "att_err"))
    att = simulate_attitude(trace, att_idx, sens.ahrs, att_err, _rng(seed, "att"))
    keep = ~_active(fails, "ahrs_loss", trace["t"][att_idx])
    t_att = t_of(att_idx[keep])
    streams.append(TelemetryStream("ATTITUDE", t_att, link_times(t_att, sc, _rng(seed, "l_att")),
                                   {k: v[keep] for k, v in att.items()}))

    # fused navigation output: GLOBAL_POSITION_INT and VFR_HUD
    def nav_stream(name, rate, extra):
        idx = schedule(n, dt, rate, tel.sample_jitter_s, _rng(seed, "sched_" + name), 0.007)
        nav = simulate_navigation(trace, idx, sens.ahrs, _rng(seed, "nav_" + name), fails)
        a = simulate_attitude(trace, idx, sens.ahrs, att_err, _rng(seed, "att_" + name))
        t = t_of(idx)
        fields = {"lat_rad": nav["lat_rad"], "lon_rad": nav["lon_rad"], "alt_msl_m": nav["alt_msl_m"],
                  "vel_ned": nav["vel_ned"], "yaw": a["yaw"], "wind_ned": nav["wind_ned"],
                  "relative_alt_m": nav["alt_msl_m"] - sc.initial.terrain_msl_m,
                  "ground_speed": np.hypot(nav["vel_ned"][:, 0], nav["vel_ned"][:, 1])}
        fields.update(extra(idx))
        return TelemetryStream(name, t, link_times(t, sc, _rng(seed, "l_" + name)), fields)

    def hud_extra(idx):
        j = _latest(imu_idx, idx)
        return {"ias_m_s": air["ias_m_s"][j], "climb_rate_m_s": air["climb_rate_m_s"][j],
                "throttle": trace["throttle"][idx]}

    streams.append(nav_stream("GLOBAL_POSITION_INT", tel.global_position_hz, lambda idx: {}))
    streams.append(nav_stream("VFR_HUD", tel.vfr_hud_hz, hud_extra))
    if tel.profile == "ardupilot":
        streams.append(nav_stream("WIND", tel.wind_hz, lambda idx: {}))
    hb_idx = schedule(n, dt, tel.heartbeat_hz, tel.sample_jitter_s, _rng(seed, "sched_hb"), 0.011)
    t_hb = t_of(hb_idx)
    streams.append(TelemetryStream("HEARTBEAT", t_hb, link_times(t_hb, sc, _rng(seed, "l_hb")), {},
                                   dict(HEARTBEAT_CONSTANTS[tel.profile])))
    if tel.profile == "ardupilot" and tel.vibration_hz > 0:
        vib_idx = schedule(n, dt, tel.vibration_hz, tel.sample_jitter_s, _rng(seed, "sched_vib"), 0.013)
        t_vib = t_of(vib_idx)
        # ArduPilot measures it on the raw (unfiltered) accel: same phases, no low-pass
        raw_vib = vibration_field(trace, sens.vibration, 1e9, _rng(seed, "vibration"))["accel"]
        raw = raw_vib + np.column_stack([trace["fx"], trace["fy"], trace["fz"]])
        streams.append(TelemetryStream("VIBRATION", t_vib, link_times(t_vib, sc, _rng(seed, "l_vib")),
                                       {"vibration_m_s2": vibration_levels(raw, dt)[vib_idx]}))
    if tel.aoa_ssa_hz > 0:
        aoa_idx = schedule(n, dt, tel.aoa_ssa_hz, tel.sample_jitter_s, _rng(seed, "sched_aoa"), 0.009)
        r = _rng(seed, "aoa")
        noise = np.radians(sens.ahrs.aoa_noise_deg)
        t_aoa = t_of(aoa_idx)
        streams.append(TelemetryStream("AOA_SSA", t_aoa, link_times(t_aoa, sc, _rng(seed, "l_aoa")), {
            "aoa_rad": trace["alpha"][aoa_idx] + r.normal(0.0, noise, aoa_idx.size),
            "sideslip_rad": trace["beta"][aoa_idx] + r.normal(0.0, noise, aoa_idx.size)}))
    if tel.gcs_heartbeat:  # the GCS's own heartbeat, logged at its (receive) time
        gcs_t = t_of(schedule(n, dt, 1.0, tel.sample_jitter_s, _rng(seed, "sched_gcs"), 0.5))
        streams.append(TelemetryStream("HEARTBEAT", gcs_t, link_times(gcs_t, sc, _rng(seed, "l_gcs")),
                                       {}, dict(HEARTBEAT_CONSTANTS["gcs"]), 255, 190))
    truth = truth_rows(trace, imu_idx, vib, fails)
    return streams, truth
