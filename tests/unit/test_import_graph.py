"""The import graph of src/ehm (issue 13, item 2): no cycles, imports inside functions included; the
ROS-free cores and ehm.sim never import rclpy, ehm.nodes or ehm.runner.

The graph is built with ``ast`` from the source files (nothing is imported): every ``import x`` and
``from x import y`` anywhere in a module, at module level, inside functions or under ``if``. ``from
pkg import name`` counts as an import of ``pkg.name`` where that is a module, else of ``pkg``. A
package's ``__init__`` counts as the package. The checker is itself tested: a cycle introduced on
purpose into a copy of the tree is found.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

#: packages/modules that must stay free of ROS and of the node/runner layers (Pure core, thin nodes)
CORES = ("ehm.sim", "ehm.command", "ehm.planning", "ehm.control", "ehm.plant", "ehm.kinematics",
         "ehm.signals", "ehm.config", "ehm.rosparams", "ehm.jit", "ehm.rundata", "ehm.realtime")
FORBIDDEN_FOR_CORES = ("rclpy", "ehm.nodes", "ehm.runner", "ehm_msgs", "sensor_msgs", "geometry_msgs",
                       "std_msgs", "rosgraph_msgs", "builtin_interfaces")


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: Path, top: str = "ehm") -> dict[str, set[str]]:
    """{module: set of modules it imports} for every module under ``root/top`` (external imports kept
    as their dotted names, so forbidden-import checks see them)."""
    files = {module_name(root, p): p for p in (root / top).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for a in node.names:
                    deps.add(_known(a.name, files))
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[:len(base) - node.level + 1]
                    pkg = ".".join(base + ([node.module] if node.module else []))
                else:
                    pkg = node.module or ""
                for a in node.names:
                    sub = f"{pkg}.{a.name}"
                    deps.add(sub if sub in files else _known(pkg, files))
        deps.discard(mod)
        graph[mod] = deps
    return graph


def _known(name: str, files) -> str:
    """The longest prefix of ``name`` that is one of our modules (else ``name`` itself)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in files:
            return ".".join(parts[:i])
    return name


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _under(mod: str, prefixes) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


def forbidden_imports(graph) -> list[tuple[str, str]]:
    return sorted((m, d) for m, deps in graph.items() if _under(m, CORES)
                  for d in deps if _under(d, FORBIDDEN_FOR_CORES))


def test_no_import_cycles():
    found = cycles(import_graph(SRC))
    assert not found, f"import cycles in src/ehm: {found}"


def test_cores_and_sim_import_no_ros_nodes_or_runner():
    bad = forbidden_imports(import_graph(SRC))
    assert not bad, f"core modules importing ROS / ehm.nodes / ehm.runner: {bad}"


def test_checker_finds_a_cycle_made_on_purpose(tmp_path):
    """The oracle of the two tests above can fail: a function-level import of ehm.runner from
    ehm.sim.layers in a copy closes a cycle (runner -> sim -> runner) and a forbidden import."""
    shutil.copytree(SRC / "ehm", tmp_path / "ehm")
    layers = tmp_path / "ehm" / "sim" / "layers.py"
    layers.write_text(layers.read_text() + "\n\ndef _cycle():\n    from ehm import runner  # noqa\n")
    graph = import_graph(tmp_path)
    assert any("ehm.runner" in c and "ehm.sim.layers" in c for c in cycles(graph))
    assert ("ehm.sim.layers", "ehm.runner") in forbidden_imports(graph)


def test_checker_sees_relative_and_from_package_imports(tmp_path):
    pkg = tmp_path / "ehm" / "p"
    pkg.mkdir(parents=True)
    (tmp_path / "ehm" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from .a import f\n")
    (pkg / "a.py").write_text("def f():\n    from ehm.p import b\n")
    (pkg / "b.py").write_text("from . import a\n")
    g = import_graph(tmp_path)
    assert g["ehm.p"] == {"ehm.p.a"} and g["ehm.p.a"] == {"ehm.p.b"} and g["ehm.p.b"] == {"ehm.p.a"}
    assert cycles(g) == [["ehm.p.a", "ehm.p.b"]]


if __name__ == "__main__":   # print the cycles (a tool while refactoring)
    g = import_graph(SRC)
    for c in cycles(g):
        print("cycle:", c)
    for m, d in forbidden_imports(g):
        print("forbidden:", m, "->", d)
    pytest.main([__file__])


#: Longest a layer node file may be [lines] (issue 13: thin nodes; their real-time paths are in
#: ehm.nodes.wallclock, the behaviour in the ROS-free layers of ehm.sim.layers).
LAYER_NODE_MAX_LINES = 120


@pytest.mark.parametrize("node", ["command", "planner", "controller", "actuation"])
def test_layer_node_files_are_thin(node):
    n = len((SRC / "ehm" / "nodes" / f"{node}.py").read_text().splitlines())
    assert n <= LAYER_NODE_MAX_LINES, f"ehm/nodes/{node}.py has {n} lines (at most {LAYER_NODE_MAX_LINES})"
