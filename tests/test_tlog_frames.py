"""The fast tlog reader (mavlink_bridge/tlog_frames.py) gives exactly what pymavlink's
own reader gives: the same messages, with the same attributes and receive times, on
the real logs, a simulated flight and fuzzed (corrupt) logs — where it hands over to
pymavlink and takes over again once pymavlink stands at a record boundary."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import given, settings

from mavlink_bridge import dialect
from mavlink_bridge.logs import _receive_time_only, open_log
from pymavlink import mavutil
from real_data import ALFA_2HZ_DIR, ALFA_TLOG, require
from test_fuzz_logs import CLEAN_TLOG, mutated_tlog


def _pymavlink_only(path: Path):
    """What ``LogSource`` read before the fast reader: pymavlink's ``recv_msg`` loop."""
    dialect.use()
    conn = mavutil.mavlogfile(str(path), robust_parsing=True)
    conn.post_message = _receive_time_only(conn)
    out, errors = [], 0
    while True:
        try:
            msg = conn.recv_msg()
        except Exception:  # noqa: BLE001 - as LogSource: counted, read on
            errors += 1
            continue
        if msg is None:
            break
        out.append(msg)
    conn.close()
    return out, errors


def _state(msg) -> tuple:
    """Everything a message holds (repr: a NaN field equals itself; sorted: the
    attribute order is not a difference)."""
    attrs = dict(vars(msg))
    header = vars(attrs.pop("_header"))
    return type(msg), repr(sorted(attrs.items())), header


def _same_as_pymavlink(path: Path):
    expected, errors = _pymavlink_only(path)
    source = open_log(path)
    got = list(source)
    source.close()
    assert source.read_errors == errors
    assert len(got) == len(expected) == source.messages_read
    for (msg, log_time), ref in zip(got, expected):
        assert _state(msg) == _state(ref), msg.get_type()
        stamp = ref._timestamp
        assert log_time == stamp or (log_time != log_time and not stamp == stamp)
    return source


def test_real_10hz_log_reads_as_pymavlink_reads_it():
    source = _same_as_pymavlink(require(ALFA_TLOG))
    reader = source._reader
    # mostly the fast path; pymavlink reads the MAVLink 1 frames shorter than its
    # read-ahead after a MAVLink 2 one, and the garbled records that follow them
    assert reader.fast_messages > 0.99 * source.messages_read
    assert reader.handovers == {"frame shorter than the parser's read-ahead": 13}
    assert sum(m.get_type() == "BAD_DATA" for m, _ in open_log(ALFA_TLOG)) == 13


def test_real_2hz_logs_read_as_pymavlink_reads_them():
    for path in sorted(require(ALFA_2HZ_DIR).glob("*.tlog"))[:3]:
        _same_as_pymavlink(path)


def test_simulated_flight_is_read_by_the_fast_path_alone():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "clean.tlog"
        path.write_bytes(CLEAN_TLOG)
        source = _same_as_pymavlink(path)
    assert source._reader.fast_messages == source.messages_read > 0
    assert source._reader.handovers == {}


@settings(max_examples=60, deadline=None)
@given(mutated_tlog())
def test_corrupt_tlog_reads_as_pymavlink_reads_it(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzzed.tlog"
        path.write_bytes(data)
        _same_as_pymavlink(path)


def test_only_the_asked_types_are_built_the_rest_keep_type_and_time():
    """``open_log(path, only=...)`` (the replay's: the decoder's types): the same records
    in the same order with the same receive times; the asked types as pymavlink reads
    them, every other clean record a SkippedMessage naming its type; and the replay's
    decoder gives the same samples and counters from either."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.tlog_frames import SkippedMessage

    path = require(ALFA_TLOG)
    full, part = open_log(path), open_log(path, only=Decoder().message_types)
    got_full, got_part = list(full), list(part)
    full.close()
    part.close()
    assert len(got_full) == len(got_part) == part.messages_read
    wanted = Decoder().message_types
    skipped = 0
    for (a, ta), (b, tb) in zip(got_full, got_part):
        assert a.get_type() == b.get_type()
        assert ta == tb or (ta != ta and tb != tb)
        if isinstance(b, SkippedMessage):
            skipped += 1
            assert b.get_type() not in wanted
        else:
            assert _state(a) == _state(b)
    assert skipped > 0.5 * len(got_part)  # the real log: mostly types the decoder ignores
    decoders = Decoder(), Decoder()
    samples = [[s for m, t in got for s in d.decode(m, t)] for d, got in zip(decoders, (got_full, got_part))]
    assert samples[0] == samples[1] and len(samples[0]) > 9000
    assert decoders[0].stats.to_dict() == decoders[1].stats.to_dict()
