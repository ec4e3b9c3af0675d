"""A tiny project for stage tests: three real meshes of data/raw sampled at 32^3 / 8^3, and
tiny random-weight V-VAE / T-VAE models saved beside it (shared by the latent-cache and
T-Flow tests)."""

from __future__ import annotations

from pathlib import Path

import torch

from lato2.config import Params
from lato2.config.tvae import TVAEConfig
from lato2.data.store_write import sample_folders
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.nn.io import save_model
from lato2.tvae.model import TVAE
from lato2.vvae.model import VVAE

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
MESHES = ("oded_fish_control_mesh", "oded_spot_control_mesh", "quaternius_animals_red_fox")
VTINY = dict(
    point_width=16, enc_base_channels=16, enc_max_channels=32, width=32, heads=2,
    enc_depth=1, dec_depth=1, dec_base_channels=16, dec_max_channels=32, cross_heads=2,
    latent_channels=8,
)  # fmt: skip
TTINY = dict(width=32, heads=2, enc_depth=2, dec_depth=1, fourier_width=24, edge_hidden=16)
TINY_PARAMS = {
    "seed": 3,
    "sample": {"num_points": 512, "workers": 1, "meshes_per_shard": 2},
    "grid": {"fine_res": 32, "latent_res": 8},
    "split": {"val_fraction": 0.34, "test_fraction": 0.0, "salt": "a"},
    "vvae": VTINY,
    "tvae": {**TTINY, "latent_dim": 6},
}


def tiny_project(root: Path, params: Params, latent_std: float = 0.0) -> tuple[Path, Path, Path]:
    """``(store, vvae_dir, tvae_dir)`` under ``root``. With ``latent_std`` > 0 the models'
    latent projections are random (std) instead of their init, so the means carry content."""
    src = root / "src"
    (src / "meshes").mkdir(parents=True)
    for n in MESHES:
        save_obj(src / "meshes" / f"{n}.obj", normalize(load_obj(RAW / f"{n}.obj")))
    rows = "".join(f"{n},test,ok\n" for n in MESHES)
    (src / "manifest.csv").write_text("id,source,status\n" + rows)
    sample_folders([src], root / "store", params)
    torch.manual_seed(0)
    vvae = VVAE(params.vvae, params.grid.fine_res, params.grid.latent_res)
    tvae = TVAE(TVAEConfig(**TTINY, latent_dim=6))
    if latent_std:
        with torch.no_grad():
            for m in (vvae, tvae):
                m.to_latent.weight.normal_(std=latent_std)
    save_model(vvae, root / "vvae")
    save_model(tvae, root / "tvae")
    return root / "store", root / "vvae", root / "tvae"
