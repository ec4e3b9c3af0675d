"""The latent cache store: exact round trip over shards, train-only statistics, same inputs
same bytes, clear errors on a missing or damaged folder, absent T-VAE latents."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from lato2.data import LatentStoreError, open_latents, write_latents

CH, D = 6, 4


def _items(n: int = 7, seed: int = 0, empty_tvae: tuple[int, ...] = (3,)) -> list[dict]:
    """``n`` meshes with random latents; splits cycle train, train, val, test."""
    rng = np.random.default_rng(seed)
    splits = ["train", "train", "val", "test"]
    out = []
    for j in range(n):
        c, v = int(rng.integers(1, 40)), int(rng.integers(3, 30))
        scale = rng.uniform(0.5, 3.0, CH)  # channels of different scales, as a real latent
        out.append(
            {
                "id": f"mesh-{j:03d}",
                "split": splits[j % 4],
                "coords": rng.integers(0, 16, (c, 3)).astype(np.int64),
                "feats": (rng.normal(1.0, 1.0, (c, CH)) * scale).astype(np.float32),
                "tfeats": np.zeros((0, D), np.float32)
                if j in empty_tvae
                else rng.normal(-2.0, 0.5, (v, D)).astype(np.float32),
                "num_vertices": v,
            }
        )
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _train_moments(items: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    rows = np.concatenate([it[key] for it in items if it["split"] == "train"]).astype(np.float64)
    return rows.mean(0), rows.std(0)


def test_round_trip_over_several_shards(tmp_path: Path) -> None:
    items = _items(7)
    summary = write_latents(tmp_path / "lat", items, meshes_per_shard=3, extra_attrs={"a": 1})
    assert sorted(p.name for p in (tmp_path / "lat" / "shards").iterdir()) == [
        "00000",
        "00001",
        "00002",
    ]
    store = open_latents(tmp_path / "lat")
    assert len(store) == 7 and store.ids == [it["id"] for it in items]
    assert store.attrs == {"a": 1} and store.channels == {"vvae": CH, "tvae": D}
    for i, it in enumerate(items):
        got = store[i]
        assert got["id"] == it["id"] and got["split"] == it["split"]
        assert got["num_vertices"] == it["num_vertices"]
        assert got["coords"].dtype == np.int32 and np.array_equal(got["coords"], it["coords"])
        for key in ("feats", "tfeats"):
            assert got[key].dtype == np.float32 and got[key].shape == it[key].shape
            assert np.array_equal(got[key], it[key])
    assert store.indices("train").tolist() == [0, 1, 4, 5]
    assert store.indices("val").tolist() == [2, 6]
    assert store.position("mesh-005") == 5
    assert store.get(-1, keys=["coords"]).keys() == {"id", "split", "num_vertices", "coords"}
    assert summary["meshes"] == 7 and summary["split"] == {"train": 4, "val": 2, "test": 1}
    index = json.loads((tmp_path / "lat" / "index.json").read_text())
    assert index["meshes"]["mesh-004"] == {
        "has_tvae": True,
        "has_vvae": True,
        "local": 1,
        "num_cells": len(items[4]["coords"]),
        "num_vertices": items[4]["num_vertices"],
        "shard": 1,
        "split": "train",
    }
    with pytest.raises(IndexError):
        store[7]


def test_stats_come_from_train_meshes_only(tmp_path: Path) -> None:
    items = _items(8)
    write_latents(tmp_path / "a", items, meshes_per_shard=3)
    stats = open_latents(tmp_path / "a").stats
    for kind, key in (("vvae", "feats"), ("tvae", "tfeats")):
        mean, std = _train_moments(items, key)
        np.testing.assert_allclose(stats[f"{kind}_mean"], mean, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(stats[f"{kind}_std"], std, rtol=1e-10)
    assert stats["vvae_count"] == sum(len(it["feats"]) for it in items if it["split"] == "train")

    huge = [dict(it) for it in items]
    for it in huge:
        if it["split"] != "train":
            it["feats"] = it["feats"] * 1e6 + 1e6
            it["tfeats"] = it["tfeats"] * 1e6 - 1e6
    write_latents(tmp_path / "b", huge, meshes_per_shard=3)
    assert (tmp_path / "a" / "stats.json").read_bytes() == (
        tmp_path / "b" / "stats.json"
    ).read_bytes()
    # the same huge values in a train mesh do move the stats (the check above can fail)
    huge[0] = dict(huge[0], feats=huge[0]["feats"] * 1e6)
    write_latents(tmp_path / "c", huge, meshes_per_shard=3)
    moved = open_latents(tmp_path / "c").stats["vvae_std"]
    assert (moved > 100 * stats["vvae_std"]).all()


def test_normalize_round_trip_numpy_and_torch(tmp_path: Path) -> None:
    items = _items(8)
    write_latents(tmp_path / "lat", items, meshes_per_shard=4)
    store = open_latents(tmp_path / "lat")
    train = np.concatenate([store[i]["feats"] for i in store.indices("train")])
    z = store.normalize(train, "vvae")
    assert z.dtype == np.float32
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z.std(0), 1.0, atol=1e-5)
    np.testing.assert_allclose(store.denormalize(z, "vvae"), train, rtol=1e-5, atol=1e-5)
    t = torch.from_numpy(store[0]["tfeats"]).double()
    back = store.denormalize(store.normalize(t, "tvae"), "tvae")
    assert back.dtype == torch.float64 and torch.allclose(back, t)
    with pytest.raises(ValueError, match="channels"):
        store.normalize(train, "tvae")  # feats have CH channels, tvae stats D
    with pytest.raises(ValueError, match="unknown latent kind"):
        store.normalize(train, "xvae")  # type: ignore[arg-type]


def test_same_inputs_same_bytes(tmp_path: Path) -> None:
    write_latents(tmp_path / "a", _items(7), meshes_per_shard=2, extra_attrs={"ckpt": "x"})
    write_latents(tmp_path / "b", _items(7), meshes_per_shard=2, extra_attrs={"ckpt": "x"})
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert len(a) > 10 and a == b
    # rewriting in place replaces the folder atomically with the same bytes
    write_latents(tmp_path / "a", _items(7), meshes_per_shard=2, extra_attrs={"ckpt": "x"})
    assert _files(tmp_path / "a") == b
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]  # no temp dirs left
    write_latents(tmp_path / "c", _items(7, seed=1), meshes_per_shard=2, extra_attrs={"ckpt": "x"})
    assert _files(tmp_path / "c") != a


def _one_line_error(path: Path, match: str) -> None:
    with pytest.raises(LatentStoreError) as info:
        open_latents(path)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg and match in msg


def test_missing_or_damaged_folder_fails_clearly(tmp_path: Path) -> None:
    _one_line_error(tmp_path / "nowhere", "no such folder")
    (tmp_path / "empty").mkdir()
    _one_line_error(tmp_path / "empty", "index.json")
    good = tmp_path / "good"
    write_latents(good, _items(5), meshes_per_shard=2)

    def broken(name: str) -> Path:
        dst = tmp_path / name
        shutil.copytree(good, dst)
        return dst

    p = broken("garbage_index")
    (p / "index.json").write_text("{not json")
    _one_line_error(p, "not valid JSON")
    p = broken("no_stats")
    (p / "stats.json").unlink()
    _one_line_error(p, "stats.json")
    p = broken("short_stats")
    stats = json.loads((p / "stats.json").read_text())
    stats["vvae_mean"] = stats["vvae_mean"][:-1]
    (p / "stats.json").write_text(json.dumps(stats))
    _one_line_error(p, "vvae_mean")
    p = broken("no_shard")
    shutil.rmtree(p / "shards" / "00001")
    _one_line_error(p, "shard 00001")
    p = broken("foreign")
    index = json.loads((p / "index.json").read_text())
    (p / "index.json").write_text(json.dumps({**index, "format": "lato2-samples/1"}))
    _one_line_error(p, "format")
    p = broken("damaged_array")
    shutil.rmtree(p / "shards" / "00000" / "offsets")
    store = open_latents(p)  # the tables are fine; the shard fails when read
    with pytest.raises(LatentStoreError, match="unreadable latent shard"):
        store[0]
    assert open_latents(good)[0]["id"] == "mesh-000"


def test_empty_tfeats_are_recorded_and_skipped_by_the_stats(tmp_path: Path) -> None:
    items = _items(6, empty_tvae=(0, 3))
    write_latents(tmp_path / "lat", items, meshes_per_shard=4)
    store = open_latents(tmp_path / "lat")
    got = store[0]
    assert got["tfeats"].shape == (0, D) and got["tfeats"].dtype == np.float32
    assert got["num_vertices"] == items[0]["num_vertices"] > 0
    assert not store.entry(0)["has_tvae"] and store.entry(0)["has_vvae"]
    assert store.indices("train").tolist() == [0, 1, 4, 5]
    assert store.indices("train", require=("tvae",)).tolist() == [1, 4, 5]
    mean, _ = _train_moments(items, "tfeats")
    np.testing.assert_allclose(store.stats["tvae_mean"], mean, rtol=1e-10)
    assert np.array_equal(store[1]["tfeats"], items[1]["tfeats"])  # neighbours unaffected

    # no mesh with a T-VAE latent at all: identity stats, and still a valid store
    none = _items(3, empty_tvae=(0, 1, 2))
    summary = write_latents(tmp_path / "none", none, meshes_per_shard=2)
    s = open_latents(tmp_path / "none").stats
    assert s["tvae_count"] == 0 and summary["missing_tvae"] == 3
    assert s["tvae_mean"].tolist() == [0.0] * D and s["tvae_std"].tolist() == [1.0] * D


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"id": "mesh-000"}, "strictly increasing"),
        ({"feats": np.zeros((2, CH + 1), np.float32)}, "feats has shape"),
        ({"tfeats": np.full((3, D), np.nan, np.float32)}, "finite"),
        ({"tfeats": np.zeros((2, D), np.float32), "num_vertices": 5}, "2 rows for 5 vertices"),
        ({"split": "holdout"}, "split"),
        ({"coords": np.zeros((4, 3), np.float32)}, "coords"),
    ],
)
def test_bad_items_are_refused_and_leave_nothing(
    tmp_path: Path, change: dict[str, Any], match: str
) -> None:
    items = _items(3)
    items[1] = {**items[1], **change}
    if "coords" not in change and "feats" in change:
        items[1]["coords"] = np.zeros((2, 3), np.int32)
    with pytest.raises(ValueError, match=match):
        write_latents(tmp_path / "lat", items, meshes_per_shard=2)
    assert list(tmp_path.iterdir()) == []  # the temporary build was removed
    with pytest.raises(ValueError, match="no latents"):
        write_latents(tmp_path / "lat", [], meshes_per_shard=2)
