"""Shard throughput of ``ingest`` and ``sample`` on Dask (1 and 2 workers) against ``local``.

Inputs: the repo's ``data/raw`` meshes (ingested once, then sampled with the repo's
params.yaml, except ``sample.meshes_per_shard``, set to 4 so that the store has several shards
to spread over workers). For each worker count W, in the same run and interleaved:

- ``local``: the stage in this process with ``<stage>.workers = W`` (the reference);
- ``dask cold``: ``--executor dask`` as a command runs it, starting its own LocalCluster of W
  workers (worker start-up and imports included);
- ``dask warm``: the same on an already running cluster of W workers (``--scheduler``).

Each figure is the best of ``--repeat`` runs. Outputs are checked byte-identical to local's.
The last line is ``ratio_dask_warm_vs_local_2w_sample: X`` (meshes/s of dask warm / local at
2 workers, for sample); every ratio is printed above it.

    python bench/bench_shards.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from lato2.config import Params, load_params
from lato2.config.executor import ExecutorConfig
from lato2.data.store_write import sample_folders
from lato2.distributed.executor import local_cluster
from lato2.distributed.ingest import ingest_on_cluster
from lato2.distributed.sample import sample_on_cluster
from lato2.mesh.ingest import discover, ingest_folder

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "data" / "raw"


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _with_workers(p: Params, w: int) -> Params:
    return p.model_copy(
        update={
            "ingest": p.ingest.model_copy(update={"workers": w}),
            "sample": p.sample.model_copy(update={"workers": w, "meshes_per_shard": 4}),
        }
    )


def _timed(fn: Callable[[Path], object], work: Path, ref: dict[str, bytes] | None) -> float:
    out = work / "out"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    fn(out)
    dt = time.perf_counter() - t0
    if ref is not None and _tree(out) != ref:
        raise SystemExit("output differs from the local run's")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    base = load_params(ROOT / "params.yaml")
    n_meshes = len(discover(RAW, base.ingest.extensions))
    work = Path(tempfile.mkdtemp(prefix="bench_shards."))
    try:
        src = work / "ingested"
        ingest_folder(RAW, src, base.ingest)
        refs = {}
        for stage in ("ingest", "sample"):
            d = work / f"ref_{stage}"
            if stage == "ingest":
                ingest_folder(RAW, d, base.ingest)
            else:
                sample_folders([src], d, _with_workers(base, 1))
            refs[stage] = _tree(d)
        best: dict[tuple[str, int, str], float] = {}
        cold = ExecutorConfig(kind="dask")  # each call starts its own LocalCluster
        for w in (1, 2):
            p = _with_workers(base, w)
            with local_cluster(w) as address:
                warm = ExecutorConfig(kind="dask", scheduler=address)
                runs: dict[tuple[str, str], Callable[[Path], object]] = {
                    ("ingest", "local"): lambda o, p=p: ingest_folder(RAW, o, p.ingest),
                    ("ingest", "dask cold"): lambda o, p=p: ingest_on_cluster(
                        RAW, o, p.ingest, cold
                    ),
                    ("ingest", "dask warm"): lambda o, p=p, x=warm: ingest_on_cluster(
                        RAW, o, p.ingest, x
                    ),
                    ("sample", "local"): lambda o, p=p: sample_folders([src], o, p),
                    ("sample", "dask cold"): lambda o, p=p: sample_on_cluster([src], o, p, cold),
                    ("sample", "dask warm"): lambda o, p=p, x=warm: sample_on_cluster(
                        [src], o, p, x
                    ),
                }
                for _ in range(args.repeat):  # interleaved, so load swings hit every variant
                    for (stage, how), fn in runs.items():
                        dt = _timed(fn, work, refs[stage])
                        key = (stage, w, how)
                        best[key] = min(best.get(key, float("inf")), dt)
        print(f"{n_meshes} meshes of data/raw; best of {args.repeat}; meshes/s (seconds)")
        print(f"{'stage':8s} {'workers':>7s} {'local':>16s} {'dask cold':>16s} {'dask warm':>16s}")
        for stage in ("ingest", "sample"):
            for w in (1, 2):
                cells = [
                    f"{n_meshes / best[(stage, w, h)]:7.2f} ({best[(stage, w, h)]:5.2f})"
                    for h in ("local", "dask cold", "dask warm")
                ]
                print(f"{stage:8s} {w:7d} " + " ".join(f"{c:>16s}" for c in cells))
        for stage in ("ingest", "sample"):
            for w in (1, 2):
                for how in ("cold", "warm"):
                    if (stage, w, how) == ("sample", 2, "warm"):
                        continue  # the last line
                    ratio = best[(stage, w, "local")] / best[(stage, w, f"dask {how}")]
                    print(f"ratio_dask_{how}_vs_local_{w}w_{stage}: {ratio:.2f}")
        scale = best[("sample", 1, "dask warm")] / best[("sample", 2, "dask warm")]
        print(f"dask_warm_2w_vs_1w_sample: {scale:.2f}")
        ratio = best[("sample", 2, "local")] / best[("sample", 2, "dask warm")]
        print(f"ratio_dask_warm_vs_local_2w_sample: {ratio:.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
