"""Every stage in dvc.yaml depends on exactly the code that it can run.

The code a stage runs is the static import closure (function-level imports included) of the
`pipeline` module that defines its command. If a module of that closure lies under none of the
stage's `deps`, DVC would serve a stale cache after an edit to it; a code dep under which the
stage loads nothing reruns the stage for nothing (the T-VAE stage must not rerun after a
V-VAE edit). `python tests/test_dvc_deps.py` prints the dep list each stage needs.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest
import yaml
from imports import ROOT, closure, module_file

STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def _command_module(cmd: str) -> str:
    from pipeline.cli import app

    argv = shlex.split(cmd)
    assert argv[0] == "lato2", f"stage command does not start with lato2: {cmd}"
    for c in app.registered_commands:
        if (c.name or c.callback.__name__) == argv[1]:
            return c.callback.__module__
    raise AssertionError(f"no lato2 command {argv[1]!r}")


def code_files(stage: str) -> set[Path]:
    mods = closure(_command_module(STAGES[stage]["cmd"]))
    return {module_file(m).relative_to(ROOT) for m in mods if module_file(m) is not None}


def _code_deps(stage: str) -> list[Path]:
    deps = [Path(d) for d in STAGES[stage].get("deps", [])]
    return [d for d in deps if d.parts[0] in ("lato2", "pipeline")]


def _under(f: Path, dep: Path) -> bool:
    return f == dep or dep in f.parents


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_every_loaded_module_is_a_dep(stage: str) -> None:
    deps = _code_deps(stage)
    missing = sorted(str(f) for f in code_files(stage) if not any(_under(f, d) for d in deps))
    assert not missing, f"{stage}: add to its deps in dvc.yaml: {missing}"


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_no_code_dep_the_stage_does_not_load(stage: str) -> None:
    files = code_files(stage)
    dead = [str(d) for d in _code_deps(stage) if not any(_under(f, d) for f in files)]
    assert not dead, f"{stage}: deps it never loads (edits there rerun it for nothing): {dead}"


def test_the_closure_sees_function_level_imports() -> None:
    # pipeline/ingest.py imports lato2.mesh.ingest inside the command function
    assert Path("lato2/mesh/ingest.py") in code_files("ingest")
    assert not any(f.parts[:2] == ("lato2", "tvae") for f in code_files("train-vvae"))


def suggested_deps(stage: str) -> list[str]:
    """Package granularity: each `lato2` sub-package the stage loads anything from, as a
    folder; top-level modules and `pipeline` modules as files."""
    out: set[str] = set()
    for f in code_files(stage):
        top = f.parts[0] == "pipeline" or len(f.parts) == 2
        out.add(str(f) if top else str(Path(*f.parts[:2])))
    return sorted(out)


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(ROOT))
    for name in STAGES:
        print(f"{name}:\n" + "".join(f"  - {d}\n" for d in suggested_deps(name)))
