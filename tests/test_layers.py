"""The package's layers, read from its own imports: no cycle, nothing imported from a higher layer, and no
package-internal import inside a function.

Run it as a script for the figures: ``python tests/test_layers.py`` prints the layers, the counts of
cycles and upward imports, and every lazy (function-level) import that is left, with what it loads.
"""

from __future__ import annotations

import ast
import functools
import sys
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "latency_model"

#: The layers, bottom first: a module may import its own layer or a lower one. A module is placed by the
#: longest prefix of its dotted name (relative to the package) found here.
LAYERS = (
    ("pure data and arithmetic", (
        "_version", "errors", "strict", "fileio", "wire", "packets", "clock", "closed_form", "steady_state",
        "limits", "bisection", "drawing", "progress", "dsp", "records", "rotor_speed", "sources", "scenario",
        "arguments", "costs",
        "faults.spec", "physics", "delay", "control.linear", "control.des.identify")),
    ("components (SimPy)", ("components", "faults.inject", "control.des.controller", "control.des.actuator")),
    ("the model", ("runner", "hardware", "faults.schedule", "faults", "control.des", "control")),
    ("results", ("results",)),
    ("studies", ("studies", "fmu")),
    ("plots", ("plots",)),
    ("command line and package facade", ("cli", "__main__", "")),
)

#: The libraries that may be imported inside a function (or under ``TYPE_CHECKING``): heavy imports that most
#: runs never need. Everything else, the standard library included, is imported at the top of its module.
LAZY_ALLOWED = ("scipy", "pandas", "matplotlib", "control", "pyarrow", "dask", "distributed")


def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name relative to the package ('' for the package itself)."""
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def layer_of(mod: str) -> int:
    best, level = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for pre in prefixes:
            if (mod == pre or (pre and mod.startswith(pre + "."))) and len(pre) > best:
                best, level = len(pre), i
    return level


def _target(mods: dict, name: str, imported: str | None) -> str | None:
    """The package module an import loads ('' the package), or None outside the package."""
    if name != "latency_model" and not name.startswith("latency_model."):
        return None
    rel = name[len("latency_model."):] if name != "latency_model" else ""
    if imported is not None:
        sub = f"{rel}.{imported}" if rel else imported
        if sub in mods:
            return sub
    return rel


def imports(mods: dict):
    """``(importer, imported, line, lazy)`` for every import of a package module; and the lazy third-party
    imports as ``(importer, library, line)``."""
    edges, lazy_other = [], []
    for mod, path in mods.items():
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            lazy = id(node) not in top
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    raise AssertionError(f"{path}:{node.lineno}: relative import; use absolute imports")
                names = [a.name for a in node.names]
                targets = {_target(mods, node.module, n) for n in names}
                lib = node.module
            elif isinstance(node, ast.Import):
                targets = {_target(mods, a.name, None) for a in node.names}
                lib = node.names[0].name
            else:
                continue
            targets.discard(None)
            for t in targets:
                edges.append((mod, t, node.lineno, lazy))
            if lazy and not targets:
                lazy_other.append((mod, lib.split(".")[0], node.lineno))
    return edges, lazy_other


def cycles(graph: dict[str, set]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def folder(mod: str) -> str:
    """A module's folder node: its first package, or the module itself at the top."""
    return mod.split(".")[0] if mod else "(package)"


@functools.lru_cache(maxsize=1)
def analyse():
    mods = modules()
    edges, lazy_other = imports(mods)
    internal = [(a, b, ln) for a, b, ln, lazy in edges if b != "" and a != b and not (b and a.startswith(b + "."))]
    file_graph, folder_graph = defaultdict(set), defaultdict(set)
    for a, b, _ in internal:
        file_graph[a].add(b)
        if folder(a) != folder(b) and a != "":
            folder_graph[folder(a)].add(folder(b))
    upward = [(a, b, ln) for a, b, ln in internal if (layer_of(b) or 0) > (layer_of(a) or 0)]
    lazy_own = [(a, b, ln) for a, b, ln, lazy in edges if lazy]
    disallowed = [(a, lib, ln) for a, lib, ln in lazy_other if lib not in LAZY_ALLOWED]
    return {"modules": mods, "file_cycles": cycles(file_graph), "folder_cycles": cycles(folder_graph),
            "upward": upward, "lazy_own": lazy_own, "lazy_other": lazy_other, "lazy_disallowed": disallowed}


def test_every_module_has_a_layer():
    assert [m for m in modules() if layer_of(m) is None] == []


def test_no_import_cycle_between_modules():
    assert analyse()["file_cycles"] == []


def test_no_import_cycle_between_folders():
    assert analyse()["folder_cycles"] == []


def test_no_import_from_a_higher_layer():
    up = analyse()["upward"]
    assert [f"{a}:{ln} -> {b} ({LAYERS[layer_of(a)][0]} -> {LAYERS[layer_of(b)][0]})" for a, b, ln in up] == []


def test_package_imports_sit_at_the_top():
    assert [f"{a}:{ln} -> {b}" for a, b, ln in analyse()["lazy_own"]] == []


def test_only_heavy_libraries_are_imported_lazily():
    assert [f"{a}:{ln} -> {lib}" for a, lib, ln in analyse()["lazy_disallowed"]] == []


def test_the_checker_sees_a_cycle_and_an_upward_import():
    """The checks can fail: a planted cycle and a planted upward arrow are found."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert layer_of("wire") < layer_of("components.links") < layer_of("runner") < layer_of("results.run") \
        < layer_of("studies.budget.search") < layer_of("plots.timeline") < layer_of("cli")


def main() -> None:
    a = analyse()
    print("layers (bottom first; each imports only its own layer and those below):")
    for i, (name, prefixes) in enumerate(LAYERS):
        members = sorted(m or "(package facade)" for m in a["modules"] if layer_of(m) == i)
        print(f"  {i} {name}: {', '.join(p or '(package facade)' for p in prefixes)} ({len(members)} modules)")
    print(f"module cycles: {len(a['file_cycles'])}; folder cycles: {len(a['folder_cycles'])}; "
          f"upward imports: {len(a['upward'])}; function-level imports of the package: {len(a['lazy_own'])}")
    for c in a["file_cycles"] + a["folder_cycles"]:
        print("  cycle:", " <-> ".join(c))
    for x, y, ln in a["upward"]:
        print(f"  upward: {x}:{ln} -> {y}")
    for x, y, ln in a["lazy_own"]:
        print(f"  lazy own: {x}:{ln} -> {y}")
    third = defaultdict(list)
    for x, lib, ln in a["lazy_other"]:
        third[lib].append(f"{x}:{ln}")
    print(f"lazy imports of other libraries: {sum(map(len, third.values()))}")
    for lib in sorted(third):
        print(f"  {lib} ({len(third[lib])}): {', '.join(third[lib])}")


if __name__ == "__main__":
    main()
