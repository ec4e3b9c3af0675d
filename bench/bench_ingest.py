"""Ingest throughput (meshes/s) against a reference measured in the same run.

The reference is a plain ``trimesh.load(path, force="mesh")`` of the same files, one after
the other, with no cleanup: the cost of just reading the meshes. The last line printed is
``ratio_vs_trimesh_load: X.XX`` = ingest meshes/s / trimesh-load meshes/s (1.00 would mean
that loading, cleaning, normalising and writing cost no more than trimesh's load alone).

    python bench/bench_ingest.py [--workers N] [--repeat R] [--folder DIR ...]

``--folder`` (repeatable) replaces the default input, the committed ``data/raw``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import trimesh

from lato2.config.ingest import IngestConfig
from lato2.mesh.ingest import discover, ingest_folder

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = [ROOT / "data" / "raw"]


def _time_ingest(src: Path, cfg: IngestConfig) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        summary = ingest_folder(src, out, cfg)
        return time.perf_counter() - t0, summary["num_ok"]


def _time_trimesh(src: Path, cfg: IngestConfig) -> float:
    files = [src / s for s in discover(src, cfg.extensions)]
    t0 = time.perf_counter()
    for f in files:
        trimesh.load(str(f), force="mesh")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1, help="ingest workers (reference: 1)")
    ap.add_argument("--repeat", type=int, default=3, help="best of R runs")
    ap.add_argument("--folder", type=Path, action="append", help="mesh folder (default data/raw)")
    args = ap.parse_args()
    cfg = IngestConfig(workers=args.workers, max_reject_fraction=1.0)
    total_ingest = total_ref = 0.0
    total_n = 0
    for src in args.folder or FOLDERS:
        if not src.is_dir():
            continue
        n = len(discover(src, cfg.extensions))
        _time_trimesh(src, cfg)  # warm the file cache and the imports for both
        t_ing, ok = min(_time_ingest(src, cfg) for _ in range(args.repeat))
        t_ref = min(_time_trimesh(src, cfg) for _ in range(args.repeat))
        print(
            f"{src}: {n} meshes ({ok} ok); ingest {n / t_ing:.2f} meshes/s "
            f"({t_ing:.2f} s, workers={args.workers}); trimesh.load {n / t_ref:.2f} meshes/s "
            f"({t_ref:.2f} s)"
        )
        total_ingest += t_ing
        total_ref += t_ref
        total_n += n
    if not total_n:
        raise SystemExit("no mesh folders found")
    print(f"ingest_meshes_per_s: {total_n / total_ingest:.2f}")
    print(f"trimesh_load_meshes_per_s: {total_n / total_ref:.2f}")
    print(f"ratio_vs_trimesh_load: {total_ref / total_ingest:.2f}")


if __name__ == "__main__":
    main()
