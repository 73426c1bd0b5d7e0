"""Module seams of the maps package and the I/O layer: no import circles, one definition each.

The graph is read from the source (every ``import`` statement, those inside functions
too, except ``if TYPE_CHECKING:`` blocks), so a circle hidden behind a lazy import fails
as well. Importing a submodule runs its packages' ``__init__``, which counts as an edge.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "drill_twin"
SCOPE = ("drill_twin.io", "drill_twin.maps")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.add(target)
            for a in node.names:  # `from pkg import submodule`
                cand = f"{target}.{a.name}"
                if (PKG.parent / (cand.replace(".", "/") + ".py")).exists() or \
                        (PKG.parent / cand.replace(".", "/") / "__init__.py").exists():
                    out.add(cand)
    return {t for t in out if t.startswith("drill_twin")}


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in PKG.rglob("*.py"):
        mod = _module_name(path)
        edges: set[str] = set()
        for t in _imports(path):
            parts = t.split(".")
            for k in range(1, len(parts) + 1):
                anc = ".".join(parts[:k])
                if k < len(parts) and mod.startswith(anc + ".") or anc == mod:
                    continue  # a module's own packages are initialised already
                edges.add(anc)
        graph[mod] = edges
    return graph


def _cycles(graph: dict[str, set[str]], scope: tuple[str, ...]) -> list[list[str]]:
    nodes = {m for m in graph if m.startswith(scope)}
    found: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if t not in nodes:
                continue
            if state.get(t) == 1:
                found.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(nodes):
        if m not in state:
            visit(m)
    return found


def test_no_import_circles_in_io_and_maps():
    assert _cycles(_graph(), SCOPE) == []


def test_the_graph_reader_finds_a_circle():
    """The check can fail: a lazy import back into maps from io is a circle."""
    g = _graph()
    g["drill_twin.io.maparray"] = g["drill_twin.io.maparray"] | {"drill_twin.maps"}
    assert _cycles(g, SCOPE)


def test_io_layer_imports_neither_maps_nor_ros():
    g = _graph()
    for mod, edges in g.items():
        if mod.startswith("drill_twin.io"):
            assert not {e for e in edges if e.startswith(("drill_twin.maps", "drill_twin.ros", "drill_twin.cli"))}, mod


def test_bag_repair_uses_no_private_names_of_other_modules():
    tree = ast.parse((PKG / "io" / "bagrepair.py").read_text())
    private = [a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names if a.name.startswith("_")]
    assert private == []


@pytest.mark.parametrize("first", ["drill_twin.io.maparray", "drill_twin.maps.plot", "drill_twin.maps.result",
                                   "drill_twin.maps", "drill_twin.io.bagrepair", "drill_twin.io.bags"])
def test_any_import_order_works(first):
    code = f"import {first}; import drill_twin.maps, drill_twin.io.bags, drill_twin.io.bagrepair, drill_twin.maps.plot"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_existing_callers_keep_their_imports():
    from drill_twin.maps import (FIELD_POINTS, POINTS_FILE, SETTINGS_FILE, MapResult, MapSpec, PointResult, Progress,
                                 assemble, compute_point, parse_range, prepare_out_dir, reference_point, run_map,
                                 stochastic_from_arg)
    from drill_twin.maps.result import MapResult as R

    assert MapResult is R and callable(run_map) and callable(compute_point) and callable(reference_point)
    assert POINTS_FILE == "points.jsonl" and SETTINGS_FILE == "settings.json" and len(FIELD_POINTS) == 2
    for obj in (MapSpec, PointResult, Progress, assemble, parse_range, prepare_out_dir, stochastic_from_arg):
        assert obj.__module__.startswith("drill_twin.maps."), obj  # defined in the package, not a stand-in


def test_cli_start_modes_match_the_spec():
    from drill_twin.cli.severity_map import START_MODES
    from drill_twin.maps.spec import START_MODES as SPEC

    assert START_MODES == SPEC


@pytest.mark.slow
def test_executors_are_generic():
    """Any picklable function runs on each executor (e.g. a plug-in controller's task)."""
    from drill_twin.maps.executors import run_tasks

    tasks = [(k, 10) for k in range(5)]
    assert sorted(run_tasks(divmod, tasks)) == [divmod(k, 10) for k in range(5)]
    assert sorted(run_tasks(divmod, tasks, workers=2)) == [divmod(k, 10) for k in range(5)]


def test_the_layers_point_down():
    """The CLI is the top layer: nothing under ros/, core/, io/, maps/, view/, runtime/ or calibration/
    imports drill_twin.cli; the core imports no ROS, I/O or maps module and no calibration report; the
    calibration's numerics (all but its report) import no ROS, I/O, maps or plotting; the map store draws
    no figure."""
    bad = []
    for sub in ("ros", "core", "io", "maps", "view", "runtime", "calibration"):
        for path in sorted((PKG / sub).rglob("*.py")):
            mod = _module_name(path)
            for t in _imports(path):
                top = t.split(".")[1] if t.startswith("drill_twin.") else t.split(".")[0]
                if (t.startswith("drill_twin.cli")
                        or (sub == "core" and (top in ("ros", "io", "maps", "view") or t == "drill_twin.calibration.report"))
                        or (sub == "calibration" and path.name != "report.py"
                            and top in ("ros", "io", "maps", "view", "rclpy", "matplotlib"))):
                    bad.append(f"{mod} -> {t}")
    assert bad == []
    store = _imports(PKG / "maps" / "store.py")
    assert "drill_twin.maps.plot" not in store and "matplotlib" not in (PKG / "maps" / "store.py").read_text()
