"""Coverage-guided fuzzing (atheris / libFuzzer) of the input paths: the MAVLink
parser + decoder, the .tlog reader, the time base and the whole core.

    python benchmarks/fuzz_atheris.py [--seconds 60] [--corpus DIR] [--crashes DIR]

Each input is split by its first byte into one of four targets:

0. raw bytes as a MAVLink stream (pymavlink robust parsing) → decoder → chain
1. structured messages: the decoder's own message types with fields drawn from the
   input (extremes, NaN, inf), packed as MAVLink 1 / 2 / signed, parsed back → chain
2. the bytes as a ``.tlog`` file through ``mavlink_bridge.logs`` → decoder → chain
3. samples built straight from the input (any floats) → time base → chain

Oracle: no exception escapes; every decoded sample passes the test suite's sanity
check (companion.testing.mavlink_frames); every output value is finite or None; epoch
times strictly increase. A violation is a "crash": recorded (signature, count, the
input saved under ``--crashes``) and fuzzing goes on. The fuzzer runs in a child
process (libFuzzer ends it by exit()); the parent prints JSON: executions, exec/s,
coverage, crashes. Needs ``pip install atheris``; without it the JSON says so.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import json
import math
import os
import re
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STATS = {"executions": 0, "by_target": [0, 0, 0, 0], "crashes": {}}


def _signature(exc: BaseException) -> str:
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if "/companion/" in f.filename or "/mavlink_bridge/" in f.filename
              or "/pymavlink/" in f.filename]
    where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "fuzz target"
    return f"{type(exc).__name__} at {where}: {str(exc)[:120]}"


def child(args) -> None:
    import atheris

    # Only our code and pymavlink's parser are instrumented (numpy/scipy would take
    # minutes and are not what is being fuzzed).
    with atheris.instrument_imports(include=["companion", "mavlink_bridge", "pymavlink"]):
        importlib.import_module("pymavlink.dialects.v20.ardupilotmega")
        from companion.chain import SampleChain
        from companion import samples as S
        from mavlink_bridge.decode import Decoder
        from mavlink_bridge.logs import open_log
    from pymavlink.dialects.v20 import ardupilotmega as mav2
    from companion.testing.mavlink_frames import (CLASS_BY_NAME, DECODED_TYPES, INT_RANGE, pack,
                                                  sample_problems)

    import logging
    logging.disable(logging.CRITICAL)
    tmp = Path(tempfile.mkdtemp(prefix="fuzz_tlog_", dir="/dev/shm" if os.path.isdir("/dev/shm") else None))
    tlog_path = tmp / "input.tlog"
    crashes_dir = Path(args.crashes)
    crashes_dir.mkdir(parents=True, exist_ok=True)
    stats_path = Path(args.stats)
    last_write = [0.0]

    def write_stats(force=False):
        now = time.monotonic()
        if force or now - last_write[0] > 1.0:
            last_write[0] = now
            stats_path.write_text(json.dumps(STATS))

    def run_chain(samples_iter):
        chain = SampleChain()
        last = -math.inf
        for sample in samples_iter:
            problems = sample_problems(sample) if not isinstance(sample, _Raw) else []
            if problems:
                raise AssertionError(f"insane sample: {problems[0]}")
            for snap in chain.push(sample.sample if isinstance(sample, _Raw) else sample):
                check_snapshot(snap, last)
                last = snap.time_s
        for snap in chain.flush():
            check_snapshot(snap, last)
            last = snap.time_s

    def check_snapshot(snap, last):
        if not (math.isfinite(snap.time_s) and snap.time_s > last):
            raise AssertionError(f"epoch time {snap.time_s} after {last}")
        for name, value in snap.values.items():
            if value is not None and not math.isfinite(value):
                raise AssertionError(f"non-finite output {name}={value}")

    def decoded(messages, fdp):
        decoder = Decoder()
        log_t = 1.7e9
        for msg in messages:
            log_t += fdp.ConsumeIntInRange(0, 100) * 1e-3 if fdp.remaining_bytes() else 0.02
            yield from decoder.decode(msg, log_t)

    def target_raw(fdp):
        data = fdp.ConsumeBytes(fdp.remaining_bytes())
        link = mav2.MAVLink(None)
        link.robust_parsing = True
        msgs = link.parse_buffer(data) or []
        run_chain(decoded(msgs, atheris.FuzzedDataProvider(data[::-1])))

    def target_structured(fdp):
        frames = []
        for _ in range(fdp.ConsumeIntInRange(1, 30)):
            if fdp.remaining_bytes() < 4:
                break
            cls = CLASS_BY_NAME[DECODED_TYPES[fdp.ConsumeIntInRange(0, len(DECODED_TYPES) - 1)]]
            length = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
            values = []
            for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
                n = length[name] or 1
                if ftype == "float":  # a float32 on the wire: beyond its range is ±inf
                    vals = [_f32(fdp.ConsumeFloat()) for _ in range(n)]
                elif ftype == "double":
                    vals = [fdp.ConsumeFloat() for _ in range(n)]
                elif ftype == "char":
                    vals = [fdp.ConsumeBytes(n)]
                else:
                    lo, hi = INT_RANGE[ftype]
                    vals = [fdp.ConsumeIntInRange(lo, hi) for _ in range(n)]
                values.append(vals if length[name] else vals[0])
            msg = cls(*values)
            kind = fdp.ConsumeIntInRange(0, 2)
            if kind == 1 and msg.get_msgId() > 255:
                kind = 0
            frames.append(pack(msg, version=1 if kind == 1 else 2,
                               sign_key=bytes(32) if kind == 2 else None))
        link = mav2.MAVLink(None)
        link.robust_parsing = True
        msgs = link.parse_buffer(b"".join(frames)) or []
        run_chain(decoded(msgs, fdp))

    def target_tlog(fdp):
        tlog_path.write_bytes(fdp.ConsumeBytes(fdp.remaining_bytes()))
        source = open_log(tlog_path)
        decoder = Decoder()
        run_chain(s for msg, t in source for s in decoder.decode(msg, t))
        source.close()

    def target_samples(fdp):
        kinds = [S.ImuSample, S.GpsSample, S.AirDataSample, S.AttitudeSample, S.MagSample, S.WindSample]
        out = []
        while fdp.remaining_bytes() > 8 and len(out) < 200:
            kind = kinds[fdp.ConsumeIntInRange(0, len(kinds) - 1)]
            t, lt = fdp.ConsumeFloat(), fdp.ConsumeFloat()
            f = [fdp.ConsumeRegularFloat() for _ in range(6)]
            if kind is S.ImuSample:
                s = kind(t, lt, tuple(f[:3]), tuple(f[3:]), fdp.ConsumeIntInRange(0, 3), "RAW_IMU")
            elif kind is S.GpsSample:
                s = kind(t, lt, fdp.ConsumeIntInRange(0, 6), lat_rad=f[0], lon_rad=f[1], alt_msl_m=f[2],
                         ground_speed_m_s=f[3], course_rad=f[4], source="GPS_RAW_INT")
            elif kind is S.AirDataSample:
                s = kind(t, lt, ias_m_s=f[0], static_pressure_pa=f[1], baro_alt_m=f[2], source="VFR_HUD")
            elif kind is S.AttitudeSample:
                s = kind(t, lt, f[0], f[1], f[2], tuple(f[3:]), "ATTITUDE")
            elif kind is S.MagSample:
                s = kind(t, lt, tuple(f[:3]), 0, "RAW_IMU")
            else:
                s = kind(t, lt, tuple(f[:3]), "WIND")
            out.append(_Raw(s))
        run_chain(out)

    targets = (target_raw, target_structured, target_tlog, target_samples)

    def test_one_input(data: bytes):
        if not data:
            return
        STATS["executions"] += 1
        which = data[0] % 4
        STATS["by_target"][which] += 1
        try:
            targets[which](atheris.FuzzedDataProvider(data[1:]))
        except Exception as exc:  # noqa: BLE001 - every escape is a finding
            sig = _signature(exc)
            entry = STATS["crashes"].setdefault(sig, {"count": 0, "input": None})
            entry["count"] += 1
            if entry["input"] is None:
                name = hashlib.sha1(data).hexdigest()[:16]
                (crashes_dir / name).write_bytes(data)
                entry["input"] = str(crashes_dir / name)
                entry["traceback"] = traceback.format_exc(limit=-4)
            write_stats(force=True)
        write_stats()

    write_stats(force=True)
    atheris.Setup([sys.argv[0], f"-max_total_time={args.seconds}", "-rss_limit_mb=3072",
                   "-max_len=4096", "-print_final_stats=1", str(args.corpus)], test_one_input)
    atheris.Fuzz()


def _f32(value: float) -> float:
    if math.isfinite(value) and abs(value) > 3.4028234663852886e38:
        return math.copysign(math.inf, value)
    return value


class _Raw:
    """A sample built straight from fuzz bytes: not subject to the decoder's sanity."""

    __slots__ = ("sample",)

    def __init__(self, sample):
        self.sample = sample


def seed_corpus(corpus: Path) -> None:
    """A few valid inputs per target, so the fuzzer starts from real frames."""
    from tlog import level_flight

    corpus.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tlog = level_flight(Path(tmp) / "seed.tlog", seconds=1.0).read_bytes()
    frames = b"".join(tlog[i + 8:i + 8 + 12 + tlog[i + 9]] for i in _record_starts(tlog))
    (corpus / "seed_raw").write_bytes(b"\x00" + frames[:4000])
    (corpus / "seed_tlog").write_bytes(b"\x02" + tlog[:4000])
    (corpus / "seed_struct").write_bytes(b"\x01" + bytes(range(256)) * 4)
    (corpus / "seed_samples").write_bytes(b"\x03" + struct.pack("<64d", *([1.0] * 64)))


def _record_starts(tlog: bytes):
    i = 0
    while i + 10 < len(tlog):
        yield i
        i += 8 + 12 + tlog[i + 9]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=int, default=60, help="fuzzing time budget")
    p.add_argument("--corpus", type=Path, default=None, help="corpus folder (default: a temp one)")
    p.add_argument("--crashes", type=Path, default=Path(tempfile.gettempdir()) / "companion_fuzz_crashes")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--stats", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child(args)
        return 0
    if importlib.util.find_spec("atheris") is None:
        print(json.dumps({"benchmark": "fuzz_atheris", "error": "atheris is not installed "
                          "(pip install atheris)", "executions": 0}))
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        corpus = args.corpus or Path(tmp) / "corpus"
        seed_corpus(corpus)
        stats = Path(tmp) / "stats.json"
        start = time.perf_counter()
        cmd = [sys.executable, __file__, "--child", "--seconds", str(args.seconds),
               "--corpus", str(corpus), "--crashes", str(args.crashes), "--stats", str(stats)]
        err_path = Path(tmp) / "fuzzer.err"
        with open(err_path, "w") as err:
            child_proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
            try:
                returncode = child_proc.wait(timeout=args.seconds + 240)
            except subprocess.TimeoutExpired:  # a hung input: report what was done
                child_proc.kill()
                returncode = "killed (over budget: a hang?)"
        proc = argparse.Namespace(returncode=returncode, stderr=err_path.read_text(errors="replace"))
        wall = time.perf_counter() - start
        data = json.loads(stats.read_text()) if stats.exists() else {"executions": 0, "crashes": {}}
        corpus_size = len(list(corpus.iterdir()))
    cov = re.findall(r"cov: (\d+) ft: (\d+)", proc.stderr)
    result = {
        "benchmark": "fuzz_atheris",
        "seconds": args.seconds,
        "wall_s": round(wall, 1),
        "executions": data["executions"],
        "executions_per_s": round(data["executions"] / wall, 1) if wall else None,
        "executions_by_target": dict(zip(["mavlink_bytes", "structured_messages", "tlog_file",
                                          "samples"], data.get("by_target", []))),
        "coverage_edges": int(cov[-1][0]) if cov else None,
        "coverage_features": int(cov[-1][1]) if cov else None,
        "corpus_inputs": corpus_size,
        "crashes_found": len(data["crashes"]),
        "crash_executions": sum(c["count"] for c in data["crashes"].values()),
        "crashes": data["crashes"],
        "fuzzer_exit_code": proc.returncode,
    }
    if proc.returncode not in (0, None) and not data["crashes"]:
        result["fuzzer_stderr_tail"] = proc.stderr[-2000:]
    print(json.dumps(result, indent=2))
    return 0 if not data["crashes"] else 3


if __name__ == "__main__":
    sys.exit(main())
