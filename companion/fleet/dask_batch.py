"""The batch on a Dask distributed cluster: each log one task, no shared filesystem.

The client reads each log (and its ``.truth.csv``, and the ``--config`` file) and
sends the bytes with the task; the worker replays them in a private temporary folder
with the very worker function of a local batch (``batch._replay_one``) and returns
every output file's bytes, which the client writes to ``OUT/<log>/``. So workers need
only ``companion-ar`` installed (the same version as the client, or the outputs may
differ: a mismatch is logged) and no access to the client's files.

Where the outputs name the log (``summary.json`` ``input``/``truth``, the report's run
table, error messages) the worker's temporary path is replaced by the client's path,
so the files are byte-identical to a local run's.

Failures: an exception in a replay is a ``failed`` row (as locally); a worker that
dies is the scheduler's to handle — it re-runs the task elsewhere up to
``distributed.scheduler.allowed-failures`` times (Dask's default 3), then the task
errs with ``KilledWorker`` and the log is marked ``failed``. A lost scheduler fails
the logs still running; the batch always completes. At most two tasks per worker
thread are in flight, so the client holds only that many logs in memory.
"""

from __future__ import annotations

import html
import json
import logging
import tempfile
import uuid
from pathlib import Path
from typing import Dict, List, Optional, Sequence

log = logging.getLogger(__name__)

#: in-flight tasks per worker thread (keeps every worker busy, bounds client memory)
TASKS_PER_THREAD = 2
CONNECT_TIMEOUT_S = 20


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached (or ``distributed`` is not installed)."""


def _job(args: tuple) -> dict:
    """A task's payload: the log's and its sidecars' bytes plus the settings."""
    from .manifest import sidecars

    log_path, _out_dir, injections, config_path, report = args
    path = Path(log_path)
    return {"log": log_path, "name": path.name or "log", "data": path.read_bytes(),
            "sidecars": {k: (str(p), p.read_bytes()) for k, p in sidecars(path).items()},
            "injections": list(injections), "report": bool(report),
            "config": Path(config_path).read_text() if config_path else None}


def _relabel(text: str, renames: Dict[str, str], escape: bool = False) -> str:
    for old, new in renames.items():
        text = text.replace(html.escape(old, quote=True), html.escape(new, quote=True)) if escape \
            else text.replace(old, new)
    return text


def _relabel_outputs(out: Path, renames: Dict[str, str]) -> None:
    """The worker's temporary paths -> the client's, where the outputs record them."""
    from ..outputs import write_json_atomic

    summary = out / "summary.json"
    if summary.is_file():
        data = json.loads(summary.read_text())
        for key in ("input", "truth"):
            if isinstance(data.get(key), str):
                data[key] = renames.get(data[key], data[key])
        write_json_atomic(summary, data)
    report = out / "report.html"
    if report.is_file():
        report.write_text(_relabel(report.read_text(encoding="utf-8"), renames, escape=True),
                          encoding="utf-8")


def replay_remote(job: dict) -> dict:
    """Dask task: replay one log from its bytes; returns the result and the files."""
    from ..batch import _replay_one
    from .manifest import version_info

    with tempfile.TemporaryDirectory(prefix="companion-dask-") as tmp:
        root = Path(tmp)
        (root / "in").mkdir()
        local = root / "in" / job["name"]
        local.write_bytes(job["data"])
        renames = {str(local): job["log"]}
        for kind, (client_path, data) in job["sidecars"].items():
            if kind == "truth":
                side = local.with_suffix(".truth.csv")  # where truth_path_for looks
                side.write_bytes(data)
                renames[str(side)] = client_path
        config = None
        if job["config"] is not None:
            config = root / "config.toml"
            config.write_text(job["config"])
        out = root / "out"
        result = _replay_one(str(local), str(out), job["injections"],
                             str(config) if config else None, job["report"])
        for key in ("error", "traceback"):
            if isinstance(result.get(key), str):
                result[key] = _relabel(result[key], renames)
        files = {}
        if out.is_dir():
            _relabel_outputs(out, renames)
            files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    result["log"] = job["log"]
    return {"result": result, "files": files, "version": version_info()}


def _store(files: Dict[str, bytes], out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    for rel, data in files.items():
        target = out_dir / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


def _failed(args: tuple, error: str) -> dict:
    return {"log": args[0], "out_dir": args[1], "status": "failed", "error": error}


def connect(scheduler: str):
    """A ``distributed.Client`` for ``scheduler`` (tcp://host:port, or a Client)."""
    try:
        from distributed import Client
    except ImportError as exc:
        from ..extras import missing_extra

        raise SchedulerError(f"--scheduler {missing_extra(exc) or exc}") from exc
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc


def run_on_dask(scheduler: str, args: List[tuple], results: List[Optional[dict]],
                indices: Sequence[int]) -> None:
    """Replay ``args[i]`` for ``i`` in ``indices`` on the cluster into ``results[i]``."""
    from distributed import KilledWorker, as_completed

    from .manifest import version_info

    client = connect(scheduler)
    mine = version_info()
    warned = False
    try:
        threads = max(1, sum(client.nthreads().values()))
        todo = iter(indices)
        futures = {}
        stream = as_completed(loop=client.loop)  # topped up as tasks finish
        batch_id = uuid.uuid4().hex[:8]

        def submit_next() -> None:
            i = next(todo, None)
            if i is None:
                return
            try:
                job = _job(args[i])
            except OSError as exc:  # unreadable here: the same failure a local run reports
                results[i] = _failed(args[i], f"{type(exc).__name__}: {exc}")
                return submit_next()
            future = client.submit(replay_remote, job, key=f"companion-replay-{batch_id}-{i}", pure=False)
            futures[future] = i
            stream.add(future)

        for _ in range(TASKS_PER_THREAD * threads):
            submit_next()
        log.info("batch: %d logs on %s (%d worker threads)", len(indices), scheduler, threads)
        for future in stream:
            i = futures.pop(future)
            try:
                payload = future.result()
            except KilledWorker as exc:
                results[i] = _failed(args[i], f"worker process died (killed or crashed) while replaying "
                                              f"this log, {exc.__class__.__name__}")
            except Exception as exc:  # noqa: BLE001 - scheduler lost, cancelled, unpicklable …
                results[i] = _failed(args[i], f"{type(exc).__name__}: {exc}")
            else:
                out_dir = Path(args[i][1])
                _store(payload["files"], out_dir)
                results[i] = dict(payload["result"], out_dir=args[i][1],
                                  worker_version=payload["version"])
                if payload["version"] != mine and not warned:
                    warned = True
                    log.warning("batch: workers run companion %s (code %s…), this client %s (%s…): "
                                "outputs may differ from a local run", payload["version"]["version"],
                                payload["version"]["code"][:8], mine["version"], mine["code"][:8])
            future.release()
            submit_next()
    finally:
        client.close()


__all__ = ["run_on_dask", "replay_remote", "connect", "SchedulerError"]
