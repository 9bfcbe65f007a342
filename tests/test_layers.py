"""The layers of docs/architecture.md, checked on the imports of every module.

Each package of ``roverpath`` (and the viewer, ``roverpath_viewer``) may import only the
layers listed for it below; the science core none of the service's. Imports are read from the
source (every ``import``/``from … import`` at any depth, also inside functions), so a lazy
import cannot hide an edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = {"terrain", "planning", "terramechanics", "dynamics", "evaluation", "rover", "errors"}
#: layer → the layers it may import (besides itself)
ALLOWED: dict[str, set[str]] = {
    **{layer: CORE for layer in CORE},
    "exports": {"errors"},
    "isolation": CORE,
    "pipeline": CORE,
    "store": CORE,
    "settings": CORE,
    # request ids, log set-up, metrics: beside the service layers, below api/jobs/services
    "observability": set(),
    "jobs": CORE | {"pipeline", "store", "settings", "observability"},
    "services": CORE | {"pipeline", "store", "isolation", "exports", "jobs", "observability"},
    "api": CORE
    | {"pipeline", "store", "services", "jobs", "settings", "exports", "isolation"}
    | {"observability"},
    "client": {"errors"},
    "cli": CORE
    | {"pipeline", "exports", "client", "api", "jobs", "settings", "isolation", "services"}
    # `roverpath viewer` starts the page; `roverpath health worker` reads a heartbeat
    | {"viewer", "observability", "store"},
    "devstack": {"cli", "client", "settings", "terrain"},
    # `python -m roverpath`: the command line, nothing else
    "__main__": {"cli"},
    "viewer": {"client"},
}


def _layer_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] == "roverpath_viewer":
        return "viewer"
    if parts[0] != "roverpath" or len(parts) < 2:
        return None
    return parts[1]


def _imports() -> dict[tuple[str, str], list[str]]:
    """(from layer, to layer) → the files with such an import."""
    edges: dict[tuple[str, str], list[str]] = {}
    for base in (ROOT / "backend", ROOT / "frontend"):
        for path in sorted(base.rglob("*.py")):
            module = ".".join(path.relative_to(base).with_suffix("").parts)
            source = _layer_of(module)
            if source is None or source == "__init__":
                continue
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names: list[str] = []
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names = [node.module]
                for name in names:
                    target = _layer_of(name)
                    if target is not None and target != source:
                        edges.setdefault((source, target), []).append(str(path.relative_to(ROOT)))
    return edges


def test_every_import_goes_down_the_layers() -> None:
    edges = _imports()
    assert edges, "no roverpath imports found: the scan is broken"
    wrong = {
        f"{source} → {target}": files
        for (source, target), files in edges.items()
        if target not in ALLOWED.get(source, set())
    }
    assert not wrong, wrong


def test_the_science_core_imports_nothing_of_the_service() -> None:
    service = {"api", "jobs", "store", "services", "settings", "pipeline", "client", "cli"}
    service |= {"observability"}
    edges = _imports()
    assert not [(s, t) for (s, t) in edges if s in CORE and t in service]
