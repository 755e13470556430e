"""The rate that carries the EKF output between low-rate IMU samples (issue 13,
rate_forecast.py): a Gauss-Markov forecast from the gyro's own correlation, not the
last rate held."""

import math

import numpy as np

from companion.ekf import EkfConfig
from companion.ekf.delayed import DelayedAttitudeEstimator
from companion.physics import G0
from companion.samples import ImuSample
from companion.ekf.rate_forecast import RateForecast


def _ou(n, dt, tau, sigma, rng):
    """An Ornstein-Uhlenbeck rate (correlation e^{-t/τ}) on a fine grid, exact steps."""
    a = math.exp(-dt / tau)
    out = np.empty(n)
    x = 0.0
    for i in range(n):
        x = a * x + sigma * math.sqrt(1.0 - a * a) * rng.standard_normal()
        out[i] = x
    return out


def test_the_decay_is_measured_from_the_samples():
    """AR(1) rates at 2.5 Hz with ρ = 0.5 / 0.8 / 0.95 per sample: β = −ln ρ / h within
    15 %; memory 0 holds the rate."""
    rng = np.random.default_rng(4)
    h, rhos = 0.4, (0.5, 0.8, 0.95)
    fc = RateForecast(memory_s=600.0)
    x = np.zeros(3)
    for _ in range(3000):
        x = np.array(rhos) * x + np.sqrt(1.0 - np.square(rhos)) * rng.standard_normal(3) * 0.3
        fc.add(tuple(x), h)
    beta, _ = fc._model()
    for b, rho in zip(beta, rhos):
        assert abs(b - (-math.log(rho) / h)) < 0.15 * (-math.log(rho) / h), (beta, rhos)
    gyro, bias, gap = (0.2, -0.1, 0.05), (0.01, 0.0, 0.0), 0.3
    r = fc.rotation(gyro, bias, gap)
    assert abs(r[0]) < abs((gyro[0] - bias[0]) * gap)  # decays toward the mean
    held = RateForecast(memory_s=0.0)
    held.add(gyro, h)
    held.add(gyro, h)
    assert held.rotation(gyro, bias, gap) == tuple((g - b) * gap for g, b in zip(gyro, bias))


def test_a_turbulent_roll_is_carried_closer_to_the_truth_than_with_the_rate_held():
    """Roll rate an OU process (τ = 0.4 s, 20°/s), 2.5 Hz gyro snapshots, 4 Hz GNSS:
    0.3 s after each IMU sample the EKF's carried roll is closer to the truth (measured
    4.7 against 5.5° RMS, the filter's own error included) than the
    same attitude carried with the last rate held (the forecast before this change)."""
    rng = np.random.default_rng(7)
    fine, dur = 0.005, 240.0
    n = int(dur / fine)
    p = _ou(n, fine, 0.4, math.radians(20.0), rng)
    # a bounded roll: the rate of a roll that is itself pulled back to level
    roll = np.empty(n)
    phi = 0.0
    rates = np.empty(n)
    for i in range(n):
        rate = p[i] - 0.5 * phi
        rates[i] = rate
        phi += rate * fine
        roll[i] = phi
    t = np.arange(n) * fine
    est = DelayedAttitudeEstimator(EkfConfig())
    step = int(round(0.4 / fine))
    gps_step = int(round(0.25 / fine))
    last_t = None
    errs_new, errs_held = [], []
    for i in range(0, n - 200):
        if i % gps_step == 0:
            est.gnss_velocity(t[i], (20.0, 0.0, 0.0))
        if i % step:
            continue
        f = (0.0, -G0 * math.sin(roll[i]), -G0 * math.cos(roll[i]))  # eq. (17), unaccelerated
        gyro = (rates[i], 0.0, 0.0)
        est.step(t[i], 0.0 if last_t is None else t[i] - last_t, gyro, f, 0.0, raw_accel=f)
        last_t = t[i]
        if est.initialized and t[i] > 60.0:
            k = i + int(round(0.3 / fine))
            now = est.attitude()
            carried = est.attitude_at(t[i] + 0.3)
            held_rate = now[0] + (gyro[0] - est.bias[0]) * 0.3  # roll only, level: exact
            errs_new.append(carried[0] - roll[k])
            errs_held.append(held_rate - roll[k])
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert len(errs_new) > 300
    assert rms(errs_new) < 0.92 * rms(errs_held), (math.degrees(rms(errs_new)), math.degrees(rms(errs_held)))


def _imu_times(log):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder, source, times = Decoder(), open_log(log), []
    for msg, log_time in source:
        times += [s.time_s for s in decoder.decode(msg, log_time) if isinstance(s, ImuSample)]
    source.close()
    return np.array(sorted(times))


def test_on_a_real_2_5_hz_flight_the_rows_between_imu_samples_get_closer(tmp_path):
    """alfa_2hz ``engine`` 2018-10-18 (the worst 2.5 Hz log in bench_rates), AHRS lost at
    30 % (32.6 s): on the rows ≥ 0.2 s after an IMU sample, from the loss + 5 s, where the
    output is carried, the EKF roll is closer to the recorded attitude than with the
    rate held (``output_rate_memory_s = 0``, the previous carry). Measured: 3.91 against
    4.34° (on all rows after the loss + 5 s: 3.25 against 3.44°, bench_rates)."""
    import csv
    import dataclasses

    from real_data import ALFA_2HZ_DIR, require

    from companion.config import load_config
    from companion.replay import replay_log

    log = require(ALFA_2HZ_DIR / "alfa_engine__2018-10-18-11-04-35.tlog")
    times = _imu_times(log)
    base = load_config()
    between = {}
    for memory in (0.0, base.ekf.output_rate_memory_s):
        cfg = dataclasses.replace(base, ekf=dataclasses.replace(base.ekf, output_rate_memory_s=memory))
        out = tmp_path / f"m{memory:g}"
        replay_log(log, out, ["ahrs:loss@32.6"], config=cfg)
        with open(out / "estimates.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh)]
        t0 = float(rows[0]["time_boot_s"])
        rows = [r for r in rows if r["ekf_roll_deg"] and r["ref_roll_deg"] and float(r["time_boot_s"]) - t0 >= 37.6]
        t = np.array([float(r["time_boot_s"]) for r in rows])
        e = np.array([(float(r["ekf_roll_deg"]) - float(r["ref_roll_deg"]) + 180.0) % 360.0 - 180.0 for r in rows])
        age = t - times[np.clip(np.searchsorted(times, t + 1e-6) - 1, 0, len(times) - 1)]
        between[memory] = float(np.sqrt(np.mean(e[age >= 0.2] ** 2)))
    held, forecast = between[0.0], between[base.ekf.output_rate_memory_s]
    print(f"roll RMS on carried rows: held {held:.3f}, forecast {forecast:.3f} deg")
    assert forecast < 0.95 * held, (forecast, held)
