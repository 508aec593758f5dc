"""The house's import structure: no cycles in `simdata` or `hgeo`, hgeo's packages on floors that import
only downwards (inside functions too), hgeo reads the dataset only through the format's public modules,
and ``--no-render`` runs without the render extra."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("simdata", "hgeo")
#: the `simdata` modules hgeo may import: the dataset format, the safe readers, the pure geometry, the
#: config reader, `simdata generate` run as a command and SIGTERM handling
SIMDATA_PUBLIC = {"simdata.files", "simdata.layout", "simdata.bev_raster", "simdata.semantics",
                  "simdata.safe_paths", "simdata.safe_pickle", "simdata.geometry", "simdata.tomlconfig",
                  "simdata.invoke", "simdata.signals"}
RENDER_EXTRA = ("mitsuba", "drjit", "trimesh")
#: hgeo's floors, the ground floor first. A unit (``hgeo.X``: a subpackage or a top-level module)
#: imports, at the top of a file or inside a function, only itself and units on lower floors.
HGEO_FLOORS = (
    # the dataset format, checkpoint files, the config builder, one-line CLI errors, the metrics
    ("hgeo.dataformat", "hgeo.checkpoint_file", "hgeo.config", "hgeo.cli_errors", "hgeo.metrics"),
    ("hgeo.segmenter",),  # the perspective segmenter: its own data, model, training and checkpoints
    ("hgeo.data", "hgeo.models"),  # the dataset with its prior (the learned one runs the segmenter); the model
    ("hgeo.train", "hgeo.prior_score"),  # training and evaluation; the prior cache and its score
    ("hgeo.diagnostics",),
    ("hgeo.experiment",),
    ("hgeo.sweep",),
    ("hgeo.cli",),
)


def _modules() -> dict[str, Path]:
    """{dotted module name: file} of every module of the packages (``pkg/__init__.py`` is ``pkg``)."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _nodes(tree: ast.AST, module_level: bool):
    """Every node of ``tree``; with ``module_level``, none inside a function (what importing runs)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if not (module_level and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))):
            todo.extend(ast.iter_child_nodes(node))


def _imports(name: str, path: Path, known: set[str], module_level: bool = False) -> set[str]:
    """Modules of ``known`` that ``path`` imports: anywhere (in functions and branches too), or,
    with ``module_level``, what importing the module itself runs."""
    is_pkg = path.name == "__init__.py"
    found = set()
    for node in _nodes(ast.parse(path.read_text(), str(path)), module_level):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join(pkg + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:  # `import a.b.c` of a non-module name: its module
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, set(mods)) for name, path in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _edge_list(graph, comp) -> str:
    return "; ".join(f"{a} -> {b}" for a in comp for b in sorted(graph[a]) if b in comp)


def test_the_graph_sees_function_level_and_relative_imports(tmp_path):
    """The parser finds an import inside a function and a relative import (what hid the old cycles)."""
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from p.b import g\n    return g\n")
    (pkg / "b.py").write_text("from . import a\n\ndef g():\n    return a\n")
    known = {"p", "p.a", "p.b"}
    graph = {"p": set(), "p.a": _imports("p.a", pkg / "a.py", known), "p.b": _imports("p.b", pkg / "b.py", known)}
    assert graph["p.a"] == {"p.b"} and graph["p.b"] == {"p.a"}
    assert _cycles(graph) == [["p.a", "p.b"]]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycles(package):
    graph = _graph()
    cycles = [c for c in _cycles(graph) if any(m.split(".")[0] == package for m in c)]
    assert not cycles, "import cycles: " + " | ".join(_edge_list(graph, c) for c in cycles)


def _unit(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _upward(graph: dict[str, set[str]], floors, allowed=frozenset()) -> list[str]:
    """``a -> b`` of every import of a unit on a floor not below its own (``allowed`` pairs aside)."""
    floor = {u: k for k, units in enumerate(floors) for u in units}
    return sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets
                  if _unit(a) != _unit(b) and (a, b) not in allowed and floor[_unit(b)] >= floor[_unit(a)])


def test_the_floor_check_sees_an_import_inside_a_function(tmp_path):
    """A function-level import of a higher floor is an upward arrow; a lower one is not."""
    pkg = tmp_path / "hgeo"
    (pkg / "low").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "low" / "__init__.py").write_text("")
    (pkg / "low" / "a.py").write_text("def f():\n    from hgeo.high import g\n    return g\n")
    (pkg / "high.py").write_text("from hgeo.low.a import f\n\ndef g():\n    return f\n")
    known = {"hgeo", "hgeo.low", "hgeo.low.a", "hgeo.high"}
    graph = {"hgeo.low.a": _imports("hgeo.low.a", pkg / "low" / "a.py", known),
             "hgeo.high": _imports("hgeo.high", pkg / "high.py", known)}
    assert _upward(graph, [("hgeo.low",), ("hgeo.high",)]) == ["hgeo.low.a -> hgeo.high"]
    assert _upward(graph, [("hgeo.low",), ("hgeo.high",)], {("hgeo.low.a", "hgeo.high")}) == []


def test_hgeo_imports_go_down_the_floors():
    """Every hgeo unit is on a floor, and no import (module- or function-level) goes up or sideways."""
    graph = {m: {t for t in ts if t.split(".")[0] == "hgeo"} for m, ts in _graph().items()
             if m.split(".")[0] == "hgeo" and m != "hgeo"}
    placed = {u for units in HGEO_FLOORS for u in units}
    unplaced = sorted({_unit(m) for m in graph} - placed)
    assert not unplaced, f"hgeo units on no floor (add them to HGEO_FLOORS): {unplaced}"
    bad = _upward(graph, HGEO_FLOORS)
    assert not bad, f"imports up or across hgeo's floors (move what both need a floor down): {bad}"


def test_hgeo_imports_only_the_public_format_modules_of_simdata():
    graph = _graph()
    bad = sorted(f"{m} -> {t}" for m, ts in graph.items() if m.split(".")[0] == "hgeo"
                 for t in ts if t.split(".")[0] == "simdata" and t not in SIMDATA_PUBLIC)
    assert not bad, f"hgeo reaches into simdata internals: {bad}"


def test_format_and_pipeline_modules_load_no_renderer():
    """Importing the format (layout, files, BEV raster, semantics, paint rules), hgeo's reader or the
    generator loads no `simdata.render` module (the renderer is imported only when rendering)."""
    mods = _modules()
    graph = {name: _imports(name, path, set(mods), module_level=True) for name, path in mods.items()}
    for mod in ("simdata.layout", "simdata.files", "simdata.bev_raster", "simdata.semantics",
                "simdata.roadmap.paint", "simdata.manifest", "simdata.segment", "simdata.generate",
                "hgeo.dataformat"):
        loaded, todo = set(), [mod]
        while todo:  # everything importing ``mod`` runs, parent packages included
            m = todo.pop()
            parents = [".".join(m.split(".")[:k]) for k in range(1, m.count(".") + 1)]
            for t in (*graph[m], *parents):
                if t not in loaded:
                    loaded.add(t)
                    todo.append(t)
        assert not {t for t in loaded if t.startswith("simdata.render")}, mod


def test_no_render_generate_runs_without_the_render_extra(tmp_path):
    """``simdata generate --no-render`` in processes where mitsuba, drjit and trimesh cannot be imported
    (a ``sitecustomize`` that refuses them reaches the spawned workers too)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import sys\n"
        f"class _Refuse:\n    names = {RENDER_EXTRA!r}\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in self.names:\n"
        "            raise ImportError(f'{name} is refused: the render extra is not installed')\n"
        "        return None\n"
        "sys.meta_path.insert(0, _Refuse())\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    out = tmp_path / "out"
    code = ("import sys; from simdata.cli import main; "
            f"rc = main(['generate', 'tiny', '--out', {str(out)!r}, '--no-render', '--frames', '1', '--quiet']); "
            f"sys.exit(rc or any(m in sys.modules for m in {RENDER_EXTRA!r}))")
    probe = subprocess.run([sys.executable, "-c", "import trimesh"], check=False, env=env, capture_output=True,
                           text=True)
    assert probe.returncode != 0 and "refused" in probe.stderr  # the refusal works
    run = subprocess.run([sys.executable, "-c", code], check=False, env=env, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    frames = sorted((out / "train" / "00000" / "info").glob("*.json"))
    assert len(frames) == 2 and (out / "train" / "00000" / "bev").is_dir()  # centerline + -ls, and the raster
