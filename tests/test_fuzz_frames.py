"""Shared fuzzing material: hypothesis strategies for MAVLink messages and frames,
byte-level frame builders (MAVLink 1/2, signed, wrong length with a valid CRC) and
the sanity check every decoded sample must pass (the builders and the check live in
:mod:`companion.testing.mavlink_frames`). The tests here check that the builders
make what they claim (pymavlink parses them back).

Imported by the other ``test_fuzz_*`` modules.
"""

from __future__ import annotations

import dataclasses
import math

from hypothesis import given, settings, strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.samples import AttitudeSample
from companion.testing.mavlink_frames import (CLASS_BY_NAME, DECODED_TYPES, IGNORED_TYPES,
                                              INT_RANGE, frame_with_length, pack, parse_all,
                                              sample_problems)

#: what the other test_fuzz_* modules and test_hardening_service import from here
__all__ = ["FUZZ", "frame_with_length", "mavlink_messages", "pack", "parse_all", "sample_problems"]

FUZZ = settings(max_examples=60, deadline=None, derandomize=False)

FLOAT32_MAX = 3.4028234663852886e38
SPECIAL_FLOATS = (0.0, -0.0, math.nan, math.inf, -math.inf, FLOAT32_MAX, -FLOAT32_MAX,
                  1e-45, -1e-30, 1.0, -1.0, 65535.0, 1e6)


def int_values(ftype: str):
    lo, hi = INT_RANGE[ftype]
    edges = sorted({lo, hi, 0, 1, max(lo, -1), hi // 2, 65535 if hi >= 65535 else hi})
    return st.one_of(st.sampled_from(edges), st.integers(lo, hi))


def float_values(ftype: str):
    width = 32 if ftype == "float" else 64
    return st.one_of(st.sampled_from(SPECIAL_FLOATS),
                     st.floats(width=width, allow_nan=True, allow_infinity=True),
                     st.floats(-1e4, 1e4, width=width))


def field_values(ftype: str, length: int):
    if ftype == "char":
        return st.binary(max_size=length)
    base = float_values(ftype) if ftype in ("float", "double") else int_values(ftype)
    if length:
        return st.lists(base, min_size=length, max_size=length)
    return base


@st.composite
def mavlink_messages(draw, names=DECODED_TYPES + IGNORED_TYPES):
    """A message object of one of ``names`` with any (extreme, NaN, inf) field values."""
    cls = CLASS_BY_NAME[draw(st.sampled_from(names))]
    # fieldtypes follow fieldnames; array_lengths follow the wire order
    length = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    values = [draw(field_values(t, length[name])) for name, t in zip(cls.fieldnames, cls.fieldtypes)]
    return cls(*values)


# -- the builders do what they say ---------------------------------------------------

@FUZZ
@given(mavlink_messages(), st.sampled_from([1, 2]), st.booleans())
def test_packed_frames_parse_back_as_the_same_message(msg, version, signed):
    if version == 1 and msg.get_msgId() > 255:
        return  # MAVLink 1 has 8-bit message ids: such messages only exist in v2
    data = pack(msg, version=version, sign_key=b"k" * 32 if signed else None)
    out = parse_all(data)
    assert [m.get_type() for m in out] == [msg.get_type()]
    assert out[0].get_msgId() == msg.get_msgId()


def test_frame_with_cut_payload_is_accepted_by_mavlink2_and_zero_padded():
    msg = mav2.MAVLink_attitude_message(1234, 0.5, 0.25, 1.0, 0.0, 0.0, 0.0)
    out = parse_all(frame_with_length(msg, 8))  # time_boot_ms and roll only
    assert len(out) == 1 and out[0].get_type() == "ATTITUDE"
    assert out[0].roll == 0.5 and out[0].pitch == 0.0


def test_sample_check_flags_impossible_values():
    ok = AttitudeSample(1.0, 1.0, 0.1, 0.2, 0.3, (0.0, 0.0, 0.0), "ATTITUDE")
    assert sample_problems(ok) == []
    assert sample_problems(dataclasses.replace(ok, yaw_rad=2 * math.pi))
    assert sample_problems(dataclasses.replace(ok, rates_rad_s=(1e38, 0.0, 0.0)))
    assert sample_problems(dataclasses.replace(ok, roll_rad=math.nan))
    assert sample_problems(dataclasses.replace(ok, time_s=math.nan))  # ATTITUDE is timed
