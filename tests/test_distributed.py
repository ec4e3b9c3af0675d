"""`--executor dask`: every shard as a task on a 2-worker LocalCluster, then the merge.

Byte-identical to the local run at any shard count; a worker killed mid-shard is retried (or,
without retries, the run fails naming the shard and leaves the old output as it was); partial
files never reach the merge; the CLI and `dvc repro` with the params knob.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

distributed = pytest.importorskip("distributed", reason='needs the dask extra: "lato2[dask]"')

from lato2.config import Params, parse_params  # noqa: E402
from lato2.config.executor import ExecutorConfig  # noqa: E402
from lato2.config.ingest import IngestConfig  # noqa: E402
from lato2.data.store_index import part_path  # noqa: E402
from lato2.data.store_write import sample_folders  # noqa: E402
from lato2.distributed.executor import (  # noqa: E402
    ShardError,
    local_cluster,
    run_shards,
    sweep_partials,
)
from lato2.distributed.ingest import ingest_on_cluster  # noqa: E402
from lato2.distributed.sample import sample_on_cluster  # noqa: E402
from lato2.mesh.ingest import ingest_folder, shard_manifest_name  # noqa: E402
from lato2.mesh.normalize import normalize  # noqa: E402
from lato2.mesh.obj import save_obj  # noqa: E402
from lato2.mesh.polymesh import PolyMesh  # noqa: E402
from tests.badmeshes import (  # noqa: E402
    CUBE_QUADS,
    CUBE_VERTS,
    write_bad_corpus,
    write_good_corpus,
)

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
LENIENT = IngestConfig(max_reject_fraction=1.0, workers=2)


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _params(**sample: object) -> Params:
    return parse_params(
        {
            "seed": 3,
            "sample": {"num_points": 256, "meshes_per_shard": 2, "workers": 1, **sample},
            "grid": {"fine_res": 64, "latent_res": 8},
            "split": {"val_fraction": 0.3, "test_fraction": 0.3},
        }
    )


def _dask(scheduler: str, shard_count: int | None) -> ExecutorConfig:
    return ExecutorConfig(kind="dask", scheduler=scheduler, shard_count=shard_count)


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    with local_cluster(2) as address:
        yield address


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Rejections of every kind, good meshes in several formats, and two real meshes."""
    src = tmp_path_factory.mktemp("corpus")
    write_bad_corpus(src)
    write_good_corpus(src)
    for name in ("quaternius_animals_red_fox.obj", "kenney_flag.glb"):
        shutil.copy2(RAW / name, src / name)
    return src


@pytest.fixture(scope="module")
def boxes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """24 warped boxes in the ingest folder format: many store shards for the sample tests."""
    folder = tmp_path_factory.mktemp("boxes")
    (folder / "meshes").mkdir()
    rng = np.random.default_rng(5)
    rows = []
    for i in range(24):
        v = (CUBE_VERTS - 0.5) * rng.uniform(0.5, 1.0, 3) + rng.normal(0, 0.05, CUBE_VERTS.shape)
        save_obj(
            folder / "meshes" / f"box{i:02d}.obj", normalize(PolyMesh.from_polygons(v, CUBE_QUADS))
        )
        rows.append(f"box{i:02d},box{i:02d}.obj,ok\n")
    (folder / "manifest.csv").write_text("id,source,status\n" + "".join(rows))
    return folder


# ------------------------------------------------------------------------------ byte identity
@pytest.mark.slow
def test_ingest_on_dask_is_byte_identical_to_local(
    corpus: Path, cluster: str, tmp_path: Path
) -> None:
    local = ingest_folder(corpus, tmp_path / "local", LENIENT)
    want = _tree(tmp_path / "local")
    assert any(k.startswith("meshes/") for k in want) and local["num_rejected"] > 0
    for n in (1, 2, 5):
        out = tmp_path / f"dask{n}"
        out.mkdir()
        (out / shard_manifest_name(0, 7)).write_text("stale\n")  # an old job array's part
        assert ingest_on_cluster(corpus, out, LENIENT, _dask(cluster, n)) == local
        assert _tree(out) == want, n


@pytest.mark.slow
def test_sample_on_dask_is_byte_identical_to_local(
    boxes: Path, cluster: str, tmp_path: Path
) -> None:
    srcs = [boxes]
    local = sample_folders(srcs, tmp_path / "local", _params())
    want = _tree(tmp_path / "local")
    for n in (1, 3, 20):  # 20 tasks for 12 store shards: some tasks have none
        out = tmp_path / f"dask{n}"
        shutil.copytree(tmp_path / "local", out)
        (out / "shards" / "00099").mkdir()  # stale: replaced as a whole, as locally
        assert sample_on_cluster(srcs, out, _params(), _dask(cluster, n)) == local
        assert _tree(out) == want, n
        assert not list(tmp_path.glob(f".dask{n}.*")), "staging folder left behind"


def test_shard_count_defaults_to_the_cluster_threads(cluster: str) -> None:
    assert run_shards(_pair, None, stage="t", scheduler=cluster, workers=2) == [(0, 2), (1, 2)]


def _pair(i: int, n: int) -> tuple[int, int]:
    return i, n


def _boom(i: int, n: int) -> int:
    if i == 1:
        raise ValueError("bad mesh folder")
    return i


def test_a_failing_shard_is_named(cluster: str) -> None:
    with pytest.raises(ShardError, match=r"^t shard 1 of 3 failed: ValueError: bad mesh folder"):
        run_shards(_boom, 3, stage="t", scheduler=cluster, workers=2)


def test_sweep_removes_only_hidden_partials(tmp_path: Path) -> None:
    (tmp_path / "a.obj").write_text("x")
    (tmp_path / ".a.obj.k3j2h1").mkdir()
    (tmp_path / ".a.obj.k3j2h1" / "a.obj").write_text("half")
    assert sweep_partials(tmp_path) == [".a.obj.k3j2h1"]
    assert [p.name for p in tmp_path.iterdir()] == ["a.obj"]


# ------------------------------------------------------------------------------ killed workers
def _kill_mid_shard(address: str, out: Path, run: Future) -> None:
    """Once the first store shard of task 0 is in the staging folder (so the task is running
    and has more to write), SIGKILL the worker that runs it. Asserts it was mid-shard."""
    with distributed.Client(address, set_as_default=False) as client:
        pids = client.run(os.getpid)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not run.done():
            staged = list(out.parent.glob(f".{out.name}.*/{out.name}"))
            if staged and (staged[0] / "shards" / "00000").is_dir():
                busy = {w: ks for w, ks in client.processing().items() if ks}
                worker = next(
                    (w for w, ks in busy.items() if any("shard-00000" in k for k in ks)), None
                )
                if worker is not None:
                    assert not part_path(staged[0], 0).exists(), "task 0 had already finished"
                    os.kill(pids[worker], signal.SIGKILL)
                    return
            time.sleep(0.005)
    pytest.fail("task 0 never seen running")


def _in_thread(fn: Callable[[], dict]) -> Future:
    pool = ThreadPoolExecutor(1)
    fut = pool.submit(fn)
    pool.shutdown(wait=False)
    return fut


@pytest.mark.slow
def test_worker_killed_mid_shard_is_retried(boxes: Path, cluster: str, tmp_path: Path) -> None:
    params = _params(num_points=2048, meshes_per_shard=1)
    local = sample_folders([boxes], tmp_path / "local", params)
    out = tmp_path / "dask"
    run = _in_thread(lambda: sample_on_cluster([boxes], out, params, _dask(cluster, 2)))
    _kill_mid_shard(cluster, out, run)
    assert run.result(timeout=300) == local  # the shard reran on a live worker
    assert _tree(out) == _tree(tmp_path / "local")
    assert not [p for p in out.rglob(".*")], "a partial file reached the store"


@pytest.mark.slow
def test_worker_killed_without_retries_names_the_shard(boxes: Path, tmp_path: Path) -> None:
    params = _params(num_points=2048, meshes_per_shard=1)
    out = tmp_path / "store"
    sample_folders([boxes], out, _params())  # the store a teammate already has
    before = _tree(out)
    with local_cluster(2, allowed_failures=0) as address:
        run = _in_thread(lambda: sample_on_cluster([boxes], out, params, _dask(address, 2)))
        _kill_mid_shard(address, out, run)
        with pytest.raises(ShardError, match=r"^sample shard 0 of 2 failed: its worker died"):
            run.result(timeout=300)
    assert _tree(out) == before  # the old store, untouched
    assert not list(tmp_path.glob(".store.*")), "staging folder left behind"


# ------------------------------------------------------------------------------ CLI
@pytest.mark.slow
def test_cli_executor_dask(corpus: Path, cluster: str, tmp_path: Path) -> None:
    from pipeline.cli import app

    params = tmp_path / "params.yaml"
    params.write_text("ingest:\n  max_reject_fraction: 1.0\n  workers: 1\n")
    runner = CliRunner()
    ingest_folder(corpus, tmp_path / "local", LENIENT)
    base = ["ingest", "--src", str(corpus), "--params", str(params)]
    dask = ["--executor", "dask", "--scheduler", cluster, "--shard-count", "3"]
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "d"), *dask])
    assert res.exit_code == 0, res.output
    assert "rejected" in res.output and _tree(tmp_path / "d") == _tree(tmp_path / "local")
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "x"), *dask, "--shard-index", "0"])
    assert res.exit_code == 2 and "--shard-index is for job arrays" in res.output
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "x"), "--scheduler", cluster])
    assert res.exit_code == 2 and "--scheduler needs --executor dask" in res.output

    # the params knob alone selects the executor (what `dvc repro` reads)
    sparams = tmp_path / "sparams.yaml"
    spec = {**_params().model_dump(mode="json"), "executor": {"kind": "dask", "scheduler": cluster}}
    sparams.write_text(yaml.safe_dump(spec))
    srcs = ["--src", str(tmp_path / "local")]
    sample_folders([tmp_path / "local"], tmp_path / "s_local", _params())
    res = runner.invoke(
        app, ["sample", *srcs, "--out", str(tmp_path / "s"), "--params", str(sparams)]
    )
    assert res.exit_code == 0, res.output
    assert _tree(tmp_path / "s") == _tree(tmp_path / "s_local")


def test_cli_unreachable_scheduler_is_one_line(corpus: Path, tmp_path: Path, monkeypatch) -> None:
    import socket

    import lato2.distributed.executor as ex
    from pipeline.cli import app

    monkeypatch.setattr(ex, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a free port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = CliRunner().invoke(
        app,
        [
            "ingest",
            "--src",
            str(corpus),
            "--out",
            str(tmp_path / "o"),
            "--executor",
            "dask",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
        ],
    )
    assert res.exit_code == 1, res.output
    assert f"cannot reach the dask scheduler at tcp://127.0.0.1:{port}" in res.output
    assert "Traceback" not in res.output


# ------------------------------------------------------------------------------ dvc repro
@pytest.mark.slow
def test_dvc_repro_on_dask_via_params_reruns_nothing_and_matches(tmp_path: Path) -> None:
    """`executor.kind: dask` in params.yaml: no stage is out of date for it, and a forced
    `dvc repro` of ingest and sample on dask records the same output hashes as local."""
    from tests.e2e_project import dvc, make_project

    proj = make_project(
        tmp_path / "proj",
        {"ingest": {"workers": 2}, "synth": {"count": 2}, "sample": {"workers": 2}},
    )
    dvc("repro", "ingest", "synth", "sample", cwd=proj)
    lock = (proj / "dvc.lock").read_bytes()
    params = yaml.safe_load((proj / "params.yaml").read_text())
    params["executor"] = {"kind": "dask", "scheduler": None, "shard_count": 3}
    (proj / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    assert "up to date" in dvc("status", "ingest", "synth", "sample", cwd=proj)
    for stage in ("ingest", "sample"):
        out = dvc("repro", "--force", "--single-item", stage, cwd=proj)
        assert (
            f"Running stage '{stage}'" in out
            and "shards on a local dask cluster (2 workers)" in out
        )
    assert (proj / "dvc.lock").read_bytes() == lock
    assert not list((proj / "build/ingest").glob("manifest.shard-*"))
