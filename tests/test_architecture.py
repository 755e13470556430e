"""The import direction of docs/architecture.md, checked on the source (every
``import`` statement, module level or inside a function): lower layers never import
higher ones, so the pure core can be built without sockets, files or the service."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: layer of each unit (a top-level module or a sub-package of companion, or mavlink_bridge)
LAYERS = {
    # 0: foundations, shared by everything
    "companion.samples": 0, "companion.channels": 0, "companion.health_types": 0,
    "companion.physics": 0, "companion.lazy_names": 0, "companion.sideslip": 0,
    # 1: the pure core and its inputs' plumbing
    "companion.core": 1, "companion.sensor_cache": 1, "companion.timebase": 1, "companion.inject": 1, "companion.config": 1,
    # 2: components
    "companion.prefilter": 2, "companion.ekf": 2, "companion.estimators": 2, "companion.health": 2,
    # 3: assembly of the core
    "companion.pipeline": 3, "companion.chain": 3,
    # the decoders: samples in, no knowledge of the core
    "mavlink_bridge": 1,
}
#: components that may not import one another (they talk through the cache and frame)
COMPONENTS = {"companion.prefilter", "companion.ekf", "companion.estimators", "companion.health"}
#: known violations, each with the reason it is still there; delete an entry when fixed
KNOWN = {
    # estimators/calibration.py scores sigma by simulating and replaying flights: an
    # edge tool inside a component package (move it to an edge module)
    ("companion.estimators", "companion.chain"): "estimators/calibration.py replays through SampleChain",
    ("companion.estimators", "companion.truth_scoring"): "estimators/calibration.py scores against truth",
    ("companion.estimators", "companion.sim"): "estimators/calibration.py simulates flights",
}


def _unit(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "mavlink_bridge":
        return "mavlink_bridge"
    return ".".join(parts[:2])


def _imports():
    """(importing unit, imported unit, file:line) for every project import."""
    for path in sorted((REPO / "companion").rglob("*.py")) + sorted((REPO / "mavlink_bridge").rglob("*.py")):
        if "dialect" in path.parts:
            continue
        rel = path.relative_to(REPO).with_suffix("")
        parts = list(rel.parts)
        package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        here = ".".join(parts)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    targets = [".".join(base + ([node.module] if node.module else []))]
                else:
                    targets = [node.module or ""]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for target in targets:
                if target.split(".")[0] in ("companion", "mavlink_bridge") and target != "companion":
                    yield _unit(here), _unit(target), f"{rel}.py:{node.lineno}"


def test_lower_layers_never_import_higher_ones():
    bad = []
    for src, dst, where in _imports():
        if src == dst or src not in LAYERS or (src, dst) in KNOWN:
            continue
        if dst not in LAYERS or LAYERS[dst] > LAYERS[src]:
            bad.append(f"{where}: {src} (layer {LAYERS[src]}) imports {dst} "
                       f"(layer {LAYERS.get(dst, 'edge')})")
        elif src in COMPONENTS and dst in COMPONENTS:
            bad.append(f"{where}: component {src} imports component {dst}")
    assert not bad, "\n".join(bad)


def test_known_exceptions_still_exist():
    # an entry of KNOWN that no import needs any more must be deleted
    seen = {(s, d) for s, d, _ in _imports()}
    assert set(KNOWN) <= seen, set(KNOWN) - seen


def test_the_checker_sees_the_imports_it_must():
    found = {(s, d) for s, d, _ in _imports()}
    assert ("companion.pipeline", "companion.ekf") in found
    assert ("companion.replay", "companion.chain") in found
    assert ("companion.service", "mavlink_bridge") in found
