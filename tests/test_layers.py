"""Imports in `lato2` run one way: down the layer order written in ARCHITECTURE.md.

The order is read from ARCHITECTURE.md's "Layer order" list, so the document and this test
cannot drift apart. A module may import its own package, any package of a lower layer, and
another package of its own layer only where that adds no cycle; no module-level cycle at all.
"""

from __future__ import annotations

import re

from imports import ROOT, all_modules, imports_of, module_file


def layer_order() -> dict[str, int]:
    text = (ROOT / "ARCHITECTURE.md").read_text()
    section = text.split("## Layer order", 1)[1].split("\n## ", 1)[0]
    layers: dict[str, int] = {}
    for line in section.splitlines():
        m = re.match(r"^(\d+)\. (.*)$", line.strip())
        if m:
            for name in re.findall(r"`([a-z_]+)`", m.group(2).split(":")[0]):
                layers[name] = int(m.group(1))
    return layers


def _package(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "lato2" and len(parts) > 1 else None


def _edges() -> list[tuple[str, str]]:
    return [(m, d) for m in all_modules() for d in imports_of(module_file(m))]


def test_every_package_has_a_layer() -> None:
    layers = layer_order()
    assert layers.get("utils") == 1 and layers.get("pipeline", 0) > layers["vvae"]
    packages = {p.name for p in (ROOT / "lato2").iterdir() if (p / "__init__.py").is_file()}
    modules = {p.stem for p in (ROOT / "lato2").glob("*.py") if p.stem != "__init__"}
    assert not (packages | modules) - set(layers), "add these to ARCHITECTURE.md's layer order"


def test_imports_run_down_the_layer_order() -> None:
    layers = layer_order()
    bad = []
    for m, d in _edges():
        a, b = _package(m), _package(d)
        if d.split(".")[0] == "pipeline":
            bad.append(f"{m} -> {d} (lato2 never imports pipeline)")
        elif a is not None and b is not None and layers[b] > layers[a]:
            bad.append(f"{m} (layer {layers[a]}) -> {d} (layer {layers[b]})")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (iterative Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_no_import_cycles() -> None:
    modules: dict[str, set[str]] = {m: set() for m in all_modules()}
    packages: dict[str, set[str]] = {}
    for m, d in _edges():
        modules[m].add(d)
        a, b = _package(m), _package(d)
        if a and b and a != b:
            packages.setdefault(a, set()).add(b)
            packages.setdefault(b, set())
    assert not _cycles(modules), f"module import cycles: {_cycles(modules)}"
    assert not _cycles(packages), f"package import cycles: {_cycles(packages)}"


def test_the_checks_catch_a_violation() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    layers = layer_order()
    assert layers["topology"] < layers["tvae"] < layers["tflow"] < layers["generate"]
