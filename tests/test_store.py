"""The sample store: same seed same bytes (1 or 2 workers, sharded + merged), reader round
trip, rejections, split determinism, Dataset/collate, and the CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.config.split import SplitConfig
from lato2.data import open_store
from lato2.data.dataset import MeshDataset, collate
from lato2.data.record import ARRAYS, process_mesh
from lato2.data.sources import list_sources
from lato2.data.split import split_of
from lato2.data.store_index import METRIC_KEYS, merge_store
from lato2.data.store_write import sample_folders
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.mesh.polymesh import PolyMesh
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS

# committed meshes (data/raw/README.md): no machine-specific path
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"


def _params(**sample) -> Params:
    return parse_params(
        {
            "seed": 7,
            "sample": {"num_points": 256, "meshes_per_shard": 2, "workers": 1, **sample},
            "grid": {"fine_res": 64, "latent_res": 8},
            "split": {"val_fraction": 0.3, "test_fraction": 0.3},
        }
    )


def _write_folder(folder: Path, meshes: dict[str, PolyMesh], extra_rows: str = "") -> Path:
    (folder / "meshes").mkdir(parents=True)
    for name, mesh in meshes.items():
        save_obj(folder / "meshes" / f"{name}.obj", mesh)
    rows = "".join(f"{name},test,ok\n" for name in meshes)
    (folder / "manifest.csv").write_text("id,source,status\n" + rows + extra_rows)
    return folder


@pytest.fixture(scope="module")
def srcs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("src")
    cube = PolyMesh.from_polygons((CUBE_VERTS - 0.5) * 0.8, CUBE_QUADS)
    flat = PolyMesh.from_polygons([[-0.4, 0, 0], [0.4, 0, 0], [0.0, 0, 0]], [[0, 1, 2]])
    real = {
        n: normalize(load_obj(RAW / f"{n}.obj"))
        for n in ("oded_fish_control_mesh", "oded_spot_control_mesh", "quaternius_animals_red_fox")
    }
    a = _write_folder(root / "a", {"cube": cube, "flat": flat, **real}, "gone,test,failed\n")
    b = _write_folder(
        root / "b", {"b_cube": normalize(cube), "z_fish": real["oded_fish_control_mesh"]}
    )
    return [a, b]


def _files(store: Path) -> dict[str, bytes]:
    return {
        p.relative_to(store).as_posix(): p.read_bytes()
        for p in sorted(store.rglob("*"))
        if p.is_file() and not p.name.startswith("index.part-")
    }


@pytest.fixture(scope="module")
def store(srcs: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("store") / "samples"
    summary = sample_folders(srcs, out, _params())
    assert summary is not None and summary["num_meshes"] == 6 and summary["num_rejected"] == 1
    return out


def test_same_seed_same_bytes_with_any_worker_count(srcs, store, tmp_path: Path) -> None:
    again = tmp_path / "again"
    sample_folders(srcs, again, _params(workers=2))
    assert _files(again) == _files(store)
    other = tmp_path / "other"
    sample_folders(srcs, other, _params().model_copy(update={"seed": 8}))
    assert _files(other)["shards/00000/points/c/0/0"] != _files(store)["shards/00000/points/c/0/0"]


def test_sharded_jobs_plus_merge_equal_the_unsharded_store(srcs, store, tmp_path: Path) -> None:
    out = tmp_path / "sharded"
    for i in (1, 0):
        assert sample_folders(srcs, out, _params(), shard=(i, 2)) is None
    assert sorted(p.name for p in out.glob("index.part-*")) == [
        "index.part-00000.json",
        "index.part-00001.json",
    ]
    merge_store(out)
    assert _files(out) == _files(store)


def test_merge_refuses_an_incomplete_or_stale_set(srcs, tmp_path: Path) -> None:
    out = tmp_path / "partial"
    sample_folders(srcs, out, _params(), shard=(0, 2))
    with pytest.raises(ValueError, match="missing job"):
        merge_store(out)
    sample_folders(srcs, out, _params(num_points=128), shard=(1, 2))
    with pytest.raises(ValueError, match="disagree on 'params'"):
        merge_store(out)
    with pytest.raises(FileNotFoundError, match="index.part"):
        merge_store(tmp_path / "nothing")


def test_reader_round_trip(srcs, store) -> None:
    ds = open_store(store)
    params = _params()
    items = [m for m in list_sources(srcs) if m.id != "flat"]
    assert len(ds) == len(items) and ds.ids == [m.id for m in items]
    for i, item in enumerate(items):
        got = ds[i]
        rec = process_mesh(item, params)
        assert got["id"] == item.id and got["split"] == split_of(item.id, params.split)
        for name, (dtype, row) in ARRAYS.items():
            assert got[name].dtype == np.dtype(dtype) and got[name].shape[1:] == row
            assert np.array_equal(got[name], rec.arrays[name]), name
        assert int(got["num_vertices"]) == len(got["vertices"])
        assert got["edges"].max() < len(got["vertices"])
        assert (got["edges"][:, 0] < got["edges"][:, 1]).all()
        assert np.bincount(got["mode"]).tolist() == [64] * 4
    assert sorted(np.concatenate([ds.indices(s) for s in ("train", "val", "test")])) == list(
        range(len(ds))
    )
    with pytest.raises(IndexError):
        ds[len(ds)]
    with pytest.raises(KeyError, match="unknown store array"):
        ds.get(0, keys=["colour"])


def test_coarse_cells_are_exactly_those_of_vertices_and_points(store) -> None:
    mesh = open_store(store)[0]
    res = 8
    pts = np.concatenate([mesh["vertices"], mesh["points"]]).astype(np.float64)
    ij = np.clip(np.floor((pts + 0.5) * res), 0, res - 1).astype(int)
    expect = sorted({tuple(c) for c in ij.tolist()})
    assert [tuple(c) for c in mesh["coarse_coords"].tolist()] == expect


def test_subsample_is_deterministic_and_a_subset(store) -> None:
    ds = open_store(store)
    full = ds[1]
    a, b = ds.get(1, num_points=100), ds.get(1, num_points=100)
    c = ds.get(1, num_points=100, seed=1)
    assert np.array_equal(a["points"], b["points"]) and not np.array_equal(a["points"], c["points"])
    rows = {tuple(r) for r in full["points"].tolist()}
    assert len(a["points"]) == 100 and all(tuple(r) in rows for r in a["points"].tolist())
    assert np.array_equal(a["vertices"], full["vertices"])
    with pytest.raises(ValueError, match="num_points"):
        ds.get(1, num_points=10_000)


def test_manifest_records_rejections_with_a_reason(store, srcs) -> None:
    rows = {r["id"]: r for r in csv.DictReader((store / "manifest.csv").open())}
    ok_rows = [r for r in rows.values() if r["status"] == "ok"]
    assert rows["flat"]["status"] == "rejected" and "zero surface area" in rows["flat"]["reason"]
    assert "gone" not in rows  # not ok in its source manifest: never read
    assert rows["cube"]["status"] == "ok" and rows["cube"]["num_vertices"] == "8"
    spot = rows["oded_spot_control_mesh"]
    assert int(spot["num_collisions"]) > 0 and int(spot["num_input_vertices"]) > int(
        spot["num_vertices"]
    )
    index = json.loads((store / "index.json").read_text())
    assert "flat" not in index["meshes"] and "workers" not in index["params"]["sample"]
    summary = json.loads((store / "summary.json").read_text())
    assert summary["num_points"] == 6 * 256 and sum(summary["split"].values()) == 6
    # the DVC metrics hold headline counts only (`dvc metrics show` fits a terminal) ...
    assert list(summary) == sorted(METRIC_KEYS) and _leaves(summary) <= 12
    # ... and report.json the rest
    report = json.loads((store / "report.json").read_text())
    assert summary == {k: report[k] for k in METRIC_KEYS}
    assert report["rejected"] == {"mesh has zero surface area": 1}
    assert report["folders"] == {srcs[0].as_posix(): 4, srcs[1].as_posix(): 2}
    assert report["totals"]["num_points"] == 6 * 256
    assert report["totals"]["num_vertices"] == sum(int(r["num_vertices"]) for r in ok_rows)
    assert report["means"]["num_collisions"] == summary["mean_collisions"]


def _leaves(d: dict) -> int:
    """The number of columns `dvc metrics show` makes of ``d`` (nested keys flattened)."""
    return sum(_leaves(v) if isinstance(v, dict) else 1 for v in d.values())


def test_split_depends_on_the_id_only() -> None:
    cfg = SplitConfig(val_fraction=0.1, test_fraction=0.2)
    ids = [f"mesh_{i}" for i in range(4000)]
    splits = [split_of(i, cfg) for i in ids]
    assert splits == [split_of(i, cfg) for i in ids]
    frac = {s: splits.count(s) / len(ids) for s in ("train", "val", "test")}
    assert abs(frac["val"] - 0.1) < 0.02 and abs(frac["test"] - 0.2) < 0.02
    salted = [split_of(i, SplitConfig(val_fraction=0.1, test_fraction=0.2, salt="x")) for i in ids]
    assert salted != splits


def test_duplicate_ids_and_missing_folders_fail_clearly(srcs, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="duplicate mesh id 'cube'"):
        list_sources([srcs[0], srcs[0]])
    with pytest.raises(FileNotFoundError, match="no manifest.csv"):
        list_sources([tmp_path / "absent"])


def test_dataset_and_collate(store) -> None:
    ds = MeshDataset(store, keys=["points", "vdf", "vertices", "edges"], num_points=32)
    assert len(ds) == 6
    items = [ds[0], ds[1]]
    assert isinstance(items[0]["points"], torch.Tensor) and items[0]["points"].shape == (32, 3)
    batch = collate(items)
    nv = [len(it["vertices"]) for it in items]
    assert batch["points"].shape == (64, 3) and batch["vdf"].shape == (64, 9)
    assert batch["points_batch"].tolist() == [0] * 32 + [1] * 32
    assert batch["vertices"].shape == (sum(nv), 3) and batch["num_vertices"].tolist() == nv
    ne0 = len(items[0]["edges"])
    assert torch.equal(batch["edges"][:ne0], items[0]["edges"].long())
    assert torch.equal(batch["edges"][ne0:], items[1]["edges"].long() + nv[0])
    assert batch["edges_batch"].bincount().tolist() == [ne0, len(items[1]["edges"])]
    assert batch["id"] == [items[0]["id"], items[1]["id"]]
    split = MeshDataset(store, split="train")
    assert len(split) == len(open_store(store).indices("train"))


def test_cli_sample_and_merge(srcs, store, tmp_path: Path) -> None:
    from pipeline.cli import app

    params = tmp_path / "params.yaml"
    params.write_text(json.dumps(_params().model_dump(mode="json")))
    out = tmp_path / "cli"
    args = [
        "--src",
        str(srcs[0]),
        "--src",
        str(srcs[1]),
        "--out",
        str(out),
        "--params",
        str(params),
    ]
    runner = CliRunner()
    for i in range(2):
        res = runner.invoke(app, ["sample", *args, "--shard-index", str(i), "--shard-count", "2"])
        assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["sample-merge", "--out", str(out)])
    assert res.exit_code == 0 and "6 meshes (1 rejected)" in res.output
    assert _files(out) == _files(store)
    bad = runner.invoke(
        app,
        [
            "sample",
            "--src",
            str(tmp_path / "nope"),
            "--out",
            str(out / "x"),
            "--params",
            str(params),
        ],
    )
    assert bad.exit_code != 0
