"""Property tests of the MAVLink decoder: valid frames with extreme, NaN and
infinite fields, MAVLink 1/2, signed/unsigned, cut payloads. The decoder never
raises, every message is accounted for (used, skipped, ignored, rejected, bad),
and every sample it emits is finite and physically possible."""

import math

from hypothesis import given, strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2

from mavlink_bridge.decode import Decoder
from test_fuzz_frames import (
    FUZZ, frame_with_length, mavlink_messages, pack, parse_all, sample_problems,
)


def accounted(stats) -> int:
    return (stats.bad_frames + sum(stats.ignored.values()) + sum(stats.rejected.values())
            + sum(stats.skipped.values()) + stats.used + stats.duplicate_frames)


@st.composite
def wire_bytes(draw):
    """One message as bytes: MAVLink 1 or 2, maybe signed, maybe with a cut or
    padded payload that still carries a valid CRC."""
    msg = draw(mavlink_messages())
    kind = draw(st.sampled_from(["v2", "v1", "signed", "length"]))
    if kind == "v1" and msg.get_msgId() <= 255:
        return pack(msg, version=1)
    if kind == "signed":
        return pack(msg, sign_key=bytes(range(32)))
    if kind == "length":
        return frame_with_length(msg, draw(st.integers(1, 255)))
    return pack(msg, system_id=draw(st.integers(0, 255)), component_id=draw(st.integers(0, 255)))


@FUZZ
@given(st.lists(wire_bytes(), min_size=1, max_size=25), st.floats(allow_nan=True, allow_infinity=True))
def test_decoder_never_raises_and_every_sample_is_sane(frames, log_time):
    decoder = Decoder()
    messages = parse_all(b"".join(frames))
    for msg in messages:
        for sample in decoder.decode(msg, log_time):
            assert sample_problems(sample) == [], msg.to_dict()
    assert decoder.stats.messages == len(messages) == accounted(decoder.stats)


@FUZZ
@given(mavlink_messages())
def test_decoded_message_objects_built_directly_never_raise(msg):
    """Without the wire round trip: float64 extremes and Python ints as built."""
    decoder = Decoder()
    for sample in decoder.decode(msg, 1.0):
        assert sample_problems(sample) == [], msg.to_dict()
    assert accounted(decoder.stats) == 1


# -- regressions found by the properties above ------------------------------------

def _one(msg):
    decoder = Decoder()
    return decoder, decoder.decode(parse_all(pack(msg))[0], 10.0)


def test_tiny_negative_yaw_wraps_into_the_half_open_range():
    # (-1e-30) % 2π == 2π in floating point: yaw must still be < 2π.
    _, out = _one(mav2.MAVLink_attitude_message(1000, 0.1, 0.1, -1e-30, 0.0, 0.0, 0.0))
    assert len(out) == 1 and 0.0 <= out[0].yaw_rad < 2 * math.pi


def test_absurd_attitude_rates_are_rejected_not_passed_on():
    decoder, out = _one(mav2.MAVLink_attitude_message(1000, 0.1, 0.1, 1.0, 3e38, 0.0, 0.0))
    assert out == [] and sum(decoder.stats.rejected.values()) == 1
    decoder, out = _one(mav2.MAVLink_attitude_quaternion_message(1000, 1, 0, 0, 0, 0, -1e30, 0))
    assert out == [] and sum(decoder.stats.rejected.values()) == 1


def test_ahrs2_roll_out_of_range_is_rejected():
    decoder, out = _one(mav2.MAVLink_ahrs2_message(1e30, 0.0, 1.0, 0.0, 0, 0))
    assert out == [] and sum(decoder.stats.rejected.values()) == 1


def test_wind_components_out_of_range_are_rejected():
    decoder, out = _one(mav2.MAVLink_wind_message(90.0, 10.0, 1e30))
    assert out == [] and sum(decoder.stats.rejected.values()) == 1
    decoder, out = _one(mav2.MAVLink_wind_cov_message(1000, 1e30, 0.0, 0.0, 0, 0, 0, 0, 0))
    assert out == [] and sum(decoder.stats.rejected.values()) == 1


def test_messages_with_nothing_to_say_are_counted_as_skipped():
    # GLOBAL_POSITION_INT before a position exists; a ground station's HEARTBEAT.
    decoder, out = _one(mav2.MAVLink_global_position_int_message(1000, 0, 0, 0, 0, 0, 0, 0, 0))
    assert out == [] and decoder.stats.skipped["GLOBAL_POSITION_INT"] == 1
    decoder, out = _one(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert out == [] and decoder.stats.skipped["HEARTBEAT"] == 1
    assert decoder.stats.to_dict()["skipped"] == {"HEARTBEAT": 1}
