"""The simulated flights bench_health runs its cases on, for tests that replay one
case's flight: the "pattern" scenario at an IMU rate, ATTITUDE at up to 10 Hz."""

import dataclasses

from benchmarks.bench_health import decode
from companion.sim.runner import simulate
from companion.sim.scenario import load_scenario


def pattern_flight_samples(tmp_path, rate_hz, seed, duration=240.0):
    """Decoded samples of a JSBSim "pattern" flight written as a tlog in ``tmp_path``."""
    sc = load_scenario("pattern")
    sc = dataclasses.replace(sc, telemetry=dataclasses.replace(
        sc.telemetry, imu_hz=rate_hz, attitude_hz=min(rate_hz, 10.0)))
    path = tmp_path / f"f{seed}.tlog"
    simulate(sc, duration_s=duration, seed=seed, out_path=path)
    return decode(path)
