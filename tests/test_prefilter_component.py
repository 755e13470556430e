"""PrefilterComponent on synthetic IMU streams through the real core."""

import math

import numpy as np
import pytest

from companion.config import load_config
from companion.core import Component, Core
from companion.pipeline import build_components
from companion.prefilter import PrefilterConfig
from companion.prefilter.component import PrefilterComponent
from companion.samples import ImuSample

from real_data import ALFA_TLOG, require


class Probe(Component):
    """Runs after the pre-filter in ``observe``: sees what it set for this sample."""

    name = "probe"

    def __init__(self):
        self.seen = []

    def observe(self, sample, cache):
        if isinstance(sample, ImuSample):
            self.seen.append((sample, cache.filtered_imu))


def _stream(fs=43.0, seconds=30.0, jitter=0.002, vib=None, seed=0, t0=100.0, instance=0):
    """Level flight IMU; ``vib(t)`` adds a vibration to accel x."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    times = t0 + np.arange(n) / fs + rng.uniform(-jitter, jitter, n)
    out = []
    for t in times:
        ax = 0.3 * math.sin(2 * math.pi * 0.1 * t) + (vib(t - t0) if vib else 0.0)
        out.append(ImuSample(time_s=float(t), log_time_s=float(t),
                             specific_force_m_s2=(ax, 0.0, -9.81),
                             gyro_rad_s=(0.01 * math.sin(t), 0.0, 0.02), instance=instance))
    return out


def _run(samples, config=PrefilterConfig()):
    pre, probe = PrefilterComponent(config), Probe()
    core = Core([pre, probe])
    snaps = [s for s in (core.push(x) for x in samples) if s is not None]
    return pre, probe, snaps


def test_filtered_imu_is_set_before_the_sample_is_stored():
    vib = lambda t: 1.0 * math.sin(2 * math.pi * 3.0 * t) if t > 10 else 0.0
    pre, probe, snaps = _run(_stream(vib=vib))
    assert pre.rate.rate_hz == pytest.approx(43.0, rel=0.01)
    for sample, filt in probe.seen[20:]:
        assert filt is not None and filt.time_s == sample.time_s
    # no vibration: accel and gyro on the same constant bank -> same delay
    early = [f for s, f in probe.seen if 2.0 < s.time_s - 100.0 < 9.0]
    assert all(f.accel_delay_s == pytest.approx(f.gyro_delay_s) for f in early)
    assert all(f.accel_delay_s < 0.1 for f in early)
    # 3 Hz vibration on x: bandwidth narrows, delay grows, x is cleaned, z intact
    late = [(s, f) for s, f in probe.seen if s.time_s - 100.0 > 14.0]
    assert all(f.accel_bandwidth_hz < 2.0 for _, f in late)
    assert all(f.accel_delay_s > f.gyro_delay_s for _, f in late)
    raw_x = np.array([s.specific_force_m_s2[0] for s, _ in late])
    filt_x = np.array([f.specific_force_m_s2[0] for _, f in late])
    assert np.std(filt_x) < 0.5 * np.std(raw_x)
    assert all(abs(f.specific_force_m_s2[2] + 9.81) < 1e-9 for _, f in late)
    # channels in the snapshot, CSV column names from the units
    last = snaps[-1]
    assert last.values["accel_bandwidth"] == pytest.approx(late[-1][1].accel_bandwidth_hz)
    assert last.values["accel_delay"] == pytest.approx(late[-1][1].accel_delay_s)
    cols = {c.name: c.column for c in PrefilterComponent.channels}
    assert cols == {"accel_bandwidth": "accel_bandwidth_hz", "accel_delay": "accel_delay_s"}
    assert last.diagnostics["prefilter"]["mode"] == "adaptive"


def test_gap_resets_and_rate_survives():
    a = _stream(seconds=10.0)
    b = _stream(seconds=10.0, t0=a[-1].time_s + 2.0, seed=1)
    pre, probe, _ = _run(a + b)
    assert pre.counters["gaps"] == 1
    assert pre.rate.rate_hz == pytest.approx(43.0, rel=0.01)
    first_after = [f for s, f in probe.seen if s is b[0]][0]
    # steady-state restart: the first filtered value is the raw one
    assert first_after.specific_force_m_s2 == pytest.approx(b[0].specific_force_m_s2, abs=1e-12)


def test_non_finite_sample_is_counted_and_not_published():
    s = _stream(seconds=5.0)
    bad = ImuSample(time_s=s[100].time_s, log_time_s=0.0,
                    specific_force_m_s2=(float("nan"), 0.0, -9.81), gyro_rad_s=(0.0, 0.0, 0.0))
    pre, probe, _ = _run(s[:100] + [bad] + s[101:])
    assert pre.counters["non_finite"] == 1
    assert probe.seen[100][1] is None
    assert probe.seen[101][1] is not None


def test_low_rate_imu_passes_through_with_zero_delay():
    pre, probe, snaps = _run(_stream(fs=10.0, seconds=20.0, jitter=0.01))
    assert pre.rate.rate_hz == pytest.approx(10.0, rel=0.02)
    for sample, filt in probe.seen[60:]:  # after the rate estimate (two fits agree)
        assert filt.specific_force_m_s2 == sample.specific_force_m_s2
        assert filt.accel_delay_s == 0.0 and filt.gyro_delay_s == 0.0
        assert filt.accel_bandwidth_hz == pytest.approx(5.0, rel=0.05)  # Nyquist
    assert snaps[-1].values["accel_delay"] == 0.0


def test_other_imu_instances_are_ignored_and_disabled_is_raw():
    prim = _stream(seconds=3.0)
    other = _stream(seconds=3.0, instance=1, seed=5)
    merged = sorted(prim + other, key=lambda s: s.time_s)
    pre, probe, _ = _run(merged)
    assert pre.counters["samples"] == len(prim)
    pre, probe, _ = _run(prim, PrefilterConfig(enabled=False))
    assert all(f.specific_force_m_s2 == s.specific_force_m_s2 and f.accel_delay_s == 0.0
               for s, f in probe.seen)


def test_pipeline_has_the_prefilter_first():
    comps = build_components(load_config())
    assert isinstance(comps[0], PrefilterComponent)
    assert load_config().prefilter == PrefilterConfig()


def test_real_log_imu_rate_degrades_to_passthrough():
    tlogs = [require(ALFA_TLOG)]
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    source, decoder, samples = open_log(tlogs[0]), Decoder(), []
    try:
        for msg, log_time in source:
            samples += [s for s in decoder.decode(msg, log_time) if isinstance(s, ImuSample)
                        and s.source == "RAW_IMU"]
            if len(samples) >= 400:
                break
    finally:
        source.close()
    assert len(samples) >= 50, "too few RAW_IMU messages in the real log"
    samples.sort(key=lambda s: s.time_s)
    pre, probe, _ = _run(samples)
    assert 5.0 < pre.rate.rate_hz < 20.0  # the README's 10 Hz RAW_IMU
    assert all(f is None or f.accel_delay_s == 0.0 for _, f in probe.seen)


def test_config_section_validates():
    from companion.config import ConfigError, config_from_mapping

    cfg = config_from_mapping({"prefilter": {"enabled": False, "fade_s": 0.5}})
    assert cfg.prefilter.enabled is False and cfg.prefilter.fade_s == 0.5
    with pytest.raises(ConfigError):
        config_from_mapping({"prefilter": {"false_alarm": 2.0}})
    with pytest.raises(ConfigError):
        config_from_mapping({"prefilter": {"no_such_key": 1}})


def test_garbage_samples_never_crash():
    s = _stream(seconds=4.0)
    junk = [
        ImuSample(time_s=float("nan"), log_time_s=0.0, specific_force_m_s2=(0.0, 0.0, -9.8),
                  gyro_rad_s=(0.0, 0.0, 0.0)),
        ImuSample(time_s=s[60].time_s + 1e-4, log_time_s=0.0, specific_force_m_s2=None,
                  gyro_rad_s=(0.0, 0.0, 0.0)),
        ImuSample(time_s=s[60].time_s + 2e-4, log_time_s=0.0, specific_force_m_s2=(1.0, 2.0),
                  gyro_rad_s=(0.0, float("inf"), 0.0)),
        ImuSample(time_s=s[60].time_s - 5.0, log_time_s=0.0,  # time going backwards
                  specific_force_m_s2=(0.0, 0.0, -9.8), gyro_rad_s=(0.0, 0.0, 0.0)),
    ]
    pre, probe, _ = _run(s[:61] + junk + s[61:])
    assert pre.counters["non_finite"] == 3 and pre.counters["backwards"] == 1
    assert probe.seen[-1][1] is not None and probe.seen[-1][1].time_s == s[-1].time_s
