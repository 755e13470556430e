"""Roll/pitch of the EKF (issue 13): a yaw error must not become a pitch error in a
turn (Schmidt consider term of the GNSS-gravity update), the attitude is carried
to the epoch between IMU samples, and its σ is honest against truth."""

import math

import numpy as np

from companion.core import Core, EpochPolicy
from companion.ekf import EkfConfig
from companion.ekf.attitude import AttitudeEkf
from companion.ekf.component import EkfComponent
from companion.ekf.gnss_gravity import G0
from companion.ekf.rotations import dcm_body_to_ned
from companion.ekf.synthetic import Segment, SensorErrors, angle_error, simulate_flight
from companion.samples import ImuSample

DEG = math.pi / 180.0


def _turn(bank_deg=40.0, pitch_deg=4.0, yaw_deg=70.0):
    """A coordinated level turn: attitude, w^n = a^n - g^n and the specific force."""
    roll, pitch, yaw = bank_deg * DEG, pitch_deg * DEG, yaw_deg * DEG
    a_c = G0 * math.tan(roll)
    w_ned = np.array([-math.sin(yaw) * a_c, math.cos(yaw) * a_c, -G0])
    f_body = np.array(dcm_body_to_ned(roll, pitch, yaw)).T @ w_ned
    return (roll, pitch, yaw), w_ned, f_body


def _fuse_with_yaw_error(config, yaw_error_deg=8.0, updates=80):
    """The exact measurement of a 40° turn fused into a filter whose tilt is right and
    whose yaw is ``yaw_error_deg`` off (the crab angle of the GNSS course)."""
    (roll, pitch, yaw), w_ned, f_body = _turn()
    ekf = AttitudeEkf(config)
    ekf.set_attitude(roll, pitch, yaw + yaw_error_deg * DEG, 2.0 * DEG, 3.0 * DEG)
    for _ in range(updates):
        ekf.update_gnss_gravity(f_body, w_ned, np.eye(3) * 0.3 ** 2, dt=0.25)
    return math.degrees(ekf.roll - roll), math.degrees(ekf.pitch - pitch)


def test_yaw_error_does_not_become_a_pitch_error_in_a_turn():
    """Without the consider term a yaw error δψ turns into a pitch error ≈ δψ·tan φ
    (the measurement is exact, the tilt starts right: every degree is the leak);
    with it, over one correlation time (80 updates at 4 Hz = 20 s) of an error
    larger than the 5° it is sized for, less than half of that leaks
    (gnss_gravity.gravity_yaw_consider; measured 2.9° → 1.1°). The term guards the
    filter whose ψ the update may not correct (``att_gnss_gravity_aids_yaw`` off, no
    course-bias state), sized at 5°: set explicitly, whatever the defaults. With ψ
    aided the innovation is split between tilt and ψ by P instead (docs/ekf.md)."""
    masked = dict(att_gnss_gravity_aids_yaw=False, att_course_bias_state=False)
    roll_off, pitch_off = _fuse_with_yaw_error(EkfConfig(att_gnss_gravity_yaw_consider_deg=0.0, **masked))
    roll_on, pitch_on = _fuse_with_yaw_error(EkfConfig(att_gnss_gravity_yaw_consider_deg=5.0, **masked))
    assert abs(pitch_off) > 2.0  # the leak is real: 8° of yaw at 40° of bank (2.9°)
    assert abs(pitch_on) < 0.5 * abs(pitch_off), (pitch_on, pitch_off)
    assert abs(roll_on) < 0.5


def test_yaw_consider_term_leaves_level_flight_alone():
    """In level flight w^n ∥ g^n, ∂h/∂ψ = 0: the update is the one without the term."""
    (roll, pitch, yaw), w_ned, f_body = _turn(bank_deg=0.0)
    results = []
    for cfg in (EkfConfig(att_gnss_gravity_yaw_consider_deg=0.0), EkfConfig()):
        ekf = AttitudeEkf(cfg)
        ekf.set_attitude(roll + 3.0 * DEG, pitch - 2.0 * DEG, yaw, 5.0 * DEG, 5.0 * DEG)
        ekf.update_gnss_gravity(f_body, w_ned, np.eye(3) * 0.3 ** 2, dt=0.25)
        results.append((ekf.roll, ekf.pitch, np.array(ekf.P)))
    assert abs(results[0][0] - results[1][0]) < 1e-9 and abs(results[0][1] - results[1][1]) < 1e-9
    assert np.allclose(results[0][2], results[1][2], atol=1e-12)


ROLL_IN = [Segment(12.0, 0.0, 0.0, 25.0), Segment(6.0, 15.0, 0.0, 25.0), Segment(6.0, -15.0, 0.0, 25.0),
           Segment(6.0, 15.0, 0.0, 25.0), Segment(6.0, -15.0, 0.0, 25.0), Segment(8.0, 0.0, 0.0, 25.0)]


def _drive(flight, config, probe=None, imu_every=1):
    """Push the flight through a Core with the EKF (every ``imu_every``-th IMU sample);
    after every IMU sample call ``probe(component, sample)``. Returns the component."""
    comp = EkfComponent(config)
    core = Core([comp], EpochPolicy())
    imu_index = 0
    for s in flight.samples:
        if isinstance(s, ImuSample):
            imu_index += 1
            if (imu_index - 1) % imu_every:
                continue
        core.push(s)
        if probe is not None and isinstance(s, ImuSample):
            probe(comp, s)
    assert not core.errors, core.errors
    return comp


def test_attitude_is_carried_to_an_epoch_between_imu_samples():
    """2.5 Hz IMU, roll reversals of ±20°: 0.3 s after a sample (where a 4 Hz GNSS
    fix makes an epoch) the carried attitude is much closer to the truth than the
    held one, and its variance grows with the gap."""
    # simulated at 50 Hz (dense truth), fed to the EKF at 2.5 Hz
    flight = simulate_flight(ROLL_IN, imu_rate_hz=50.0, gps_rate_hz=4.0, seed=3, ramp_s=1.5,
                             errors=SensorErrors(gyro_noise_rad_s=0.0, accel_noise_m_s2=0.0))
    gap = 0.3
    rows = []

    def probe(comp, s):
        att = comp.attitude
        if att.initialized and s.time_s > 10.0:
            held, carried = att.attitude(), att.attitude_at(s.time_s + gap)
            rows.append((s.time_s + gap, held[0], carried[0], att.extrapolation_variance(s.time_s + gap)))
            assert att.attitude_at(s.time_s - 0.1) == held  # never carried backwards

    _drive(flight, EkfConfig(), probe, imu_every=20)
    t, held, carried, var = (np.array(c) for c in zip(*rows))
    truth = flight.truth_at("roll", t)
    err_held = np.degrees(angle_error(held, truth))
    err_carried = np.degrees(angle_error(carried, truth))
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    assert rms(err_held) > 2.0  # the motion is fast enough for the hold to matter
    assert rms(err_carried) < 0.5 * rms(err_held), (rms(err_carried), rms(err_held))
    assert np.all(var >= 0.0) and var.max() > 0.0


def test_roll_pitch_sigma_is_honest_against_truth():
    """Normalised error of the EKF's roll/pitch on a synthetic flight with gyro/accel
    biases and noise at 10 Hz: share within 1σ and 2σ in a band around the Gaussian
    0.68 / 0.95 (neither overconfident nor uselessly wide)."""
    segments = [Segment(20.0, 0.0, 0.0, 22.0), Segment(30.0, 10.0, 0.0, 22.0), Segment(15.0, 0.0, 3.0, 22.0),
                Segment(30.0, -12.0, 0.0, 22.0), Segment(20.0, 0.0, -2.0, 22.0), Segment(25.0, 8.0, 0.0, 22.0)]
    errors = SensorErrors(gyro_bias_rad_s=(0.004, -0.003, 0.002), accel_bias_m_s2=(0.03, -0.02, 0.0),
                          gyro_noise_rad_s=0.003, accel_noise_m_s2=0.1, gps_vel_noise_m_s=0.1)
    shares = {"roll": [], "pitch": []}
    for seed in (11, 12):
        flight = simulate_flight(segments, imu_rate_hz=10.0, gps_rate_hz=4.0, errors=errors, seed=seed,
                                 ramp_s=4.0)
        rows = []

        def probe(comp, s):
            diag = comp.diagnostics(epoch_s=s.time_s)
            a, sigma = comp.attitude.attitude(), diag.get("attitude_sigma_rad")
            if a is not None and sigma is not None and s.time_s > 20.0:
                rows.append((s.time_s, a[0], a[1], sigma[0], sigma[1]))

        _drive(flight, EkfConfig(), probe)
        t, roll, pitch, s_roll, s_pitch = (np.array(c) for c in zip(*rows))
        for axis, est, sig in (("roll", roll, s_roll), ("pitch", pitch, s_pitch)):
            z = np.abs(angle_error(est, flight.truth_at(axis, t))) / sig
            shares[axis].append(((z <= 1.0).mean(), (z <= 2.0).mean()))
    for axis, values in shares.items():
        one, two = np.mean(values, axis=0)
        assert 0.45 < one < 0.95, (axis, one, two)
        assert 0.80 < two <= 1.0, (axis, one, two)
