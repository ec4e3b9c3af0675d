"""`lato2 cache-latents`: both VAEs' posterior means per stored mesh, exactly and reproducibly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tiny import TINY_PARAMS, tiny_project
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.data import open_latents
from lato2.data.cells import point_cells
from lato2.data.dataset import as_tensors, collate
from lato2.data.store import open_store
from lato2.latents.stage import cache_latents
from lato2.tvae.batch import collate_meshes
from lato2.vvae.batch import TRAIN_KEYS, model_inputs
from pipeline.cli import app


def _params() -> Params:
    return parse_params({**TINY_PARAMS, "latents": {"meshes_per_shard": 2}})


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    # random, non-zero latent projections: the cached means carry content
    return tiny_project(tmp_path_factory.mktemp("latents"), _params(), latent_std=0.3)


def test_cache_holds_each_meshs_posterior_means(
    setup: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    store_path, vdir, tdir = setup
    summary = cache_latents(store_path, vdir, tdir, tmp_path / "lat", _params())
    store, lat = open_store(store_path), open_latents(tmp_path / "lat")
    assert summary["meshes"] == len(store) == len(lat) and lat.ids == store.ids
    splits = {store.split(i) for i in range(len(store))}
    assert splits == {"train", "val"}, splits  # the stats must be able to leave val out
    from lato2.nn.io import load_model

    vvae, tvae = load_model(vdir).eval(), load_model(tdir).eval()
    # reference: both meshes of a two-mesh batch at once (the cache encodes one at a time),
    # on the cells of the stored points (latents.vvae_support: points), not coarse_coords
    items = [store.get(i, keys=TRAIN_KEYS) for i in range(2)]
    for it in items:
        it["coarse_coords"] = point_cells(it["points"], 8)
    kwargs, _ = model_inputs(collate([as_tensors(it) for it in items]), 32)
    with torch.no_grad():
        mu = vvae.encode(**kwargs).mu
        topo = collate_meshes([(store[i]["vertices"], store[i]["edges"]) for i in range(2)])
        tmu, _ = tvae.encode(topo)
    for i in range(2):
        got = lat[i]
        rows = mu.coords[:, 0] == i
        ref = {
            tuple(c): f
            for c, f in zip(mu.coords[rows, 1:].tolist(), mu.feats[rows].numpy(), strict=True)
        }
        assert {tuple(c) for c in got["coords"].tolist()} == set(ref)
        assert {tuple(c) for c in point_cells(store[i]["points"], 8).tolist()} == set(ref)
        # no cell that only a ground-truth vertex reaches
        assert set(ref) <= {tuple(c) for c in store[i]["coarse_coords"].tolist()}
        assert np.allclose(
            got["feats"], np.stack([ref[tuple(c)] for c in got["coords"].tolist()]), atol=1e-5
        )
        n = int(store[i]["num_vertices"])
        assert got["tfeats"].shape == (n, 6)
        assert np.allclose(got["tfeats"], tmu[i, :n].numpy(), atol=1e-5)
    train = [i for i in range(len(store)) if store.split(i) == "train"]
    feats = np.concatenate([lat[i]["feats"] for i in train])
    assert np.allclose(lat.stats["vvae_mean"], feats.mean(0), atol=1e-5)
    tf = np.concatenate([lat[i]["tfeats"] for i in train])
    assert np.allclose(lat.stats["tvae_std"], tf.std(0), rtol=1e-3, atol=1e-6)


def test_cache_is_byte_identical_on_rerun_and_the_cli_runs(
    setup: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    store_path, vdir, tdir = setup
    cache_latents(store_path, vdir, tdir, tmp_path / "a", _params())
    params_file = tmp_path / "params.yaml"
    import yaml

    params_file.write_text(yaml.safe_dump(_params().model_dump(mode="json")))
    args = ["cache-latents", "--store", str(store_path), "--vvae", str(vdir), "--tvae", str(tdir)]
    run = CliRunner().invoke(
        app, [*args, "--out", str(tmp_path / "b"), "--params", str(params_file)]
    )
    assert run.exit_code == 0, run.output
    assert "cache-latents: 3 meshes" in run.output
    files = sorted(
        p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file()
    )
    assert files and files == sorted(
        p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file()
    )
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    bad_args = [*args[:4], str(tmp_path / "nothing"), *args[5:]]
    out_c = ["--out", str(tmp_path / "c"), "--params", str(params_file)]
    bad = CliRunner().invoke(app, [*bad_args, *out_c])
    assert bad.exit_code == 1 and "model file not found" in bad.output
    assert not (tmp_path / "c").exists()  # nothing written on an error
