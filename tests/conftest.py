"""Test-suite settings.

Under CI (``CI`` set) hypothesis runs derandomized: the property tests explore the
same examples on every run, so a red CI run is reproducible and a green one is not
luck. The long, randomised exploration is ``benchmarks/fuzz_atheris.py``.
"""

import os

import pytest

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="module")
def turning_flight():
    """50 Hz synthetic flight: 10 s at rest, 20 s straight, a 20 s 12°/s turn, 10 s straight,
    with a gyro bias (the late-fix and GNSS-time-stamp tests' common flight)."""
    from companion.ekf.synthetic import Segment, SensorErrors, simulate_flight
    return simulate_flight([Segment(10.0, speed_m_s=0.0), Segment(20.0, speed_m_s=20.0),
                            Segment(20.0, turn_rate_deg_s=12.0, speed_m_s=20.0),
                            Segment(10.0, speed_m_s=20.0)],
                           imu_rate_hz=50.0, errors=SensorErrors(gyro_bias_rad_s=(0.01, 0.0, 0.005)),
                           seed=4)
