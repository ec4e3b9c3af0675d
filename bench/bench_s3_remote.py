"""``dvc push`` / ``dvc pull`` time of the default DAG's artifacts to a local S3 server.

The S3 API is moto's server on 127.0.0.1 (``tests/s3server.py``, signed requests). The
reference, measured in the same run, is a plain local-folder remote (``dvc remote add -d
shared /mnt/nfs/...``), so the ratio is the cost of the S3 protocol itself, not of the disk.

The artifacts come from a ``git clone`` of this repo's HEAD in a temporary folder, where
``dvc repro`` builds the default DAG. The training stages run ``--train-steps`` steps
(default 2): their outputs (weights, checkpoints with optimizer state, curves) have the
default run's file count and sizes, without its 22 minutes. Each pull goes into a fresh clone
and is checked byte-identical. The last line is ``ratio_s3_vs_local_folder: X`` (push + pull
time to S3 / to the folder).

    python bench/bench_s3_remote.py [--train-steps 2] [--repeat 1] [--stages ingest synth sample]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.e2e_project import env as base_env  # noqa: E402
from tests.s3server import S3Server  # noqa: E402

BUCKET = "lato2-bench"


def _env() -> dict[str, str]:
    e = base_env()
    for name in ("AWS_PROFILE", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN"):
        e.pop(name, None)
    e.update(AWS_CONFIG_FILE="/nonexistent", AWS_SHARED_CREDENTIALS_FILE="/nonexistent")
    return e


def sh(args: list[str], cwd: Path) -> str:
    res = subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True)
    if res.returncode:
        raise SystemExit(f"{args} failed:\n{res.stdout}\n{res.stderr}")
    return res.stdout + res.stderr


def dvc(*args: str, cwd: Path) -> str:
    return sh([sys.executable, "-m", "dvc", *args], cwd)


def _timed_dvc(*args: str, cwd: Path) -> float:
    t0 = time.perf_counter()
    dvc(*args, cwd=cwd)
    return time.perf_counter() - t0


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _objects(repo: Path) -> set[str]:
    cache = repo / ".dvc" / "cache" / "files"
    return {p.relative_to(cache).as_posix() for p in cache.rglob("*") if p.is_file()}


def build(work: Path, train_steps: int, stages: list[str]) -> Path:
    proj = work / "proj"
    sh(["git", "clone", "-q", str(ROOT), str(proj)], work)
    params = yaml.safe_load((proj / "params.yaml").read_text())
    for model in ("vvae", "tvae"):
        params[model]["train"]["max_steps"] = train_steps
        params[model]["train"]["checkpoint_every"] = train_steps
        params[model]["train"]["warmup_steps"] = 0
    (proj / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    t0 = time.perf_counter()
    dvc("repro", *stages, cwd=proj)
    print(
        f"dvc repro {' '.join(stages) or '(all stages)'}: {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    sh(["git", "add", "-A"], proj)
    sh(["git", "commit", "-qm", "bench repro"], proj)
    return proj


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train-steps", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--stages", nargs="*", default=[], help="default: the whole DAG")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_s3."))
    try:
        proj = build(work, args.train_steps, args.stages)
        cache = proj / ".dvc" / "cache" / "files"
        objs = _objects(proj)
        mb = sum((cache / o).stat().st_size for o in objs) / 2**20
        print(f"artifacts: {len(objs)} cache objects, {mb:.1f} MiB", flush=True)
        want = _tree(proj / "build")
        times: dict[str, list[float]] = {
            k: [] for k in ("folder push", "folder pull", "s3 push", "s3 pull")
        }
        with S3Server() as s3:
            key, secret = s3.enable_auth()
            s3.client().create_bucket(Bucket=BUCKET)
            for r in range(args.repeat):  # interleaved: folder, then S3, each on a fresh remote
                folder = work / f"remote{r}"
                dvc("remote", "add", "--local", "-f", f"folder{r}", str(folder), cwd=proj)
                dvc("remote", "add", "--local", "-f", f"s3{r}", f"s3://{BUCKET}/run{r}", cwd=proj)
                for opt, val in (
                    ("endpointurl", s3.endpoint),
                    ("access_key_id", key),
                    ("secret_access_key", secret),
                ):
                    dvc("remote", "modify", "--local", f"s3{r}", opt, val, cwd=proj)
                for kind in ("folder", "s3"):
                    times[f"{kind} push"].append(
                        _timed_dvc("push", "-r", f"{kind}{r}", *args.stages, cwd=proj)
                    )
                    clone = work / f"clone_{kind}{r}"
                    sh(["git", "clone", "-q", str(proj), str(clone)], work)
                    shutil.copy2(proj / ".dvc" / "config.local", clone / ".dvc" / "config.local")
                    times[f"{kind} pull"].append(
                        _timed_dvc("pull", "-r", f"{kind}{r}", *args.stages, cwd=clone)
                    )
                    got = _tree(clone / "build")  # the builder's build/ also holds untracked files
                    bad = sorted(k for k, v in got.items() if want.get(k) != v)
                    if bad or _objects(clone) != _objects(proj):  # checkpoints/, live/: not cached
                        raise SystemExit(f"{kind} pull is not byte-identical: {bad[:5]}")
                    shutil.rmtree(clone)
            s3.disable_auth()
        best = {k: min(v) for k, v in times.items()}
        for k, v in best.items():
            print(f"{k:12s} {v:7.2f} s  ({mb / v:6.1f} MiB/s)")
        for op in ("push", "pull"):
            print(f"ratio_s3_vs_local_folder_{op}: {best[f's3 {op}'] / best[f'folder {op}']:.2f}")
        total = (best["s3 push"] + best["s3 pull"]) / (best["folder push"] + best["folder pull"])
        print(f"ratio_s3_vs_local_folder: {total:.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    os.environ.setdefault("DVC_NO_ANALYTICS", "1")
    main()
