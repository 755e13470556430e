"""Probe for issue 15: what a Cython build of the UNCHANGED Python modules buys the replay.

    pip install -e '.[compiled-probe]'   # Cython; needs gcc and the Python headers
    python benchmarks/bench_compiled_build.py [--modules hot|all] [--rounds 3] [--repeat 2] [LOG ...]

Extracts this checkout's committed HEAD (``git archive``, so uncommitted edits are not
measured) twice into a temporary folder, compiles the chosen modules of one copy in place
with Cython (plain ``.py``, ``annotation_typing=False``: the code keeps Python's semantics,
no C types are inferred from the annotations) and byte-compiles the generated dialect in
both copies, as ``make venv`` does. Then, alternating plain and compiled copy for
``--rounds`` rounds, it runs each copy's own ``benchmarks/bench_replay.py`` (which puts its
checkout first on ``sys.path``) on every LOG (default: the real 10 Hz log) and prints JSON:
compile wall/CPU time, the size of the built extensions, the modules that did not compile,
the modules left as ``.py`` on purpose and why, and per log the replay CPU and CPU ratio
against a bare pymavlink read for every round, their medians and compiled/plain.

``--modules hot`` (default, ~2 min to build on one core) compiles the modules that carry
most of the replay's own time in a cProfile of the 50 Hz simulated flight; ``all``
compiles every module of the replay and service path (~10 min of CPU on this machine).
Timings on a shared machine are noisy: read the spread of the rounds, not one figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.real_data import alfa_tlog  # noqa: E402

#: largest own-time shares in a cProfile of sim50 (health validators, frontend inputs, core...)
HOT = ("companion/health/validators.py", "companion/estimators/inputs.py", "companion/core.py",
       "mavlink_bridge/decode.py", "companion/timebase.py", "companion/ekf/delayed.py",
       "companion/ekf/component.py", "companion/health/intake.py", "companion/health/residuals.py",
       "mavlink_bridge/tlog_frames.py", "companion/estimators/frontend.py", "companion/physics.py")
#: left as .py with --modules all, and why (printed with the figures)
KEPT_AS_PY = {
    "__init__.py": "package markers (a compiled __init__ changes nothing on the hot path)",
    "companion/cli.py": "run as `python -m companion.cli`; runpy cannot run an extension module",
    "mavlink_bridge/dialect/": "generated pymavlink dialect (large, not project code)",
    "companion/prefilter/kernels.py": "numba kernels (compiled by numba, not loaded in replay)",
    "companion/sim/": "offline simulator, not on the replay or service path",
    "companion/report/": "offline report", "companion/dashboard/": "separate command",
    "companion/testing/": "test helpers",
    **{f"companion/fleet/{m}.py": "batch tooling (flight_stats, in every summary, is compiled)"
       for m in ("dask_batch", "fleet_html", "manifest", "trends")},
    "companion/demo.py": "offline demo", "companion/truth_scoring.py": "offline scoring",
    "mavlink_bridge/sim_writer.py": "simulator output", "/synthetic.py": "test signal generators",
    "companion/service/fake_autopilot.py": "test peer",
    "companion/service/mavsdk_runtime.py": "optional MAVSDK source (extra not installed here)",
    "mavlink_bridge/mavsdk_source.py": "optional MAVSDK source (extra not installed here)",
}


def _extract(dest: Path) -> None:
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "HEAD"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    subprocess.run([sys.executable, "-m", "compileall", "-q", "mavlink_bridge/dialect"],
                   cwd=dest, check=True)


def _candidates(copy: Path, which: str) -> list[str]:
    if which == "hot":
        return list(HOT)
    found = sorted(str(p.relative_to(copy)) for pkg in ("companion", "mavlink_bridge")
                   for p in (copy / pkg).rglob("*.py"))
    return [m for m in found if not any(m.endswith(k) if k.endswith(".py") else m.startswith(k)
                                        for k in KEPT_AS_PY)]


def _compile(copy: Path, modules: list[str], jobs: int) -> dict:
    """cythonize -i in place; setuptools must not read the project's pyproject.toml."""
    pyproject = copy / "pyproject.toml"
    pyproject.rename(copy / "pyproject.toml.off")
    t0, c0 = time.perf_counter(), os.times()
    proc = subprocess.run([sys.executable, "-m", "Cython.Build.Cythonize", "-i", "-k", "-j", str(jobs),
                           "-3", "-X", "annotation_typing=False", *modules],
                          cwd=copy, capture_output=True, text=True)
    c1 = os.times()
    (copy / "pyproject.toml.off").rename(pyproject)
    built = {m: next(iter((copy / m).parent.glob(Path(m).stem + ".*.so")), None) for m in modules}
    failed = [m for m, so in built.items() if so is None]
    size = sum(so.stat().st_size for so in built.values() if so)
    return {"compiled": len(modules) - len(failed), "failed_to_compile": failed,
            "cythonize_exit_code": proc.returncode,
            "compile_wall_s": round(time.perf_counter() - t0, 1),
            "compile_cpu_s": round(c1.children_user + c1.children_system
                                   - c0.children_user - c0.children_system, 1),
            "extensions_bytes_unstripped": size,
            "errors_tail": proc.stderr.strip().splitlines()[-5:] if failed else []}


def _check_picks_extension(copy: Path, module: str) -> str:
    name = module[:-3].replace("/", ".")
    return subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(copy)!r}); "
                           f"import {name} as m; print(m.__file__)"],
                          cwd=copy, check=True, capture_output=True, text=True).stdout.strip()


def _replay(copy: Path, logs: list[Path], repeat: int) -> list[dict]:
    out = subprocess.run([sys.executable, "benchmarks/bench_replay.py", "--repeat", str(repeat),
                          *map(str, logs)], cwd=copy, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["results"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", type=Path)
    parser.add_argument("--modules", choices=("hot", "all"), default="hot")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=2, help="bench_replay's best-of per round")
    parser.add_argument("--jobs", type=int, default=1, help="parallel compiler jobs")
    args = parser.parse_args()
    try:
        import Cython  # noqa: F401
        import setuptools  # noqa: F401
    except ImportError as exc:
        print(f"bench_compiled_build: {exc.name} is not installed "
              "(pip install -e '.[compiled-probe]')", file=sys.stderr)
        return 2
    logs = [p.resolve() for p in args.logs] or [alfa_tlog()]
    with tempfile.TemporaryDirectory(prefix="compiled_probe_") as tmp:
        plain, compiled = Path(tmp) / "plain", Path(tmp) / "compiled"
        _extract(plain)
        _extract(compiled)
        modules = _candidates(compiled, args.modules)
        build = _compile(compiled, modules, args.jobs)
        ok = [m for m in modules if m not in build["failed_to_compile"]]
        if not ok:
            print(json.dumps({"benchmark": "compiled_build", "build": build}, indent=2))
            return 1
        build["import_check"] = _check_picks_extension(compiled, ok[0])
        rounds: dict[str, dict[str, list]] = {}
        for _ in range(args.rounds):
            for label, copy in (("plain", plain), ("compiled", compiled)):
                for r in _replay(copy, logs, args.repeat):
                    per = rounds.setdefault(r["log"], {}).setdefault(label, [])
                    per.append({k: r[k] for k in ("pipeline_cpu_s", "bare_read_cpu_s",
                                                  "cpu_ratio_vs_bare_read")})
    results = []
    for log, per in rounds.items():
        med = {label: {k: statistics.median(x[k] for x in runs) for k in runs[0]}
               for label, runs in per.items()}
        results.append({"log": log, "rounds": per, "medians": med,
                        "compiled_over_plain_pipeline_cpu": round(
                            med["compiled"]["pipeline_cpu_s"] / med["plain"]["pipeline_cpu_s"], 3)})
    kept = KEPT_AS_PY if args.modules == "all" else {"(all but --modules hot)": "not selected"}
    print(json.dumps({"benchmark": "compiled_build", "modules": args.modules, "build": build,
                      "kept_as_py": kept, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
