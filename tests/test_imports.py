"""The imports of flonon_ti/ and continuum/ run one way: no circles, no arrows back up.

Every import statement counts, those inside functions too (a lazy import is
still a dependency).  The one documented exception: the command line finds
the registered experiments by importing ``flonon_ti.experiments.registry``
when ``flonon reproduce`` runs, so the core never depends on the experiments
at import time.
"""

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = {"flonon_ti": "flonon_ti", "continuum": "flonon_ti.continuum"}
EXCEPTIONS = {("flonon_ti.cli", "flonon_ti.experiments.registry")}


def modules():
    found = {}
    for folder, package in PACKAGES.items():
        for name in sorted(os.listdir(os.path.join(ROOT, folder))):
            if name.endswith(".py"):
                found[package if name == "__init__.py" else f"{package}.{name[:-3]}"] = os.path.join(ROOT, folder, name)
    return found


def imported_names(module, path):
    """Dotted names each import statement of ``module`` reaches (relative ones resolved)."""
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    with open(path) as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                stem = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            yield [f"{stem}.{a.name}" for a in node.names] + [stem]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield [alias.name]


def graph():
    mods = modules()
    edges = {m: set() for m in mods}
    for module, path in mods.items():
        for candidates in imported_names(module, path):
            if any((module, name) in EXCEPTIONS for name in candidates):
                continue
            for name in candidates:
                while name and name not in mods:
                    name = name.rpartition(".")[0]
                if name:
                    if name != module:
                        edges[module].add(name)
                    break
    return edges


def cycles(edges):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_circles():
    assert cycles(graph()) == []


def test_no_module_imports_the_package_face():
    # flonon_ti/__init__.py re-exports; a module below it never reaches back up to it.
    upward = sorted(m for m, targets in graph().items() if "flonon_ti" in targets and m != "flonon_ti")
    assert upward == []


def test_the_check_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
