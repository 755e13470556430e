"""Barometer faults act on the static pressure the pipeline reads, not only on
``baro_alt_m``: on the real 10 Hz log (SCALED_PRESSURE) every baro mode moves the
pressure's ISA altitude as the mode says, and ``baro:scale`` changes the replay."""

from __future__ import annotations

import itertools

import pytest

from companion.inject import Injector, parse_injection
from companion.physics import pressure_altitude_m, static_pressure_pa
from companion.replay import open_input, replay_log
from companion.samples import AirDataSample
from real_data import ALFA_TLOG, needs


def _pressure_samples(n: int = 200):
    _source, batches, _stats = open_input(ALFA_TLOG)
    samples = (s for batch in batches for s in batch
               if isinstance(s, AirDataSample) and s.static_pressure_pa is not None)
    return list(itertools.islice(samples, n))


def test_static_pressure_is_the_inverse_of_the_isa_pressure_altitude():
    for h in (-300.0, 0.0, 312.5, 4000.0, 10_500.0):
        assert pressure_altitude_m(static_pressure_pa(h)) == pytest.approx(h, abs=1e-6)
    assert static_pressure_pa(50_000.0) is None and static_pressure_pa(None) is None


@needs(ALFA_TLOG)
@pytest.mark.parametrize("spec, expected", [
    # the change since the fault's start scaled (h0 = the first sample's), not h from
    # ISA sea level (a 0.5·h0 jump at the start); H0 stands for h0 in ``expected``
    ("baro:scale=1.5@0", lambda h, _dt, h0: h0 + 1.5 * (h - h0)),
    ("baro:bias=20@0", lambda h, _dt, _h0: h + 20.0),
    ("baro:jump=-30@0", lambda h, _dt, _h0: h - 30.0),
    ("baro:drift=2@0", lambda h, dt, _h0: h + 2.0 * dt),
])
def test_every_baro_mode_moves_the_pressure_altitude_of_real_samples(spec, expected):
    samples = _pressure_samples()
    injector = Injector([parse_injection(spec)])
    injector.set_log_start(samples[0].time_s)
    h0 = pressure_altitude_m(samples[0].static_pressure_pa)
    assert h0 > 50.0  # (so that scaling from sea level would show)
    for s in samples:
        out = injector.apply(s)
        got = pressure_altitude_m(out.static_pressure_pa)
        want = expected(pressure_altitude_m(s.static_pressure_pa), s.time_s - samples[0].time_s, h0)
        assert got == pytest.approx(want, abs=1e-6), (spec, s.time_s)


@needs(ALFA_TLOG)
def test_baro_noise_changes_the_pressure_and_stuck_freezes_it():
    samples = _pressure_samples()
    noisy = Injector([parse_injection("baro:noise=3@0")])
    stuck = Injector([parse_injection("baro:stuck@0")])
    for inj in (noisy, stuck):
        inj.set_log_start(samples[0].time_s)
    moved = [pressure_altitude_m(noisy.apply(s).static_pressure_pa)
             - pressure_altitude_m(s.static_pressure_pa) for s in samples]
    assert 2.0 < (sum(d * d for d in moved) / len(moved)) ** 0.5 < 4.0
    assert len({stuck.apply(s).static_pressure_pa for s in samples}) == 1


@needs(ALFA_TLOG)
def test_baro_scale_changes_the_replay_of_a_log_with_static_pressure(tmp_path):
    plain = replay_log(ALFA_TLOG, tmp_path / "plain")
    # (the scale acts on altitude changes since 40 s: ±4 m here, then -16 m near the end;
    # 1.5 failed the baro before only through the 175 m jump of a scale from sea level)
    scaled = replay_log(ALFA_TLOG, tmp_path / "scaled", injections=["baro:scale=5@40"])
    assert scaled["injections"] and plain["rows"] == scaled["rows"]
    assert (tmp_path / "plain" / "estimates.csv").read_bytes() != \
        (tmp_path / "scaled" / "estimates.csv").read_bytes()
    events = (tmp_path / "scaled" / "events.jsonl").read_text()
    assert '"sensor": "baro", "state": "failed"' in events
