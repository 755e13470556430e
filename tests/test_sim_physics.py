"""Physics checks on short simulated flights (tens of seconds of sim time each).

* |specific force| = 1 g in level unaccelerated flight (truth and the logged IMU);
* a steady coordinated turn has bank = atan(V psi_dot / g) within 1 deg;
* ground velocity = air velocity + wind (truth exactly; GPS within its noise, which
  it reports as its speed accuracy);
* GPS course = atan2(vE, vN);
* the accelerometer's vibration spectrum peaks at the scheduled frequency, both the
  engine order at 250 Hz and the low-frequency vibration during an RPM reduction
  at 10 Hz.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d
from scipy.signal import welch
from scipy.spatial.transform import Rotation

from companion.sim import Manoeuvre, load_scenario, read_truth_csv, simulate

G = 9.80665


def _messages(path, names):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    out = {n: [] for n in names}
    while True:
        m = conn.recv_match(type=list(names))
        if m is None:
            return out
        out[m.get_type()].append(m)


@pytest.fixture(scope="module")
def turns(tmp_path_factory):
    """Calm air, steady wind: level, a 30 deg turn, a 45 deg turn, level."""
    sc = load_scenario("turns_calm")
    sc = sc.replace(manoeuvres=(
        Manoeuvre(kind="level", duration_s=12.0),
        Manoeuvre(kind="turn", bank_deg=30.0, turn_deg=-170.0),
        Manoeuvre(kind="turn", bank_deg=45.0, turn_deg=200.0),
        Manoeuvre(kind="level", duration_s=10.0),
    ))
    out = tmp_path_factory.mktemp("turns") / "turns.tlog"
    res = simulate(sc, duration_s=62.0, seed=11, out_path=out, keep_trace=True)
    return res, read_truth_csv(res.truth_path)


def test_level_flight_specific_force_is_one_g(turns):
    res, truth = turns
    level = (truth["phase"] == "level") & (truth["time_boot_s"] < res.boot_time_s + 11.0)
    f = np.column_stack([truth["fx_m_s2"], truth["fy_m_s2"], truth["fz_m_s2"]])[level]
    mag = np.linalg.norm(f, axis=1)
    assert abs(mag.mean() - G) < 0.02 * G
    assert np.all(np.abs(mag - G) < 0.05 * G)
    assert np.all(f[:, 2] < -0.95 * G)  # FRD: the accelerometer reads up as -z
    imu = _messages(res.tlog_path, ["RAW_IMU"])["RAW_IMU"]
    t = np.array([m.time_usec for m in imu]) / 1e6
    acc = np.array([[m.xacc, m.yacc, m.zacc] for m in imu], dtype=float) * G / 1000.0  # mG
    sel = (t >= truth["time_boot_s"][level][0]) & (t <= truth["time_boot_s"][level][-1])
    # noise, bias and vibration average out; 3 % leaves room for bias and scale factor
    assert abs(np.linalg.norm(acc[sel], axis=1).mean() - G) < 0.03 * G


@pytest.mark.parametrize("bank_deg", [30.0, 45.0])
def test_coordinated_turn_bank_matches_turn_rate(turns, bank_deg):
    res, truth = turns
    t = truth["time_boot_s"]
    yaw = np.unwrap(np.radians(truth["yaw_deg"]))
    psi_dot = np.gradient(yaw, t)
    roll = truth["roll_deg"]
    # steady: over +-1 s the bank holds still, no sideslip
    win = int(round(2.0 / np.median(np.diff(t))))

    def still(x, tol):
        return (maximum_filter1d(x, win) - minimum_filter1d(x, win)) < tol

    # and no vertical acceleration: the lift's vertical part carries exactly 1 g
    vert_acc = uniform_filter1d(np.gradient(truth["vd_m_s"], t), 25)
    steady = ((truth["phase"] == "turn") & (np.abs(np.abs(roll) - bank_deg) < 1.5)
              & still(roll, 0.3) & (np.abs(vert_acc) < 0.05)
              & (np.abs(truth["sideslip_deg"]) < 0.2))
    assert steady.sum() > 100, "no steady part in the turn"  # > 2 s at 50 Hz
    predicted = np.degrees(np.arctan(truth["tas_m_s"] * psi_dot / G))
    err = roll[steady] - predicted[steady]
    assert np.max(np.abs(err)) < 1.0, (np.mean(err), np.max(np.abs(err)))
    assert abs(np.mean(np.abs(roll[steady])) - bank_deg) < 1.0
    assert np.max(np.abs(truth["sideslip_deg"][steady])) < 1.0  # coordinated


def _air_velocity_ned(tr):
    a = tr.arrays
    alpha, beta, tas = a["alpha"], a["beta"], a["tas"]
    body = tas[:, None] * np.column_stack([np.cos(alpha) * np.cos(beta), np.sin(beta),
                                           np.sin(alpha) * np.cos(beta)])
    rot = Rotation.from_euler("ZYX", np.column_stack([a["yaw"], a["pitch"], a["roll"]]))
    return rot.apply(body)


def test_ground_velocity_is_air_velocity_plus_wind(turns):
    res, _truth = turns
    tr = res.trace
    a = tr.arrays
    ground = _air_velocity_ned(tr) + np.column_stack([a["wind_n"], a["wind_e"], a["wind_d"]])
    true_v = np.column_stack([a["vn"], a["ve"], a["vd"]])
    assert np.max(np.abs(ground - true_v)) < 0.1
    assert np.hypot(a["wind_steady_n"], a["wind_steady_e"]).mean() > 5.0  # wind was there
    # the GPS measures that ground velocity within its noise (fix time = stamp - latency)
    gps = [m for m in _messages(res.tlog_path, ["GPS_RAW_INT"])["GPS_RAW_INT"] if m.fix_type >= 3]
    lat_s = res.scenario.sensors.gps.latency_s
    t_meas = np.array([m.time_usec for m in gps]) / 1e6 - res.boot_time_s - lat_s
    k = np.round(t_meas / tr.dt).astype(int)
    speed = np.array([m.vel for m in gps]) / 100.0
    cog = np.radians(np.array([m.cog for m in gps]) / 100.0)
    v_gps = np.column_stack([speed * np.cos(cog), speed * np.sin(cog)])
    diff = v_gps - ground[k, :2]
    sigma = res.scenario.sensors.gps.vel_noise_m_s
    assert np.sqrt(np.mean(diff ** 2)) < 1.5 * sigma + 0.01
    assert np.max(np.abs(diff)) < 5 * sigma + 0.02
    # and reports that error as its speed accuracy (the EKF sizes the GNSS-gravity
    # noise by it; it reported twice the error before: docs/ekf.md)
    reported = np.median([m.vel_acc for m in gps]) / 1000.0
    assert 0.8 < np.sqrt(np.mean(diff ** 2)) / reported < 1.25, (np.sqrt(np.mean(diff ** 2)), reported)


def test_gps_course_is_atan2_of_velocity(turns):
    res, _truth = turns
    tr = res.trace
    gps = [m for m in _messages(res.tlog_path, ["GPS_RAW_INT"])["GPS_RAW_INT"] if m.fix_type >= 3]
    t_meas = (np.array([m.time_usec for m in gps]) / 1e6 - res.boot_time_s
              - res.scenario.sensors.gps.latency_s)
    k = np.round(t_meas / tr.dt).astype(int)
    course_true = np.degrees(np.arctan2(tr["ve"][k], tr["vn"][k])) % 360.0
    cog = np.array([m.cog for m in gps]) / 100.0
    err = (cog - course_true + 180.0) % 360.0 - 180.0
    # velocity noise 0.08 m/s at ~50 m/s: ~0.1 deg of course noise
    assert np.sqrt(np.mean(err ** 2)) < 0.3
    assert np.max(np.abs(err)) < 1.0
    assert np.ptp(course_true) > 180.0  # the turns swept the course around


def _spectrum_peak(x, fs, fmin, fmax, nperseg):
    f, pxx = welch(x - np.mean(x), fs=fs, nperseg=nperseg, detrend="linear")
    band = (f >= fmin) & (f <= fmax)
    return f[band][np.argmax(pxx[band])], f[1] - f[0]


def test_engine_vibration_peak_at_rpm_order_high_rate(tmp_path):
    sc = load_scenario("px4_highrate")
    sc = sc.replace(atmosphere=dataclasses.replace(sc.atmosphere, turbulence="calm"),
                    manoeuvres=(Manoeuvre(kind="throttle", throttle=0.75, duration_s=60.0),))
    res = simulate(sc, duration_s=16.0, seed=5, out_path=tmp_path / "vib.tlog")
    truth = read_truth_csv(res.truth_path)
    imu = _messages(res.tlog_path, ["HIGHRES_IMU"])["HIGHRES_IMU"]
    z = np.array([m.zacc for m in imu])[250:]  # skip the first second
    f_sched = np.median(truth["vib_freq_hz"][250:])
    assert 25.0 < f_sched < 60.0  # shaft frequency of a ~2000-2600 rpm engine
    spread = np.ptp(truth["vib_freq_hz"][250:])
    assert spread < 3.0  # fixed throttle: the RPM only follows the airspeed a little
    peak, df = _spectrum_peak(z, 250.0, 5.0, 120.0, 1024)
    assert abs(peak - f_sched) <= max(df, spread / 2), (peak, f_sched)


def test_low_frequency_vibration_during_rpm_reduction_10hz(tmp_path):
    sc = load_scenario("rpm_reduction")
    sc = sc.replace(atmosphere=dataclasses.replace(sc.atmosphere, turbulence="calm"),
                    manoeuvres=(Manoeuvre(kind="level", duration_s=4.0),
                                Manoeuvre(kind="rpm_reduction", throttle=0.0, ramp_s=3.0,
                                          duration_s=40.0, ias_m_s=45.0)))
    res = simulate(sc, duration_s=45.0, seed=2, out_path=tmp_path / "rpm.tlog")
    truth = read_truth_csv(res.truth_path)
    imu = _messages(res.tlog_path, ["RAW_IMU"])["RAW_IMU"]
    z = np.array([m.zacc for m in imu], dtype=float) * G / 1000.0
    hold = np.nonzero((truth["time_boot_s"] > res.boot_time_s + 15.0)
                      & (truth["time_boot_s"] < res.boot_time_s + 45.0))[0]
    f_sched = np.median(truth["vib_freq_hz"][hold])
    assert 0.4 <= f_sched <= 1.5, f_sched  # the thesis' range: down to ~0.5 Hz
    assert truth["engine_rpm"][hold].max() < 1300.0
    peak, df = _spectrum_peak(z[hold], 10.0, 0.2, 4.9, 128)
    assert abs(peak - f_sched) <= max(df, 0.1), (peak, f_sched)


def test_air_data_follows_tas_density_and_altitude(turns):
    res, truth = turns
    msgs = _messages(res.tlog_path, ["VFR_HUD", "SCALED_PRESSURE", "GLOBAL_POSITION_INT"])
    boot = res.boot_time_s
    tt = truth["time_boot_s"]
    # IAS as a pitot reads it: TAS * sqrt(rho / rho0) = sqrt(2 q_c / rho0) at low Mach
    sp = msgs["SCALED_PRESSURE"]
    t_sp = np.array([m.time_boot_ms for m in sp]) / 1e3
    ias_pitot = np.sqrt(2 * np.maximum(np.array([m.press_diff for m in sp]) * 100.0, 0) / 1.225)
    ias_true = np.interp(t_sp, tt, truth["ias_m_s"])
    assert np.sqrt(np.mean((ias_pitot - ias_true) ** 2)) < 0.3
    assert np.all(truth["ias_m_s"] < truth["tas_m_s"])  # 1000 m up: thinner air
    # static pressure -> ISA altitude tracks the true altitude (a constant offset only)
    from companion.sim.sensors.airdata import pressure_altitude_m

    h_baro = pressure_altitude_m(np.array([m.press_abs for m in sp]) * 100.0)
    h_true = np.interp(t_sp, tt, truth["alt_msl_m"])
    d = h_baro - h_true
    assert np.std(d) < 0.6
    # VFR_HUD climb rate follows -vD (lagged)
    hud = msgs["VFR_HUD"]
    gpi = msgs["GLOBAL_POSITION_INT"]
    t_g = np.array([m.time_boot_ms for m in gpi]) / 1e3
    vd_true = np.interp(t_g, tt, truth["vd_m_s"])
    vz = np.array([m.vz for m in gpi]) / 100.0
    assert np.sqrt(np.mean((vz - vd_true) ** 2)) < 0.15
    climb = np.array([m.climb for m in hud])
    assert np.max(np.abs(climb)) < 3.0 and len(hud) > 100
    del boot


def test_autopilot_attitude_is_truth_plus_small_error(turns):
    res, truth = turns
    att = _messages(res.tlog_path, ["ATTITUDE"])["ATTITUDE"]
    t = np.array([m.time_boot_ms for m in att]) / 1e3
    roll = np.degrees([m.roll for m in att])
    pitch = np.degrees([m.pitch for m in att])
    yaw = np.degrees([m.yaw for m in att]) % 360.0
    tt = truth["time_boot_s"]
    e_roll = roll - np.interp(t, tt, truth["roll_deg"])
    e_pitch = pitch - np.interp(t, tt, truth["pitch_deg"])
    yaw_true = np.degrees(np.interp(t, tt, np.unwrap(np.radians(truth["yaw_deg"])))) % 360.0
    e_yaw = (yaw - yaw_true + 180.0) % 360.0 - 180.0
    for e, hi in ((e_roll, 2.0), (e_pitch, 1.5), (e_yaw, 5.0)):
        rms = np.sqrt(np.mean(e ** 2))
        assert 0.01 < rms < hi, rms  # realistic: neither exact nor off


def test_traffic_pattern_circuit_is_flown(tmp_path):
    sc = load_scenario("turns_calm")
    sc = sc.replace(telemetry=dataclasses.replace(sc.telemetry, imu_hz=10.0), manoeuvres=(
        Manoeuvre(kind="pattern", bank_deg=25.0, leg_s=8.0, direction="left", descent_m=60.0,
                  ias_m_s=40.0),))
    res = simulate(sc, duration_s=150.0, seed=1, out_path=tmp_path / "pattern.tlog")
    truth = read_truth_csv(res.truth_path)
    phase = truth["phase"]
    legs = ["pattern_upwind", "pattern_crosswind_turn", "pattern_crosswind",
            "pattern_downwind_turn", "pattern_downwind", "pattern_downwind_descent",
            "pattern_base_turn", "pattern_base", "pattern_final_turn", "pattern_final",
            "pattern_go_around"]
    order = [p for i, p in enumerate(phase) if i == 0 or p != phase[i - 1]]
    assert order[:len(legs)] == legs
    done = np.nonzero(phase == "pattern_go_around")[0][-1]
    first = np.nonzero(phase == "pattern_final")[0]
    # crosswind, downwind, base and final turns, 90 deg left each: on final the
    # heading has come round by -360 deg
    yaw = np.degrees(np.unwrap(np.radians(truth["yaw_deg"])))
    turned = yaw[first[0]] - yaw[0]
    assert turned == pytest.approx(-360.0, abs=12.0)
    assert np.all(truth["roll_deg"][phase == "pattern_base_turn"] < 5.0)  # left bank
    # descended on downwind/base/final by ~descent_m below circuit height, then climbed back
    h0 = truth["alt_msl_m"][0]
    assert truth["alt_msl_m"][first[-1]] == pytest.approx(h0 - 60.0, abs=12.0)
    assert truth["alt_msl_m"][done] == pytest.approx(h0, abs=12.0)
    assert np.min(truth["ias_m_s"][(phase != "pattern_upwind")]) > 30.0  # never near the stall
