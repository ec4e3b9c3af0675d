"""Build a small, self-contained copy of the repo for end-to-end `dvc` runs in a temp dir."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from lato2.config.profile import deep_merge

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# A few small real meshes (quads, n-gons and a GLB) keep the run to seconds.
E2E_MESHES = (
    "quaternius_animals_red_fox.obj",
    "quaternius_animal_vol_2_wolf.obj",
    "kenney_flag.glb",
)

E2E_PARAMS = {
    "ingest": {"workers": 1},
    "synth": {"count": 6, "workers": 1},
    "sample": {"num_points": 512, "meshes_per_shard": 4, "workers": 1},
}


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    e.setdefault("GIT_AUTHOR_NAME", "lato2-test")
    e.setdefault("GIT_AUTHOR_EMAIL", "test@example.com")
    e.setdefault("GIT_COMMITTER_NAME", "lato2-test")
    e.setdefault("GIT_COMMITTER_EMAIL", "test@example.com")
    e["DVC_NO_ANALYTICS"] = "1"
    return e


def run(args: list[str], cwd: Path) -> str:
    res = subprocess.run(args, cwd=cwd, env=env(), capture_output=True, text=True)
    if res.returncode:
        raise AssertionError(f"{args} failed ({res.returncode}):\n{res.stdout}\n{res.stderr}")
    return res.stdout + res.stderr


def dvc(*args: str, cwd: Path) -> str:
    return run([sys.executable, "-m", "dvc", *args], cwd)


def make_project(dst: Path, overrides: dict | None = None) -> Path:
    """Copy the pipeline definition, code and a mesh subset; init git + dvc; commit."""
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("dvc.yaml", ".dvcignore"):
        shutil.copy2(ROOT / name, dst / name)
    for pkg in ("lato2", "pipeline"):
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    raw = dst / "data" / "raw"
    raw.mkdir(parents=True)
    for name in E2E_MESHES:
        src = ROOT / "data" / "raw" / name
        shutil.copy2(src, raw / name)
        mtl = src.with_suffix(".mtl")
        if mtl.exists():
            shutil.copy2(mtl, raw / mtl.name)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params = deep_merge(params, deep_merge(E2E_PARAMS, overrides or {}))
    (dst / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    run(["git", "init", "-q"], dst)
    dvc("init", "-q", cwd=dst)
    run(["git", "add", "-A"], dst)
    run(["git", "commit", "-qm", "init"], dst)
    return dst


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }
