"""Re-run skipping: ``OUT/<log>/batch_manifest.json`` says what produced a folder.

A log is skipped when its manifest records the same input (SHA-256 of the log's
bytes and of its ``.truth.csv`` sidecar), the same settings (the loaded config, the
``--inject`` specs, ``--report``), the same version (``companion.__version__`` and a
fingerprint of the package's source files, so a changed checkout re-runs too) and
every output file it lists still has the recorded SHA-256. Logs that ``failed`` get
no manifest, so a re-run tries them again.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Dict, Optional, Sequence

MANIFEST_NAME = "batch_manifest.json"
#: worker statuses whose outputs are complete (the index derives "no data" and
#: "degraded" from the files, so those are "ok" here)
COMPLETE = ("ok",)
SCHEMA = 1


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 over the source files of ``companion`` and ``mavlink_bridge``."""
    import companion
    import mavlink_bridge

    h = hashlib.sha256()
    for package in (companion, mavlink_bridge):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".toml", ".xml", ".json") and "__pycache__" not in path.parts:
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def version_info() -> dict:
    from .. import __version__

    return {"version": __version__, "code": code_fingerprint()}


def sidecars(log_path: Path) -> Dict[str, Path]:
    """Files beside a log that change its outputs (the simulator's truth)."""
    from ..truth_scoring import truth_path_for

    truth = truth_path_for(Path(log_path))
    return {"truth": truth} if truth is not None else {}


def settings_hash(config_path: Optional[str], injections: Sequence[str], report: bool) -> str:
    """SHA-256 of what the replay is told: the loaded config (defaults filled in, so
    an edited default re-runs), the injection specs and whether a report is made."""
    from ..config import config_to_dict, load_config

    data = {"config": config_to_dict(load_config(config_path)), "injections": list(injections),
            "report": bool(report)}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def input_hashes(log_path: Path) -> dict:
    out = {"log": sha256_file(log_path)}
    out.update({k: sha256_file(p) for k, p in sidecars(log_path).items()})
    return out


def expected(log_path: Path, settings: str) -> Optional[dict]:
    """What an up-to-date manifest must say (None: the log cannot be read here)."""
    try:
        inputs = input_hashes(Path(log_path))
    except OSError:
        return None
    return {"schema": SCHEMA, "inputs": inputs, "settings": settings, **version_info()}


def _output_files(out_dir: Path) -> Dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted(out_dir.iterdir())
            if p.is_file() and p.name != MANIFEST_NAME and not p.name.endswith(".tmp")}


def is_up_to_date(out_dir: Path, want: Optional[dict]) -> Optional[dict]:
    """The stored manifest if ``out_dir`` is complete and matches ``want``, else None."""
    path = Path(out_dir) / MANIFEST_NAME
    if want is None or not path.is_file():
        return None
    try:
        have = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(have, dict) or any(have.get(k) != v for k, v in want.items()):
        return None
    if have.get("status") not in COMPLETE or not isinstance(have.get("files"), dict):
        return None
    try:
        files = _output_files(Path(out_dir))
    except OSError:
        return None
    return have if files == have["files"] else None


def write(out_dir: Path, want: Optional[dict], result: dict) -> None:
    """Record a finished log (the worker's result); remove a stale manifest
    when the log did not finish, so the next run replays it."""
    path = Path(out_dir) / MANIFEST_NAME
    if want is None or result.get("status") not in COMPLETE or not Path(out_dir).is_dir():
        path.unlink(missing_ok=True)
        return
    data = dict(want, status=result["status"], error=result.get("error", ""),
                files=_output_files(Path(out_dir)))
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
