"""Property tests of the configuration loader: any TOML text gives either a valid
config or a ConfigError naming the section/key; never another exception. And any
config the loader accepts must build and run the pipeline without an exception."""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
from functools import lru_cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from companion.config import SECTIONS, ConfigError, config_from_mapping, load_config
from companion.chain import SampleChain
from mavlink_bridge.decode import Decoder
from mavlink_bridge.logs import open_log
from tlog import level_flight

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
RUNS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

KNOWN_KEYS = {name: [f.name for f in dataclasses.fields(cls)] for name, cls in SECTIONS.items()}


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_value(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_string(text: str) -> str:
    """A TOML basic string: control characters, DEL, quote and backslash escaped."""
    return '"' + "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or c in '\x7f"\\' else c
                         for c in text) + '"'


def toml_document(doc: dict) -> str:
    lines = []
    for section, table in doc.items():
        lines.append(f"[{toml_string(section)}]")
        lines.extend(f"{toml_string(k)} = {toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


scalars = st.one_of(
    st.booleans(), st.integers(-2**63, 2**63 - 1), st.integers(-3, 300),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-10.0, 1000.0),
    st.sampled_from([0.0, -1.0, 1e-12, 1e300, math.nan, math.inf]),
    st.text(max_size=12), st.sampled_from(["", "ahrs", "gps", "udpin:0.0.0.0:14550", "tcp/127.0.0.1:7447"]))
values = st.one_of(scalars, st.lists(scalars, max_size=4),
                   st.lists(st.sampled_from(["ahrs", "gps", "roll_gravity", "bogus"]), max_size=5),
                   st.dictionaries(st.text(max_size=5), scalars, max_size=2))


@st.composite
def documents(draw):
    doc = {}
    for section in draw(st.lists(st.sampled_from(list(SECTIONS) + ["bogus_section"]), max_size=4,
                                 unique=True)):
        keys = KNOWN_KEYS.get(section, []) + ["bogus_key"]
        chosen = draw(st.lists(st.sampled_from(keys), max_size=4, unique=True))
        doc[section] = {k: draw(values) for k in chosen}
    return doc


def _load_text(text: str):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.toml"
        path.write_text(text, encoding="utf-8")
        return load_config(path)


@FAST
@given(st.text(max_size=200))
def test_arbitrary_text_is_a_config_or_a_config_error(text):
    try:
        _load_text(text)
    except ConfigError as exc:
        assert str(exc)


@FAST
@given(documents())
def test_random_documents_fail_naming_a_section_or_key(doc):
    try:
        config = _load_text(toml_document(doc))
    except ConfigError as exc:
        message = str(exc)
        assert any(f"[{section}]" in message for section in doc), message
        return
    for section, table in doc.items():  # what was accepted is what was written
        for key, value in table.items():
            got = getattr(getattr(config, section), key)
            if isinstance(value, float):
                assert got == value and math.isfinite(got)
            elif isinstance(value, list):
                assert list(got) == value


@FAST
@given(st.sampled_from([(s, k) for s, keys in KNOWN_KEYS.items() for k in keys]), values)
def test_one_bad_value_is_an_error_naming_that_key(section_key, value):
    section, key = section_key
    try:
        config = config_from_mapping({section: {key: value}})
    except ConfigError as exc:
        assert key in str(exc) or _names_key_by_rule(section, str(exc)), str(exc)
        return
    got = getattr(getattr(config, section), key)
    if isinstance(got, float):
        assert math.isfinite(got), f"[{section}] {key} accepted {got!r}"


def _names_key_by_rule(section: str, message: str) -> bool:
    """Cross-key rules (e.g. [health] exit_k < enter_k) name the keys they relate."""
    return f"[{section}]" in message and any(k in message for k in KNOWN_KEYS[section])


# -- any accepted config runs ------------------------------------------------------

@lru_cache(maxsize=None)
def _short_flight():
    with tempfile.TemporaryDirectory() as tmp:
        path = level_flight(Path(tmp) / "f.tlog", seconds=2.0)
        decoder = Decoder()
        return tuple(s for msg, t in open_log(path) for s in decoder.decode(msg, t))


numeric_overrides = st.dictionaries(
    st.sampled_from([(s, f.name) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)
                     if f.type in ("float", "int", float, int)]),
    st.one_of(st.integers(-5, 400), st.floats(-5.0, 1e4), st.sampled_from([0, 1, 1e-9, 1e9])),
    max_size=4)


@RUNS
@given(numeric_overrides)
def test_every_config_the_loader_accepts_runs_the_pipeline(overrides):
    doc = {}
    for (section, key), value in overrides.items():
        cls_field = next(f for f in dataclasses.fields(SECTIONS[section]) if f.name == key)
        if cls_field.type in ("int", int):
            value = int(value)
        doc.setdefault(section, {})[key] = value
    try:
        config = config_from_mapping(doc)
    except ConfigError:
        return  # refused, clearly: fine
    logging.disable(logging.WARNING)
    try:
        chain = SampleChain(config)
        for sample in _short_flight():
            for snap in chain.push(sample):
                assert all(v is None or math.isfinite(v) for v in snap.values.values())
        chain.flush()
    finally:
        logging.disable(logging.NOTSET)
    assert chain.core.errors == {}, (doc, chain.core.errors)


# -- regressions --------------------------------------------------------------------

@pytest.mark.parametrize("text, key", [
    ("[timebase]\nreorder_window_s = nan\n", "reorder_window_s"),
    ("[core]\noutput_max_rate_hz = 0\n", "output_max_rate_hz"),
    ("[core]\noutput_min_rate_hz = -1.0\n", "output_min_rate_hz"),
    ("[timebase]\nreorder_window_s = -0.5\n", "reorder_window_s"),
    ("[estimators]\nimu_max_age_s = inf\n", "imu_max_age_s"),
])
def test_values_that_would_break_the_pipeline_are_config_errors(text, key):
    with pytest.raises(ConfigError, match=key):
        _load_text(text)


def _run_errors(section, key, value):
    config = config_from_mapping({section: {key: value}})
    chain = SampleChain(config)
    logging.disable(logging.WARNING)
    try:
        for sample in _short_flight():
            chain.push(sample)
        chain.flush()
    finally:
        logging.disable(logging.NOTSET)
    return chain.core.errors


@pytest.mark.parametrize("section, key, value", [
    # each of these once broke its component (found by the property above); now refused
    ("estimators", "derivative_window_s", -1.0),  # IndexError in observe
    ("estimators", "rate_window_s", -1.0),  # IndexError in observe
    ("estimators", "wind_tau_s", 0.0),  # ZeroDivisionError in epoch
    ("estimators", "mag_level_tau_s", 0.0),  # ZeroDivisionError in epoch
    ("estimators", "mag_rate_window_s", -1.0),  # IndexError in observe
    ("ekf", "att_r_accel_mg", 1e-9),  # LinAlgError in observe
    ("prefilter", "window_s", 1e9),  # MemoryError in observe
    ("prefilter", "preset_step_hz", 1e-9),  # MemoryError in observe
    ("prefilter", "pass_ripple_db", 1e9),  # OverflowError in observe
])
def test_owner_sections_refuse_values_that_break_their_component(section, key, value):
    with pytest.raises(ConfigError, match=key):
        _run_errors(section, key, value)
