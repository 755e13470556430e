"""Byte-stream fuzzing of recorded logs: a short clean .tlog (or DataFlash .bin) is
mutated — random bytes, flipped bytes, truncated and spliced frames, frames with a
wrong length but a valid CRC, MAVLink 1 and signed frames mixed in, garbage
receive stamps, duplicated and swapped records, frames with extreme field values —
and read back.

Two levels, so the CI budget stays small: the log reader + decoder (cheap, more
examples) and the whole ``replay_log`` (every output file checked, fewer examples).
Properties: nothing raises, the reader terminates, every message is accounted
for, every sample is sane, every number written is finite, time only moves forward.
"""

from __future__ import annotations

import csv
import json
import math
import struct
import tempfile
from pathlib import Path

from hypothesis import given, settings, strategies as st

from companion.replay import replay_log
from dataflash import DataFlashWriter
from mavlink_bridge.decode import Decoder
from mavlink_bridge.logs import open_log
from test_fuzz_decode import accounted
from test_fuzz_frames import frame_with_length, mavlink_messages, pack, parse_all, sample_problems
from tlog import level_flight

CHEAP = settings(max_examples=80, deadline=None)
COSTLY = settings(max_examples=25, deadline=None)


def _split_records(data: bytes):
    """(stamp, frame) records of a clean MAVLink 2 tlog."""
    records, i = [], 0
    while i < len(data):
        stamp = data[i:i + 8]
        length = data[i + 9]
        signed = data[i + 10] & 0x01
        end = i + 8 + 10 + length + 2 + (13 if signed else 0)
        records.append((stamp, data[i + 8:end]))
        i = end
    return records


with tempfile.TemporaryDirectory() as _tmp:
    _clean = level_flight(Path(_tmp) / "clean.tlog", seconds=1.5)
    CLEAN_TLOG = _clean.read_bytes()
RECORDS = _split_records(CLEAN_TLOG)
MESSAGES = parse_all(b"".join(frame for _, frame in RECORDS))
assert len(MESSAGES) == len(RECORDS)


@st.composite
def mutated_tlog(draw) -> bytes:
    records = [bytearray(stamp) + frame for stamp, frame in RECORDS]
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(records) - 1))
        stamp, msg = bytes(records[i][:8]), MESSAGES[i % len(MESSAGES)]
        op = draw(st.sampled_from(["flip", "insert", "truncate", "splice", "v1", "signed", "length",
                                   "stamp", "duplicate", "swap", "extreme", "fake_start"]))
        if op == "flip" and records[i]:
            j = draw(st.integers(0, len(records[i]) - 1))
            records[i][j] ^= draw(st.integers(1, 255))
        elif op == "insert":
            records.insert(i, bytearray(draw(st.binary(min_size=1, max_size=64))))
        elif op == "truncate":
            records[i] = records[i][:draw(st.integers(0, len(records[i]) - 1))]
        elif op == "splice":
            other = records[draw(st.integers(0, len(records) - 1))]
            cut = draw(st.integers(0, len(records[i])))
            records[i] = records[i][:cut] + other[draw(st.integers(0, len(other))):]
        elif op == "v1":
            records[i] = bytearray(stamp + pack(msg, version=1))
        elif op == "signed":
            records[i] = bytearray(stamp + pack(msg, sign_key=bytes(32)))
        elif op == "length":
            records[i] = bytearray(stamp + frame_with_length(msg, draw(st.integers(0, 255)),
                                                             version=draw(st.sampled_from([1, 2]))))
        elif op == "stamp":
            records[i][:8] = draw(st.one_of(st.binary(min_size=8, max_size=8),
                                            st.integers(0, 2**64 - 1).map(lambda v: struct.pack(">Q", v))))
        elif op == "duplicate":
            records.insert(i, bytearray(records[i]))
        elif op == "swap" and i + 1 < len(records):
            records[i], records[i + 1] = records[i + 1], records[i]
        elif op == "extreme":
            records[i] = bytearray(stamp + pack(draw(mavlink_messages())))
        elif op == "fake_start":  # a magic byte followed by junk: a frame start that is not one
            records.insert(i, bytearray(bytes([draw(st.sampled_from([0xFD, 0xFE]))])
                                        + draw(st.binary(max_size=20))))
    data = b"".join(bytes(r) for r in records)
    return data[:draw(st.integers(0, len(data)))] if draw(st.booleans()) else data


def _write(data: bytes, suffix: str, folder: str) -> Path:
    path = Path(folder) / f"fuzzed{suffix}"
    path.write_bytes(data)
    return path


def _read_and_decode(path: Path):
    source, decoder = open_log(path), Decoder()
    samples = []
    for msg, log_time in source:
        samples.extend(decoder.decode(msg, log_time))
    source.close()
    return source, decoder, samples


@CHEAP
@given(mutated_tlog())
def test_mutated_tlog_reads_to_the_end_with_every_message_accounted(data):
    with tempfile.TemporaryDirectory() as tmp:
        source, decoder, samples = _read_and_decode(_write(data, ".tlog", tmp))
    assert source.messages_read == decoder.stats.messages == accounted(decoder.stats)
    for sample in samples:
        assert sample_problems(sample) == []


def _finite_cells(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for column, cell in row.items():
            if cell == "" or column.startswith("health_") or column.endswith("_source"):
                continue
            try:
                value = float(cell)
            except ValueError:
                continue  # a text label column
            assert math.isfinite(value), (column, cell)
    return rows


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"{name} written into JSON")
    return json.loads(text, parse_constant=refuse)


def check_replay_outputs(out: Path, summary: dict) -> list:
    """Every output file complete and finite; counters consistent; time ordered."""
    on_disk = _strict_json((out / "summary.json").read_text())
    assert on_disk["rows"] == summary["rows"]
    decode = summary["decode"]
    assert summary["messages_read"] == decode["messages"]
    # (the full per-message accounting is checked at the reader level above: the
    # summary keeps only the number of ignored *types*)
    assert decode["used"] + decode["bad_frames"] + sum(decode["rejected"].values()) \
        + sum(decode["skipped"].values()) <= decode["messages"]
    pipeline = summary["pipeline"]
    assert pipeline["samples_in"] == sum(decode["decoded"].values())
    timebase = pipeline["timebase"]
    dropped = sum(timebase.get(k, 0) for k in ("late", "duplicate", "time_outlier",
                                               "untimed_before_clock"))
    assert dropped <= pipeline["samples_in"]
    assert timebase.get("bad_log_time", 0) <= pipeline["samples_in"]  # once per sample at most
    rows = _finite_cells(out / "estimates.csv")
    assert len(rows) == summary["rows"]
    times = [float(r["time_boot_s"]) for r in rows]
    assert all(b > a for a, b in zip(times, times[1:])), "output time must strictly increase"
    for line in (out / "events.jsonl").read_text().splitlines():
        _strict_json(line)
    return rows


@COSTLY
@given(mutated_tlog())
def test_mutated_tlog_replays_end_to_end_with_finite_ordered_outputs(data):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        summary = replay_log(_write(data, ".tlog", tmp), out)
        check_replay_outputs(out, summary)


# -- DataFlash (.bin) ----------------------------------------------------------------

def _clean_bin() -> bytes:
    w = DataFlashWriter()
    for i in range(30):
        us = 5_000_000 + i * 100_000
        w.write("IMU", TimeUS=us, I=0, GyrX=0.01, GyrY=0.0, GyrZ=0.05, AccX=0.3, AccY=0.0, AccZ=-9.79)
        w.write("ATT", TimeUS=us, DesRoll=0, Roll=12.5, DesPitch=0, Pitch=3.25, DesYaw=0, Yaw=271.5)
        w.write("BARO", TimeUS=us, I=0, Alt=120.0, Press=99_900.0, Temp=20.0, CRt=0.5)
        w.write("ARSP", TimeUS=us, I=0, Airspeed=21.0, DiffPress=270.0, Temp=20.0)
        w.write("MAG", TimeUS=us, I=0, MagX=200, MagY=-40, MagZ=400)
        if i % 2 == 0:
            w.write("GPS", TimeUS=us, I=0, Status=3, GMS=0, GWk=0, NSats=12, HDop=0.8,
                    Lat=40.5914601, Lng=-79.8995372, Alt=350.0, Spd=22.5, GCrs=268.0, VZ=-0.5)
    return bytes(w.buf)


CLEAN_BIN = _clean_bin()
FLOAT_EXTREMES = [struct.pack("<f", v) for v in (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38)]


@st.composite
def mutated_bin(draw) -> bytes:
    data = bytearray(CLEAN_BIN)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "float", "header"]))
        at = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[at] ^= draw(st.integers(1, 255))
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=40))
        elif op == "delete":
            del data[at:at + draw(st.integers(1, 40))]
        elif op == "float":  # NaN / inf / huge float32 over any 4 bytes
            data[at:at + 4] = draw(st.sampled_from(FLOAT_EXTREMES))
        elif op == "header":  # a record header with a random type byte
            data[at:at] = b"\xa3\x95" + bytes([draw(st.integers(0, 255))]) + draw(st.binary(max_size=8))
    data = bytes(data)
    return data[:draw(st.integers(0, len(data)))] if draw(st.booleans()) else data


@CHEAP
@given(mutated_bin())
def test_mutated_dataflash_reads_with_every_message_accounted(data):
    with tempfile.TemporaryDirectory() as tmp:
        source, decoder, samples = _read_and_decode(_write(data, ".bin", tmp))
    assert source.messages_read == decoder.stats.messages == accounted(decoder.stats)
    for sample in samples:
        assert sample_problems(sample) == []


@COSTLY
@given(mutated_bin())
def test_mutated_dataflash_replays_end_to_end(data):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        summary = replay_log(_write(data, ".bin", tmp), out)
        check_replay_outputs(out, summary)


# -- regressions found by the properties above ------------------------------------

def test_tlog_that_pymavlink_mmap_reader_chokes_on_reads_as_garbage(tmp_path):
    # mavlink_connection() opened .tlog files with its mmap reader, which indexes the
    # whole file at open and raised AttributeError on this one (a v1 frame start whose
    # message id is unknown). The streaming reader counts it as bad data instead.
    path = _write(b"\x00\x06\n$\x18\x1eK\xb8\xfe\t\x00\x01\x01\x00\x0f", ".tlog", str(tmp_path))
    source, decoder, samples = _read_and_decode(path)
    assert samples == [] and source.read_errors == 0
    summary = replay_log(path, tmp_path / "out")
    assert summary["rows"] == 0
    check_replay_outputs(tmp_path / "out", summary)


def test_dataflash_with_a_corrupt_format_record_replays_empty_with_the_error_counted(tmp_path):
    data = bytearray(CLEAN_BIN)
    at = data.find(b"QBBIHBfLLffff")  # GPS format string: one unknown format character
    data[at + 5] = ord("\\")
    path = _write(bytes(data), ".bin", str(tmp_path))
    source = open_log(path)
    assert source.read_errors == 1 and "Unsupported format char" in source.open_error
    assert list(source) == []
    summary = replay_log(path, tmp_path / "out")
    assert summary["read_errors"] == 1 and summary["rows"] == 0
    check_replay_outputs(tmp_path / "out", summary)
