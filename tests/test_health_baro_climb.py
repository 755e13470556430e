"""Issue 14, baro drift: ``baro~gps_climb`` (3 s least-squares climb rates, low-passed
over 2 s, 0.15 m/s floor) sees a 1 m/s baro drift before ``baro~gps_alt``'s ramp
reaches 7.5 m, on real JSBSim flights, and stays quiet on clean ones."""

import pytest

from benchmarks.bench_health import alarms, run as bench_run
from companion.chain import SampleChain
from companion.config import load_config
from companion.health.buffers import SampleBuffers
from companion.health.checks_air import BaroVsGpsClimb
from companion.health.residuals import ResidualSpec
from bench_flights import pattern_flight_samples


def test_climb_residual_is_the_slope_difference_over_the_window():
    # baro climbing at 2 m/s, GPS altitude at 1.5 m/s: 0.5 m/s over a 3 s window;
    # with too short a span in the window the check says nothing
    buf = SampleBuffers()
    check = BaroVsGpsClimb(buf, ResidualSpec(sigma_floor=0.15, warmup_s=0.0), window_s=3.0)
    assert check.window_s == 3.0 and check.min_span_s == pytest.approx(1.8)
    for i in range(16):
        t = 0.2 * i
        buf.baro_hist.append((t, 100.0 + 2.0 * t))
        buf.gps_hist.append((t, 0.0, 0.0, 50.0 + 1.5 * t, None, None, None))
    class Epoch:  # the two fields the check reads
        gps_new, suspicious = True, set()
    check.evaluate(3.0, Epoch())
    assert check.residual.status.residual == pytest.approx(0.5)
    short = BaroVsGpsClimb(SampleBuffers(), ResidualSpec(), window_s=3.0)
    for i in range(6):  # 1.0 s of data < 0.6 × 3 s
        short.buf.baro_hist.append((0.2 * i, 0.0))
        short.buf.gps_hist.append((0.2 * i, 0.0, 0.0, 0.0, None, None, None))
    short.evaluate(1.0, Epoch())
    assert short.residual.status.residual is None


@pytest.fixture(scope="module")
def flight_10hz(tmp_path_factory):
    # the bench_health full-run flight (pattern, 10 Hz, seed 700, 240 s)
    return pattern_flight_samples(tmp_path_factory.mktemp("b10"), 10.0, 700)


def test_baro_drift_is_seen_by_the_climb_check_before_the_altitude_ramp(flight_10hz):
    # main: baro~gps_climb (2 s windows, 0.5 s filter, 0.3 m/s floor) saw the 1 m/s as
    # ~3.3σ; baro~gps_alt waited for 5 × 1.5 m of ramp: 9.6 s here (this branch: 5.1 s)
    start = 110.0
    events, t0, _ = bench_run(flight_10hz, [f"baro:drift=1.0@{start}"])
    assert not [e for e in alarms(events) if e.time_s < t0 + start]
    after = [e for e in alarms(events) if e.time_s >= t0 + start]
    assert after and after[0].sensor == "baro", after[:1]
    assert "baro~gps_climb" in after[0].reason
    assert after[0].time_s - (t0 + start) <= 6.5


@pytest.mark.parametrize("rate_hz", [2.5, 50.0])
def test_clean_flight_keeps_the_climb_check_quiet_and_judging(tmp_path, rate_hz):
    # seed 700 at 2.5 Hz had the largest clean |z| offline (2.9σ of the floor); the
    # check must have been judging most of the flight, not silent
    chain = SampleChain(load_config())
    zs, snaps, events = [], 0, []
    for sample in pattern_flight_samples(tmp_path, rate_hz, 700):
        for snap in chain.push(sample):
            events.extend(snap.events)
            snaps += 1
            st = snap.diagnostics["health_checks"]["baro~gps_climb"]
            if st.available and st.z is not None:
                zs.append(abs(st.z))
    assert [f"{e.time_s:.1f} {e.sensor}: {e.reason}" for e in alarms(events)] == []
    assert len(zs) > 0.7 * snaps
    assert max(zs) < 4.0
