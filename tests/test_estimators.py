"""Each estimator of Kosacki & Tomczyk §2.1-2.7 (and the companions) on exact synthetic truth."""

import math

import numpy as np
import pytest

from companion.estimators.base import Inputs
from companion.estimators.config import EstimatorsConfig
from companion.estimators.gravity import PitchGravity, RollGravity
from companion.estimators.heading import HeadingGpsCourse, HeadingGpsWind, HeadingMag
from companion.estimators.pitch_accel import PitchAccel
from companion.estimators.pitch_fpa_aoa import PitchFpaAoa
from companion.estimators.roll_mag_heading_rate import RollMagHeadingRate
from companion.estimators.roll_track_rate import RollTrackRate
from companion.estimators.roll_yaw_rate import RollYawRate
from companion.estimators.signals import WindowDerivative, euler_rates
from companion.physics import tilt_compensated_heading, wrap_2pi, wrap_pi
from companion.estimators.wind import GroundspeedWind, TrackWind, WindLearner

G = 9.80665
CFG = EstimatorsConfig()
D = math.radians


def steady_turn_rates(phi, theta, psi_dot):
    """Body rates of a steady turn (eq. 2 with dΦ/dt = dΘ/dt = 0)."""
    return (-psi_dot * math.sin(theta), psi_dot * math.sin(phi) * math.cos(theta),
            psi_dot * math.cos(phi) * math.cos(theta))


# ---------------------------------------------------------------- signals
def test_wrap_angles():
    assert wrap_pi(D(190)) == pytest.approx(D(-170))
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_2pi(D(-10)) == pytest.approx(D(350))
    assert 0.0 <= wrap_2pi(-1e-18) < 2 * math.pi


@pytest.mark.parametrize("order", [1, 2])
def test_derivative_exact_on_a_ramp_with_jittered_timestamps(order):
    rng = np.random.default_rng(1)
    d = WindowDerivative(window_s=1.0, order=order)
    t = 0.0
    for _ in range(60):
        t += 0.1 + rng.uniform(-0.03, 0.03)
        d.add(t, 3.0 - 0.7 * t)
    rate, se = d.rate(t)
    assert rate == pytest.approx(-0.7, abs=1e-9)
    assert se < 1e-6


def test_derivative_unwraps_angles_across_north():
    d = WindowDerivative(window_s=1.0, order=2, angle=True)
    for i in range(30):
        t = i * 0.1
        d.add(t, wrap_2pi(D(350) + D(20) * t))  # crosses 360° -> 0°
    assert d.rate(2.9)[0] == pytest.approx(D(20), rel=1e-9)


def test_derivative_robust_to_noise_and_quantisation():
    rng = np.random.default_rng(2)
    d = WindowDerivative(window_s=2.0, order=2)
    rates = []
    for i in range(400):
        t = i * 0.1
        y = round(20.0 + 0.5 * t + rng.normal(0, 0.2), 1)  # 0.2 m/s noise, 0.1 quantum
        d.add(t, y)
        r = d.rate(t)
        if r is not None:
            rates.append(r[0])
    err = np.array(rates[30:]) - 0.5
    # a two-point difference would have σ ≈ 0.2·√2/0.1 ≈ 2.8 m/s²
    assert np.sqrt(np.mean(err ** 2)) < 0.35


def test_derivative_gap_resets_and_bad_samples_are_counted():
    d = WindowDerivative(window_s=1.0, order=1, max_gap_s=1.0)
    for i in range(11):
        d.add(i * 0.1, float(i))
    assert d.rate(1.0) is not None
    d.add(1.0, 99.0)  # duplicate time: ignored
    d.add(1.05, float("nan"))
    assert d.rejected == 2
    d.add(5.0, 0.0)  # long gap: reset
    assert d.rate(5.0) is None
    assert d.rate(100.0) is None  # too old


def test_tilt_compensated_heading_recovers_yaw():
    from companion.estimators.synthetic import _rot_x, _rot_y, _rot_z
    m_ned = np.array([0.2, 0.03, 0.45])
    for roll, pitch, yaw in [(0.0, 0.0, D(30)), (D(25), D(8), D(200)), (D(-40), D(-10), D(359))]:
        r = _rot_z(np.array(yaw)) @ _rot_y(np.array(pitch)) @ _rot_x(np.array(roll))
        m_body = r.T @ m_ned
        expected = wrap_2pi(yaw - math.atan2(m_ned[1], m_ned[0]))  # minus declination
        got = tilt_compensated_heading(tuple(m_body), roll, pitch)
        assert abs(wrap_pi(got - expected)) < 1e-9


def test_euler_rates_eq1_in_steady_turn():
    phi, theta, psi_dot = D(30), D(5), 0.2
    droll, dpitch, dyaw = euler_rates(phi, theta, *steady_turn_rates(phi, theta, psi_dot))
    assert (droll, dpitch, dyaw) == pytest.approx((0.0, 0.0, psi_dot), abs=1e-12)


# ---------------------------------------------------------------- §2.1
def test_pitch_accel_eq6_with_tas_change():
    est = PitchAccel(CFG)
    x = Inputs(now=0.0, specific_force=(G * math.sin(D(6)) + 0.8, 0.0, -G * math.cos(D(6))),
               gyro=(0.0, 0.0, 0.0), tas=25.0, tas_rate=(0.8, 0.0))
    value, sigma = est.estimate(x)
    assert value == pytest.approx(D(6), abs=1e-9)
    assert sigma > 0.0


def test_pitch_accel_invalid_inputs():
    est = PitchAccel(CFG)
    base = dict(now=0.0, specific_force=(9.0, 0.0, -3.0), gyro=(0.0, 0.0, 0.0), tas=25.0)
    assert est.estimate(Inputs(**base, tas_rate=(-1.0, 0.0))) is None  # |arg| > 1
    assert "arcsin" in est.reason
    assert est.estimate(Inputs(**dict(base, tas=3.0), tas_rate=(0.0, 0.0))) is None
    assert est.estimate(Inputs(**dict(base, gyro=(0.0, 1.0, 0.0)), tas_rate=(0.0, 0.0))) is None
    assert est.estimate(Inputs(now=0.0, tas=25.0, tas_rate=(0.0, 0.0))) is None  # no accel
    nan = Inputs(**dict(base, specific_force=(float("nan"), 0.0, -G)), tas_rate=(0.0, 0.0))
    assert est.estimate(nan) is None


# ---------------------------------------------------------------- §2.2
def _fpa_inputs(gamma, alpha, v, ahrs=True, n=1.0, roll=0.0, now=0.0):
    a_z = n * G * math.cos(gamma)
    return Inputs(now=now, specific_force=(0.0, 0.0, -a_z), tas=v, ias=v,
                  climb_rate=(v * math.sin(gamma), 0.01), roll=roll,
                  ahrs_pitch=(gamma + alpha * math.cos(roll)) if ahrs else None)


def test_pitch_fpa_aoa_learns_b_then_frozen_estimates_climb():
    c = EstimatorsConfig(fpa_aoa_offset=False)
    est = PitchFpaAoa(c)
    b_true = 40.0  # α = B·a_z/(g V² cosγ)
    t = 0.0
    assert est.estimate(_fpa_inputs(0.0, b_true / 25 ** 2, 25.0, now=t)) is None  # unlearned
    for v in (22.0, 25.0, 28.0) * 20:  # learn while the AHRS pitch is trusted
        t += 0.1
        alpha = b_true / v ** 2
        est.estimate(_fpa_inputs(0.0, alpha, v, now=t))
    assert est.B == pytest.approx(b_true, rel=1e-4)  # prior-limited
    # AHRS gone: B frozen; a 6° climb at 24 m/s
    gamma, v = D(6), 24.0
    alpha = b_true / v ** 2
    value, sigma = est.estimate(_fpa_inputs(gamma, alpha, v, ahrs=False, now=t + 0.1))
    assert value == pytest.approx(gamma + alpha, abs=1e-5)
    assert est.B == pytest.approx(b_true, rel=1e-4)  # prior-limited


def test_pitch_fpa_aoa_with_offset_and_bank():
    est = PitchFpaAoa(CFG)  # learns α0 too
    t, a0, b = 0.0, D(-1.5), 35.0
    for i in range(400):
        t += 0.1
        v, n = 20.0 + 8.0 * math.sin(0.05 * i), 1.0 + 0.2 * (i % 7) / 6
        est.estimate(_fpa_inputs(0.0, a0 + b * n / v ** 2, v, n=n, now=t))
    v, n, roll, gamma = 23.0, 1.15, D(30), D(-3)
    alpha = a0 + b * n / v ** 2
    value, _ = est.estimate(_fpa_inputs(gamma, alpha, v, n=n, roll=roll, ahrs=False, now=t + 0.1))
    assert value == pytest.approx(gamma + alpha * math.cos(roll), abs=D(0.05))


def test_pitch_fpa_aoa_invalid():
    est = PitchFpaAoa(CFG)
    x = _fpa_inputs(0.0, 0.05, 25.0)
    x.climb_rate = (30.0, 0.1)  # dH/dt > V_T: |arcsin arg| > 1
    assert est.estimate(x) is None
    x = _fpa_inputs(0.0, 0.05, 25.0)
    x.climb_rate = None
    assert est.estimate(x) is None


# ---------------------------------------------------------------- §2.3
@pytest.mark.parametrize("phi_deg,theta_deg", [(30, 0), (45, 5), (-20, -3), (15, 10)])
def test_roll_yaw_rate_exact_in_steady_turn(phi_deg, theta_deg):
    phi, theta, v = D(phi_deg), D(theta_deg), 25.0
    psi_dot = G * math.tan(phi) / v
    x = Inputs(now=0.0, gyro=steady_turn_rates(phi, theta, psi_dot), tas=v, pitch=theta)
    value, _ = RollYawRate(CFG).estimate(x)
    assert value == pytest.approx(phi, abs=1e-7)
    # the printed eq. 12 (r_Z = r cosΘ cosΦ) would be badly low at these banks
    r = x.gyro[2]
    printed = math.atan(r * math.cos(theta) * math.cos(phi) * v / G)
    if abs(phi_deg) >= 30:
        assert abs(printed - phi) > D(4)


def test_roll_yaw_rate_uses_ground_speed_without_airspeed_and_none_when_slow():
    phi, v = D(20), 22.0
    x = Inputs(now=0.0, gyro=steady_turn_rates(phi, 0.0, G * math.tan(phi) / v), gps_speed=v)
    assert RollYawRate(CFG).estimate(x)[0] == pytest.approx(phi, abs=1e-7)
    x.gps_speed = 2.0
    assert RollYawRate(CFG).estimate(x) is None
    x.gps_speed, x.gyro = 22.0, (1.5, 0.0, 0.1)  # rolling fast: not a steady turn
    assert RollYawRate(CFG).estimate(x) is None


# ---------------------------------------------------------------- §2.4 / §2.5
def test_roll_track_rate_eq13():
    phi, gs = D(25), 30.0
    x = Inputs(now=0.0, gps_speed=gs, course_rate=(G * math.tan(phi) / gs, 0.001))
    value, sigma = RollTrackRate(CFG).estimate(x)
    assert value == pytest.approx(phi, abs=1e-9)
    assert sigma > 0
    x.gps_speed = 1.0
    assert RollTrackRate(CFG).estimate(x) is None


@pytest.mark.parametrize("estimator", ["track", "yaw"])
@pytest.mark.parametrize("phi_deg,f_y", [(30.0, 1.5), (-40.0, 2.5), (10.0, -1.0)])
def test_coordinated_turn_sigma_covers_a_skidding_turn(estimator, phi_deg, f_y):
    # a skidding level turn: f_y = a_h cosΦ − g sinΦ ≠ 0, so the turn's acceleration
    # a_h = g tanΦ + f_y/cosΦ no longer gives the bank (§2.3/§2.4 assume f_y = 0)
    phi, v = D(phi_deg), 22.0
    a_h = G * math.tan(phi) + f_y / math.cos(phi)
    psi_dot = a_h / v
    skid = (0.0, f_y, -G / math.cos(phi) - f_y * math.tan(phi))  # f_z = −a_h sinΦ − g cosΦ
    if estimator == "track":
        est, x = RollTrackRate(CFG), Inputs(now=0.0, gps_speed=v, course_rate=(psi_dot, 0.001))
    else:
        est, x = RollYawRate(CFG), Inputs(now=0.0, gyro=steady_turn_rates(phi, 0.0, psi_dot), gps_speed=v)
    _, sigma_blind = est.estimate(x)  # no accelerometer: input noise + floor only
    x.specific_force = skid
    value, sigma = est.estimate(x)
    err = abs(value - phi)
    assert err > 3.0 * sigma_blind  # the model error the old σ did not show
    assert err <= 1.3 * sigma  # ≈ |f_y| cosΦ / g (first order), within 30 %
    x.specific_force = (0.0, 0.0, -G / math.cos(phi))  # coordinated: no extra σ
    assert est.estimate(x)[1] == pytest.approx(sigma_blind)


def test_roll_track_rate_crab_correction_in_wind():
    # air velocity east at 25 m/s, wind 6 m/s from the south (towards north)
    phi, va, w = D(20), 25.0, (6.0, 0.0)
    vg = (w[0], va)
    gs = math.hypot(*vg)
    crab = math.atan2(w[0], va)
    track_rate = G * math.tan(phi) * math.cos(crab) / gs  # ⊥ part of the lift acceleration
    x = Inputs(now=0.0, gps_speed=gs, gps_vel_ne=vg, course_rate=(track_rate, 0.0), wind_ne=w)
    assert RollTrackRate(CFG).estimate(x)[0] == pytest.approx(phi, abs=1e-9)


def test_roll_mag_heading_rate_eq14():
    phi, v = D(-35), 20.0
    x = Inputs(now=0.0, tas=v, mag_heading_rate=(G * math.tan(phi) / v, 0.0))
    assert RollMagHeadingRate(CFG).estimate(x)[0] == pytest.approx(phi, abs=1e-9)
    x.tas = None
    assert RollMagHeadingRate(CFG).estimate(x) is None


# ---------------------------------------------------------------- gravity companions
def test_gravity_companions_level_and_turn():
    roll, pitch = D(10), D(4)
    f = (G * math.sin(pitch), -G * math.sin(roll) * math.cos(pitch),
         -G * math.cos(roll) * math.cos(pitch))
    x = Inputs(now=0.0, specific_force=f, gyro=(0.0, 0.0, 0.0))
    assert RollGravity(CFG).estimate(x)[0] == pytest.approx(roll, abs=1e-12)
    assert PitchGravity(CFG).estimate(x)[0] == pytest.approx(pitch, abs=1e-12)
    x.gyro = (0.0, 0.05, 0.15)  # turning: gravity direction is not observable
    assert RollGravity(CFG).estimate(x) is None
    x.gyro = None
    assert PitchGravity(CFG).estimate(x) is None


# ---------------------------------------------------------------- §2.6 / §2.7 / heading
def test_track_wind_eq15_with_corrected_sin_cos():
    x = Inputs(now=0.0, tas=20.0, heading_no_gps=D(90), wind_ne=(-5.0, 0.0))
    track, _ = TrackWind(CFG).estimate(x)
    gs, _ = GroundspeedWind(CFG).estimate(x)
    # flying east (Ψ = 90°) at 20 m/s with 5 m/s towards south: GS_N = −5, GS_E = 20
    assert track == pytest.approx(math.atan2(20.0, -5.0), abs=1e-12)
    assert gs == pytest.approx(math.hypot(20.0, 5.0), abs=1e-12)
    # the printed eq. 15 (GS_E = V cosΨ + U_E, GS_N = V sinΨ + U_N) gives ~166°, not ~104°
    printed = wrap_2pi(math.atan2(20 * math.cos(D(90)), 20 * math.sin(D(90)) - 5.0))
    assert abs(wrap_pi(printed - track)) > D(60)
    assert TrackWind(CFG).estimate(Inputs(now=0.0, tas=20.0, heading_no_gps=0.0)) is None


def test_wind_learner_then_heading_gps_wind_eq15_inverted():
    learner = WindLearner(CFG)
    wind, tas = (2.0, -3.0), 22.0
    for i in range(200):
        psi = D(3.0 * i)  # flying a slow circle
        vg = (tas * math.cos(psi) + wind[0], tas * math.sin(psi) + wind[1])
        learner.update(Inputs(now=i * 0.1, tas=tas, gps_vel_ne=vg, ahrs_heading=psi))
    assert learner.ready
    assert learner.wind_ne == pytest.approx(wind, abs=1e-9)
    psi = D(250)
    vg = (tas * math.cos(psi) + wind[0], tas * math.sin(psi) + wind[1])
    est = HeadingGpsWind(CFG)
    value, sigma = est.estimate(Inputs(now=0.0, gps_vel_ne=vg, wind_ne=learner.wind_ne))
    assert value == pytest.approx(psi, abs=1e-9)
    assert est.estimate(Inputs(now=0.0, gps_vel_ne=vg)) is None  # no wind learned
    # frozen without a trusted heading
    before = learner.wind_ne
    learner.update(Inputs(now=30.0, tas=tas, gps_vel_ne=(0.0, 0.0)))
    assert learner.wind_ne == before


def test_heading_gps_course_and_mag():
    x = Inputs(now=0.0, gps_course=D(123), gps_speed=15.0)
    assert HeadingGpsCourse(CFG).estimate(x)[0] == pytest.approx(D(123))
    x.gps_speed = 1.0
    assert HeadingGpsCourse(CFG).estimate(x) is None
    mag = HeadingMag(CFG)
    decl = D(8)
    field = (0.2 * math.cos(-decl), 0.2 * math.sin(-decl), 0.4)  # nose north (true)
    assert mag.estimate(Inputs(now=0.0, mag_field=field, roll=0.0, pitch=0.0)) is None
    mag.estimate(Inputs(now=0.1, mag_field=field, roll=0.0, pitch=0.0, ahrs_heading=0.0))
    value, _ = mag.estimate(Inputs(now=0.2, mag_field=field, roll=0.0, pitch=0.0))
    assert abs(wrap_pi(value)) < 1e-9


def test_pitch_accel_uses_inertial_acceleration_projected_on_air_velocity():
    # steady turn in wind: TAS constant, the GPS velocity accelerates sideways only
    # relative to the air velocity; projecting on v_GPS − wind gives u̇ = 0 exactly.
    theta, va, wind = D(3), 25.0, (0.0, 6.0)
    psi = D(40)
    air = (va * math.cos(psi), va * math.sin(psi))
    a_turn = 2.0  # m/s², perpendicular to the air velocity
    acc = (-a_turn * math.sin(psi), a_turn * math.cos(psi))
    x = Inputs(now=0.0, specific_force=(G * math.sin(theta), 0.0, -G), tas=va,
               tas_rate=(0.7, 0.0),  # a gust: airspeed changes, no inertial acceleration
               gps_vel_ne=(air[0] + wind[0], air[1] + wind[1]), gps_speed=30.0,
               gps_accel_ne=(acc[0], acc[1], 0.0), wind_ne=wind)
    assert PitchAccel(CFG).estimate(x)[0] == pytest.approx(theta, abs=1e-12)
    paper = PitchAccel(EstimatorsConfig(pitch_accel_speed_rate="tas")).estimate(x)[0]
    assert paper == pytest.approx(math.asin(math.sin(theta) - 0.7 / G), abs=1e-12)


def test_mag_calibrator_learns_hard_iron_and_declination():
    from companion.estimators.mag_calibration import MagCalibrator, _dcm
    rng = np.random.default_rng(4)
    m_ned = np.array([0.18, 0.03, 0.43])
    b = np.array([-0.09, -0.03, 0.03])
    cal = MagCalibrator(min_learn_s=5.0)
    for i in range(600):
        t = i * 0.1
        roll, pitch, yaw = D(30) * math.sin(0.3 * t), D(10) * math.sin(0.2 * t), D(6) * t
        c = np.array(_dcm(roll, pitch, yaw))
        field = c.T @ m_ned + b + rng.normal(0, 0.002, 3)
        cal.update(t, tuple(field), roll, pitch, yaw)
    assert cal.ready
    assert cal.offset == pytest.approx(tuple(b), abs=0.003)
    assert cal.declination_rad == pytest.approx(math.atan2(m_ned[1], m_ned[0]), abs=D(0.5))
    corrected = cal.correct(tuple(np.array(_dcm(0.0, 0.0, D(77))).T @ m_ned + b))
    heading = wrap_2pi(tilt_compensated_heading(corrected, 0.0, 0.0) + cal.declination_rad)
    assert heading == pytest.approx(D(77), abs=D(0.5))


def test_heading_mag_sigma_carries_the_levelling_error_and_the_sample_age():
    mag = HeadingMag(CFG)
    field = (0.2, 0.0, 0.4)  # nose north, tan(inclination) = 2
    base = dict(mag_field=field, roll=0.0, pitch=0.0, mag_declination=0.0,
                mag_heading_sigma=D(1.0), tan_inclination=2.0)
    _, s_ahrs = mag.estimate(Inputs(now=0.0, level_sigma=0.0, **base))
    _, s_virtual = mag.estimate(Inputs(now=0.1, level_sigma=D(2.0), **base))
    # a 2° levelling σ at inclination atan(2) adds 4° in quadrature
    assert s_virtual == pytest.approx(math.sqrt(s_ahrs ** 2 + D(4.0) ** 2), rel=1e-9)
    # a sample 0.3 s old in a 20 °/s level turn: carried to the epoch by ψ̇·age
    value, _ = mag.estimate(Inputs(now=0.2, mag_age_s=0.3, gyro=(0.0, 0.0, D(20)), **base))
    assert wrap_pi(value) == pytest.approx(D(6.0), abs=1e-9)


def test_gravity_roll_sigma_covers_the_bank_of_a_coordinated_turn():
    """In a coordinated 15° turn the specific force lies along body z: the gravity roll
    reads wings level, so its σ must hold the bank the turn rate implies (eq. 13)."""
    from companion.estimators.gravity import RollGravity, turn_bank
    bank, speed = math.radians(15.0), 50.0
    course_rate = G * math.tan(bank) / speed  # 0.053 rad/s: under the 0.06 rad/s rate gate
    f_body = (0.0, 0.0, -G / math.cos(bank))  # |f| - g = 0.35 m/s²: under the 0.4 gate
    gyro = (0.0, course_rate * math.sin(bank), course_rate * math.cos(bank))
    turning = Inputs(now=1.0, specific_force=f_body, gyro=gyro, gps_speed=speed,
                     course_rate=(course_rate, 0.001))
    roll, sigma = RollGravity(CFG).estimate(turning)
    assert abs(roll) < 1e-9  # reads wings level, 15° off
    assert turn_bank(turning) == pytest.approx(bank, rel=1e-9)
    assert sigma >= bank
    straight = Inputs(now=1.0, specific_force=(0.0, 0.0, -G), gyro=(0.0, 0.0, 0.0), gps_speed=speed,
                      course_rate=(0.0, 0.001))
    _, sigma_straight = RollGravity(CFG).estimate(straight)
    assert sigma_straight < math.radians(5.0)
    # without GNSS the gyro's turn rate and the airspeed give the same bank
    no_gps = Inputs(now=1.0, specific_force=f_body, gyro=gyro, tas=speed)
    assert turn_bank(no_gps) == pytest.approx(bank, rel=1e-9)
