"""Inputs at 1-2 Hz and links that are not FIFO (issue 13, bench_robust's fragile
cases): the EKF output age follows the IMU interval, the roll estimators' σ carry
their inputs' lag, and a stream that overtakes itself switches the replay time base
to a reorder window (the live service keeps releasing on arrival)."""

import math

import pytest

from companion.config import load_config
from companion.ekf.config import EkfConfig
from companion.ekf.output_age import OutputAgeLimit
from companion.estimators.base import Inputs, lag_sigma
from companion.estimators.config import EstimatorsConfig
from companion.estimators.roll_mag_heading_rate import RollMagHeadingRate
from companion.estimators.signals import WindowDerivative
from companion.samples import ImuSample
from companion.service.engine import live_config
from companion.timebase import TimeAligner

G = 9.80665


def test_output_age_limit_follows_the_measured_imu_interval():
    cfg = EkfConfig()
    age = OutputAgeLimit.from_config(cfg)
    for i in range(40):  # 10 Hz: the fixed 0.5 s is the larger
        age.on_imu(0.1 * i)
    assert age.limit_s == cfg.max_output_age_s
    t = 4.0
    for i in range(40):  # 2 Hz thinned from 8.3 Hz: 0.48 / 0.6 s intervals
        t += 0.48 if i % 2 else 0.6
        age.on_imu(t)
    assert 1.5 * 0.48 <= age.limit_s <= 1.5 * 0.6
    age.on_imu(t + 5.0)  # a gap the filter re-initialises on: not an interval
    assert age.limit_s <= 1.5 * 0.6
    slow = OutputAgeLimit(0.5, 1.5, ceiling_s=1.0)
    for i in range(20):  # 1.25 Hz: capped at max_dt_s (the next sample re-initialises)
        slow.on_imu(0.8 * i)
    assert slow.limit_s == 1.0
    off = OutputAgeLimit(0.5, 0.0, 1.0)
    for i in range(20):
        off.on_imu(0.6 * i)
    assert off.limit_s == 0.5
    with pytest.raises(ValueError):
        EkfConfig(max_output_age_intervals=-1.0)


@pytest.mark.parametrize("order", [1, 2])
def test_derivative_eval_time_is_where_its_rate_belongs(order):
    d = WindowDerivative(1.5, order)
    psi_ddot = 0.4  # ψ = ½·ψ̈·t²: ψ̇(t) = ψ̈·t
    for i in range(4):  # a 2 Hz compass
        t = 0.5 * i
        d.add(t, 0.5 * psi_ddot * t * t)
    rate, _ = d.rate(1.5)
    te = d.eval_time
    assert te == (0.75 if order == 1 else 1.5)
    assert rate == pytest.approx(psi_ddot * te, abs=1e-9)  # exact at eval_time, not now


def test_lag_sigma_is_the_roll_moved_during_the_lag():
    x = Inputs(now=0.0, gyro=(0.3, 0.0, 0.0), gyro_age_s=0.2)
    assert lag_sigma(x, 0.75, 0.7) == pytest.approx(0.3 * 0.95)
    assert lag_sigma(Inputs(now=0.0), 0.75, 0.7) == pytest.approx(0.7 * 0.75)  # no gyro: bound
    assert lag_sigma(x, 0.0, 0.7) == 0.0


def _turn(phi, v=20.0):
    """Inputs of a steady coordinated level turn at bank ``phi``."""
    psi_dot = G * math.tan(phi) / v
    return Inputs(now=10.0, tas=v, gps_speed=v, pitch=0.0,
                  gyro=(0.0, psi_dot * math.sin(phi), psi_dot * math.cos(phi))), psi_dot


def test_mag_heading_rate_roll_sigma_grows_with_lag_and_rate_beyond_the_gyro():
    cfg = EstimatorsConfig()
    est = RollMagHeadingRate(cfg)
    x, psi_dot = _turn(math.radians(45.0))
    x.mag_heading_rate = (psi_dot, 0.005)
    phi, sigma = est.compute(x)
    assert phi == pytest.approx(math.radians(45.0), abs=1e-6) and sigma < math.radians(3.0)
    # rolling in at 0.4 rad/s with a 2 Hz compass's 0.75 s lag: the roll of 0.75 s ago
    x.gyro = (0.4,) + x.gyro[1:]
    x.mag_heading_rate_lag_s = 0.75
    _, sigma_lag = est.compute(x)
    assert sigma_lag >= 0.4 * 0.75
    # bench_robust's case: the levelled compass says -2.6 rad/s in a 0.5 rad/s turn,
    # a roll of -79° for +45°; σ was 1° (atan is flat there)
    x.gyro = (0.0,) + x.gyro[1:]
    x.mag_heading_rate_lag_s = 0.0
    x.mag_heading_rate = (-2.6, 0.01)
    phi_bad, sigma_bad = est.compute(x)
    assert phi_bad < math.radians(-75.0)
    assert sigma_bad > 0.5 * abs(phi_bad - math.atan(-psi_dot * 20.0 / G))


def _imu(t, log_t):
    return ImuSample(t, log_t, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), 0, "RAW_IMU")


def test_a_stream_that_overtakes_itself_switches_to_the_reorder_window():
    tb = TimeAligner(adaptive_reorder_window_s=0.3)
    order = [0.0, 0.1, 0.2, 0.3, 0.5, 0.4, 0.6, 0.8, 0.7, 0.9, 1.0, 1.2, 1.1, 1.3, 1.4, 1.5]
    out = []
    for i, t in enumerate(order):
        out += tb.push(_imu(t, 100.0 + 0.1 * i))
    out += tb.flush()
    times = [s.time_s for s in out]
    assert tb.counters["reorder_adopted"] == 1
    assert tb.counters["late"] == 1  # only the one that showed the disorder
    assert times == sorted(times) and len(times) == len(order) - 1
    # a FIFO stream never waits: each sample leaves on its own push
    fifo = TimeAligner(adaptive_reorder_window_s=0.3)
    for i in range(20):
        assert [s.time_s for s in fifo.push(_imu(0.1 * i, 100.0 + 0.1 * i))] == [0.1 * i]
    assert "reorder_adopted" not in fifo.counters


def test_the_live_service_never_adopts_a_reorder_window():
    cfg = load_config()
    assert cfg.timebase.adaptive_reorder_window_s == 0.3
    assert live_config(cfg).timebase.adaptive_reorder_window_s == 0.0


def test_a_fixed_output_age_above_max_dt_is_kept():
    # the interval-based extension is capped by max_dt_s, the configured limit is not
    # (it dropped to max_dt_s after the first IMU interval; review18)
    from companion.ekf.output_age import OutputAgeLimit

    age = OutputAgeLimit(fixed_s=1.5, intervals=1.5, ceiling_s=1.0)
    for i in range(20):
        age.on_imu(0.1 * i)
    assert age.limit_s == 1.5
    slow = OutputAgeLimit(fixed_s=0.5, intervals=1.5, ceiling_s=1.0)
    for i in range(20):
        slow.on_imu(0.9 * i)
    assert slow.limit_s == 1.0  # 1.35 s by interval, capped by max_dt_s
