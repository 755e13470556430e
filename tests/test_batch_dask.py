"""``companion replay DIR --scheduler``: the batch on a real Dask cluster (a
``distributed.LocalCluster`` with two worker processes on loopback). Workers get the
logs' bytes and return the output files, so no folder is shared: the outputs must be
byte-identical to a local ``--jobs 1`` run, a corrupt log is marked in the index,
a worker killed mid-batch does not stop the batch, and a re-run skips what is done."""

from __future__ import annotations

import json
import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest
from distributed import Client, LocalCluster

from companion.batch import run_batch
from companion.sim import simulate

#: the two fields of summary.json (and the report's run table) that are wall-clock
#: measurements of the run itself; every other byte must match
TIMINGS = ("wall_time_s", "realtime_factor")


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    for seed in (1, 2):
        simulate("pattern", duration_s=30, seed=seed, out_path=folder / f"flight{seed}.tlog")
    (folder / "corrupt.tlog").write_bytes(os.urandom(40_000))
    return folder


@pytest.fixture(scope="module")
def local_run(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    run_batch([logs], out, report=True, jobs=1)
    return out


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c


def _comparable(path: Path) -> bytes:
    data = path.read_bytes()
    if path.name == "summary.json":
        summary = json.loads(data)
        for key in TIMINGS:
            summary.pop(key, None)
        return json.dumps(summary, sort_keys=True).encode()
    if path.name == "batch_manifest.json":  # records the hashes of the two files above
        manifest = json.loads(data)
        for name in ("summary.json", "report.html"):
            manifest["files"].pop(name, None)
        return json.dumps(manifest, sort_keys=True).encode()
    if path.name == "report.html":
        text = data.decode()
        for key in TIMINGS:
            text = re.sub(rf"<td>{key}</td><td[^>]*>[^<]*</td>", f"<td>{key}</td>", text)
        return text.encode()
    return data


def assert_same_outputs(a: Path, b: Path) -> None:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    for rel in files_a:
        assert _comparable(a / rel) == _comparable(b / rel), f"{rel} differs"


def test_cluster_batch_equals_local_run_and_marks_the_corrupt_log(logs, local_run, cluster, tmp_path):
    out = tmp_path / "dask"
    run_batch([logs], out, report=True, scheduler=cluster.scheduler_address)
    rows = {Path(r["log"]).name: r for r in json.loads((out / "index.json").read_text())}
    assert rows["corrupt.tlog"]["status"] == "no data"
    assert rows["flight1.tlog"]["status"] == "ok" and rows["flight2.tlog"]["status"] == "ok"
    summary = json.loads((out / "flight1" / "summary.json").read_text())
    assert summary["input"] == str(logs / "flight1.tlog")  # the client's path, not the worker's
    assert summary["truth"] == str(logs / "flight1.truth.csv")
    assert "estimators_vs_truth" in summary  # the truth sidecar travelled with the log
    assert (out / "flight1" / "report.html").exists() and (out / "fleet.json").exists()
    assert_same_outputs(local_run, out)

    # a re-run skips every log (same input, settings, version): nothing is rewritten
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*.csv")}
    run_batch([logs], out, report=True, scheduler=cluster.scheduler_address)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.csv")} == stamps
    assert_same_outputs(local_run, out)


def test_a_worker_killed_mid_batch_does_not_stop_it(logs, local_run, cluster, tmp_path):
    out = tmp_path / "killed"
    done = threading.Event()
    worker = threading.Thread(target=lambda: (run_batch([logs], out, report=True,
                                                        scheduler=cluster.scheduler_address), done.set()))
    killed = None
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        worker.start()
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and not done.is_set():
            busy = [addr for addr, tasks in client.processing().items() if tasks]
            if busy:
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)  # like the OOM killer: the process is gone
                killed = busy[0]
            time.sleep(0.2)
        worker.join(timeout=300)
    assert killed is not None, "no task was ever seen running"
    assert done.is_set(), "the batch did not complete after a worker died"
    rows = {Path(r["log"]).name: r["status"] for r in json.loads((out / "index.json").read_text())}
    # the scheduler re-ran the killed worker's task elsewhere (allowed-failures)
    assert rows == {"corrupt.tlog": "no data", "flight1.tlog": "ok", "flight2.tlog": "ok"}
    assert_same_outputs(local_run, out)


def test_unreachable_scheduler_is_a_clear_error(logs, tmp_path, capsys, monkeypatch):
    from companion.cli import main
    from companion.fleet import dask_batch

    monkeypatch.setattr(dask_batch, "CONNECT_TIMEOUT_S", 2)  # nothing listens on port 9

    code = main(["replay", str(logs), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
