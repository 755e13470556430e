"""Delayed-accelerometer fusion (thesis ch. 8, eq. 8.1-8.3)."""

import math

import numpy as np

from companion.core import FilteredImu
from companion.ekf import AttitudeEkf, DelayedAttitudeEstimator, DynamicsDetector, EkfConfig
from companion.ekf.synthetic import Segment, SensorErrors, rms, run_component, simulate_flight

G0 = 9.80665
DEG = math.pi / 180.0
CFG = EkfConfig(filter_rate_hz=0.0, init_requires_steady=False, centripetal_compensation=False,
                gyro_trapezoidal=False)


def _rocking(duration_s=60.0, rate_hz=50.0, amp_deg=6.0, period_s=8.0, bias=(0.01, -0.01, 0.0),
             seed=0):
    """A slow roll/pitch rocking at rest: the accelerometer is pure gravity, rates stay
    under the detector thresholds, so it aids all the time — delay matters."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    w = 2 * math.pi / period_s
    roll = amp_deg * DEG * np.sin(w * t)
    pitch = 0.5 * amp_deg * DEG * np.sin(0.5 * w * t)
    roll_dot = amp_deg * DEG * w * np.cos(w * t)
    pitch_dot = 0.5 * amp_deg * DEG * 0.5 * w * np.cos(0.5 * w * t)
    # body rates for yaw ≡ 0 (inverse of eq. 16)
    p = roll_dot
    q = pitch_dot * np.cos(roll)
    r = -pitch_dot * np.sin(roll)
    f = G0 * np.stack([np.sin(pitch), -np.sin(roll) * np.cos(pitch), -np.cos(roll) * np.cos(pitch)], 1)
    gyro = np.stack([p, q, r], 1) + np.asarray(bias) + rng.normal(0, 0.002, (t.size, 3))
    f = f + rng.normal(0, 0.05, f.shape)
    return t, gyro, f, roll, pitch


def _delayed_accel(t, f, delay_s):
    """The accelerometer as a pre-filter would deliver it: ``delay_s`` late."""
    return np.stack([np.interp(t - delay_s, t, f[:, k]) for k in range(3)], 1)


def _run_delayed(t, gyro, accel, declared_delay, cfg=CFG):
    est = DelayedAttitudeEstimator(cfg)
    out = []
    last = None
    for i in range(t.size):
        dt = 0.0 if last is None else t[i] - last
        last = t[i]
        d = declared_delay[i] if np.ndim(declared_delay) else declared_delay
        est.step(t[i], dt, gyro[i], accel[i], d)
        out.append(est.attitude() or (math.nan,) * 3)
    return est, np.array(out)


def test_zero_delay_is_the_undelayed_filter_step_for_step():
    t, gyro, f, _, _ = _rocking(duration_s=20.0)
    est, delayed = _run_delayed(t, gyro, f, 0.0)
    # reference: the plain attitude EKF + detector loop of ch. 5 §2.1.2
    ekf, det = AttitudeEkf(CFG), DynamicsDetector(CFG)
    ref = []
    for i in range(t.size):
        if i == 0:
            ekf.initialize(f[0])
            ref.append((ekf.roll, ekf.pitch, ekf.yaw))
            continue
        ekf.predict(gyro[i], t[i] - t[i - 1])
        b = ekf.bias
        det.update_gyro(t[i], float(np.linalg.norm(gyro[i] - b)), ekf.heading_rate(gyro[i]))
        det.update_accel(t[i], float(np.linalg.norm(f[i])))
        if det.evaluate(t[i]):
            ekf.update_accel(f[i])
        ref.append((ekf.roll, ekf.pitch, ekf.yaw))
    assert est.accel_updates > 0.8 * t.size
    assert np.allclose(delayed, np.array(ref), atol=1e-12, rtol=0)
    assert np.allclose(est.bias, ekf.bias, atol=1e-15)


def test_declared_delay_is_compensated_and_output_is_current():
    t, gyro, f, roll, pitch = _rocking(duration_s=60.0)
    late = _delayed_accel(t, f, 0.35)
    _, compensated = _run_delayed(t, gyro, late, 0.35)
    _, ignored = _run_delayed(t, gyro, late, 0.0)
    m = t > 20.0
    err_comp = rms(np.degrees(compensated[m, 0] - roll[m]))
    err_ign = rms(np.degrees(ignored[m, 0] - roll[m]))
    # compared with the *current* truth: the delayed estimator's output is not late
    assert err_comp < 0.3
    assert err_ign > 2.0 * err_comp


def test_variable_delay_stays_accurate():
    t, gyro, f, roll, pitch = _rocking(duration_s=60.0)
    delay = np.where((t // 10).astype(int) % 2 == 0, 0.1, 0.4)  # the pre-filter switching bands
    late = np.stack([np.interp(t - delay, t, f[:, k]) for k in range(3)], 1)
    est, out = _run_delayed(t, gyro, late, delay)
    m = t > 15.0
    assert rms(np.degrees(out[m, 0] - roll[m])) < 0.5
    assert rms(np.degrees(out[m, 1] - pitch[m])) < 0.5
    assert est.stale_accel > 0  # when the delay shrank, older samples were skipped


def test_component_uses_filtered_imu_and_its_delay():
    """Through the pipeline component: FilteredImu (late by accel_delay_s) is used
    with its delay; the estimate is as good as with the raw accelerometer."""
    flight = simulate_flight([Segment(10.0, speed_m_s=0.0), Segment(50.0, speed_m_s=20.0,
                                                                      climb_deg=3.0)],
                             imu_rate_hz=25.0, errors=SensorErrors(gyro_bias_rad_s=(0.01, 0.01, 0.0)),
                             seed=11)
    accel = np.array([s.specific_force_m_s2 for s in flight.imu])
    t = np.array([s.time_s for s in flight.imu])
    delay = 0.3
    late = _delayed_accel(t, accel, delay)
    index = {s.time_s: i for i, s in enumerate(flight.imu)}

    def prefilter(sample):
        i = index[sample.time_s]
        return FilteredImu(sample.time_s, tuple(late[i]), sample.gyro_rad_s, delay, 0.0, 2.0)

    run = run_component(flight.samples, filtered=prefilter)
    assert run.component.attitude.delay_s == delay
    assert run.component.diagnostics()["accel_delay_s"] == delay
    raw = run_component(flight.samples)
    m = run.t > 25.0
    truth = flight.truth_at("pitch", run.t[m])
    assert rms(np.degrees(run.pitch[m] - truth)) < 0.5
    assert abs(rms(np.degrees(run.pitch[m] - truth)) - rms(np.degrees(raw.pitch[m] - truth))) < 0.3
