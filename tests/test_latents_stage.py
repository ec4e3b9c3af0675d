"""`lato2 cache-latents`: both VAEs' posterior means per stored mesh, exactly and reproducibly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.config.tvae import TVAEConfig
from lato2.config.vvae import VVAEConfig
from lato2.data import open_latents
from lato2.data.dataset import as_tensors, collate
from lato2.data.store import open_store
from lato2.data.store_write import sample_folders
from lato2.latents.stage import cache_latents
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.nn.io import save_model
from lato2.tvae.batch import collate_meshes
from lato2.tvae.model import TVAE
from lato2.vvae.batch import TRAIN_KEYS, model_inputs
from lato2.vvae.model import VVAE
from pipeline.cli import app

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
MESHES = ("oded_fish_control_mesh", "oded_spot_control_mesh", "quaternius_animals_red_fox")
VTINY = dict(
    point_width=16, enc_base_channels=16, enc_max_channels=32, width=32, heads=2,
    enc_depth=1, dec_depth=1, dec_base_channels=16, dec_max_channels=32, cross_heads=2,
    latent_channels=8,
)  # fmt: skip
TTINY = dict(width=32, heads=2, enc_depth=2, dec_depth=1, fourier_width=24, edge_hidden=16)


def _params() -> Params:
    return parse_params(
        {
            "seed": 3,
            "sample": {"num_points": 512, "workers": 1, "meshes_per_shard": 2},
            "grid": {"fine_res": 32, "latent_res": 8},
            "split": {"val_fraction": 0.34, "test_fraction": 0.0, "salt": "a"},
            "vvae": VTINY,
            "tvae": {**TTINY, "latent_dim": 6},
            "latents": {"meshes_per_shard": 2},
        }
    )


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("latents")
    src = root / "src"
    (src / "meshes").mkdir(parents=True)
    for n in MESHES:
        save_obj(src / "meshes" / f"{n}.obj", normalize(load_obj(RAW / f"{n}.obj")))
    (src / "manifest.csv").write_text(
        "id,source,status\n" + "".join(f"{n},test,ok\n" for n in MESHES)
    )
    p = _params()
    sample_folders([src], root / "store", p)
    torch.manual_seed(0)
    vvae = VVAE(VVAEConfig(**VTINY), 32, 8)
    tvae = TVAE(TVAEConfig(**TTINY, latent_dim=6))
    with torch.no_grad():  # random, non-zero latent projections: the means carry content
        for m in (vvae, tvae):
            m.to_latent.weight.normal_(std=0.3)
    save_model(vvae, root / "vvae")
    save_model(tvae, root / "tvae")
    return root / "store", root / "vvae", root / "tvae"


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
    # reference: both meshes of a two-mesh batch at once (the cache encodes one at a time)
    items = [store.get(i, keys=TRAIN_KEYS) for i in range(2)]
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
        assert {tuple(c) for c in store[i]["coarse_coords"].tolist()} == set(ref)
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
