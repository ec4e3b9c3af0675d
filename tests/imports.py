"""Static import graph of the repository's own code (``lato2`` and ``pipeline``).

Both the layer-order test and the DVC-deps test read imports from the source with `ast`,
function-level imports included: a lazy import inside a command is still a dependency, and
importing a module to look at ``sys.modules`` would miss it.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lato2", "pipeline")


def module_file(module: str) -> Path | None:
    """The file of a module of ours (``pkg/__init__.py`` for a package), or None."""
    if module.split(".")[0] not in PACKAGES:
        return None
    base = ROOT.joinpath(*module.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def module_name(path: Path) -> str:
    parts = list(path.resolve().relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def imports_of(path: Path) -> frozenset[str]:
    """Our modules that ``path`` imports anywhere in its body; ``from pkg import name``
    counts as ``pkg.name`` when that is a module, else as ``pkg``."""
    tree = ast.parse(path.read_text(), str(path))
    here = module_name(path)
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                pkg = here.split(".")[
                    : len(here.split(".")) - node.level + path.name.count("__init__")
                ]
                base = ".".join(pkg + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            names = [
                f"{base}.{a.name}" if module_file(f"{base}.{a.name}") else base for a in node.names
            ]
        else:
            continue
        for name in names:
            # importing a.b.c runs a/__init__ and a/b/__init__ too
            parts = name.split(".")
            for k in range(1, len(parts) + 1):
                if module_file(".".join(parts[:k])) is not None:
                    found.add(".".join(parts[:k]))
    # a module's own ancestor packages are already being imported when it runs
    parts = here.split(".")
    found -= {".".join(parts[:k]) for k in range(1, len(parts) + 1)}
    return frozenset(found)


def closure(start: str) -> set[str]:
    """Every module of ours that importing ``start`` can load (transitively)."""
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        f = module_file(m)
        if f is not None:
            todo.extend(imports_of(f))
    return seen


def all_modules(package: str = "lato2") -> list[str]:
    return sorted(module_name(p) for p in (ROOT / package).rglob("*.py"))


def loaded_modules(code: str, package: str = "lato2") -> list[str]:
    """The modules of ``package`` loaded after running ``code`` in a fresh interpreter: what
    an import really pulls in at run time (a test session has long imported everything)."""
    tail = "\nimport sys, json\nprint(json.dumps(sorted(m for m in sys.modules"
    tail += f" if m == {package!r} or m.startswith({package + '.'!r}))))\n"
    out = subprocess.run(
        [sys.executable, "-c", code + tail], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return json.loads(out.stdout.splitlines()[-1])
