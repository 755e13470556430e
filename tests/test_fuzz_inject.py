"""Property tests of ``--inject`` specs: any string is an Injection or an
InjectionSpecError (never another exception); every spec the parser accepts can be
applied to every kind of sample and run through the chain without an exception."""

from __future__ import annotations

import logging
import math
import tempfile
from functools import lru_cache
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from companion.inject import MODES, Injection, InjectionSpecError, Injector, parse_injection
from companion.health_types import SENSORS
from companion.chain import SampleChain
from companion.samples import AirDataSample, MagSample
from mavlink_bridge.decode import Decoder
from mavlink_bridge.logs import open_log
from tlog import level_flight

MANY = settings(max_examples=200, deadline=None)
RUNS = settings(max_examples=25, deadline=None)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-0", "1e308", "-1e308", "1e400", "nan", "inf", "-inf", "1_000", "0x10",
                     " 5", "5 ", "", "+3", "1e-320", "٣"]),
    st.integers(-10**30, 10**30).map(str))


@st.composite
def specs(draw):
    sensor = draw(st.one_of(st.sampled_from(SENSORS), st.text(max_size=6)))
    mode = draw(st.one_of(st.sampled_from(MODES), st.text(max_size=6)))
    text = f"{sensor}:{mode}"
    if draw(st.booleans()):
        text += "=" + draw(numbers)
    text += "@" + draw(numbers)
    if draw(st.booleans()):
        text += ":" + draw(numbers)
    return text


@MANY
@given(st.one_of(st.text(max_size=40), specs()))
def test_any_string_is_an_injection_or_a_clear_error(text):
    try:
        inj = parse_injection(text)
    except InjectionSpecError as exc:
        assert "--inject" in str(exc)
        return
    assert isinstance(inj, Injection)
    assert inj.sensor in SENSORS and inj.mode in MODES
    assert math.isfinite(inj.start_s) and inj.start_s >= 0
    assert inj.end_s is None or (math.isfinite(inj.end_s) and inj.end_s > inj.start_s)
    assert inj.value is None or math.isfinite(inj.value)


@lru_cache(maxsize=None)
def _flight():
    with tempfile.TemporaryDirectory() as tmp:
        path = level_flight(Path(tmp) / "f.tlog", seconds=2.0)
        decoder = Decoder()
        return tuple(s for msg, t in open_log(path) for s in decoder.decode(msg, t))


extreme_values = st.one_of(st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, 1e154, 1.7e308, -1.0]),
                           st.floats(allow_nan=False, allow_infinity=False))
valid_specs = st.builds(
    lambda sensor, mode, value, start, length:
        f"{sensor}:{mode}" + (f"={value!r}" if mode not in ("loss", "stuck") else "")
        + f"@{start!r}" + (f":{start + length!r}" if length else ""),
    st.sampled_from(SENSORS), st.sampled_from(MODES), extreme_values,
    st.sampled_from([0.0, 0.5, 1.0]), st.sampled_from([0.0, 0.5, 5.0]))


@RUNS
@given(st.lists(valid_specs, min_size=1, max_size=3))
def test_every_accepted_injection_runs_through_the_chain(spec_texts):
    injections = []
    for text in spec_texts:
        try:
            injections.append(parse_injection(text))
        except InjectionSpecError:
            pass  # e.g. noise=-1: refused clearly
    if not injections:
        return
    # Applied alone, no sample may raise; the sample stays a sample (NaN = missing is fine).
    injector = Injector(injections)
    for sample in _flight():
        out = injector.apply(sample)
        assert out is None or type(out) is type(sample)
    logging.disable(logging.WARNING)
    try:
        chain = SampleChain(injections=injections)
        for sample in _flight():
            for snap in chain.push(sample):
                assert all(v is None or math.isfinite(v) for v in snap.values.values())
        chain.flush()
    finally:
        logging.disable(logging.NOTSET)


# -- regressions --------------------------------------------------------------------

def test_huge_airspeed_scale_does_not_overflow():
    # (new/old)**2 of a float raised OverflowError (a source with IAS and dp: ARSP).
    injector = Injector([parse_injection("airspeed:scale=1e200@0")])
    out = injector.apply(AirDataSample(1.0, 1.0, ias_m_s=20.0, diff_pressure_pa=250.0, source="ARSP"))
    assert out.ias_m_s == pytest.approx(2e201) and out.diff_pressure_pa == math.inf


def test_negative_zero_noise_is_zero_noise():
    # noise=-0.0 passed the ">= 0" check and numpy then refused scale -0.0.
    injector = Injector([parse_injection("mag:noise=-0.0@0")])
    sample = MagSample(1.0, 1.0, (0.2, 0.0, 0.4), 0, "RAW_IMU")
    assert injector.apply(sample).field_gauss == sample.field_gauss
