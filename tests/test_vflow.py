"""V-Flow: structure S, padded sparse layout, condition encoder, the velocity network's
masks / equivariance / count and condition paths, CFG, sampler determinism, an overfit of one
mesh's latent, the paper-profile path, and params defaults."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lato2.config.generate import GenerateConfig
from lato2.config.vflow import VFlowConfig
from lato2.data.cells import point_cells
from lato2.data.latent_stats import LatentStats
from lato2.flow import guided
from lato2.grid import voxelize
from lato2.nn.cell_points import CellCloud, CellPoints
from lato2.sparse import SparseTensor, from_padded, padding_of, to_padded
from lato2.vflow.condition import PointCondition, farthest_points
from lato2.vflow.data import VFlowBatch
from lato2.vflow.loss import condition_subset, vflow_loss
from lato2.vflow.model import VFlow
from lato2.vflow.sample import sample_latent
from lato2.vflow.structure import PointStructure, StructureFn

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(width=32, heads=2, depth=2, latent_channels=8, latent_res=8, cond_points=64,
            cond_tokens=8, cond_group=8, cond_width=16, fourier_width=12, pos_width=12)  # fmt: skip


def make(seed: int = 0, **kw: object) -> VFlow:
    torch.manual_seed(seed)
    m = VFlow(VFlowConfig(**{**TINY, **kw}))
    with torch.no_grad():  # a fresh model is zero at the output and adaLN: wake it up
        for name, p in m.named_parameters():
            if p.dim() > 1 and not p.abs().sum() > 0:
                p.normal_(std=0.05)
            elif name.endswith("bias") and not p.abs().sum() > 0:
                p.normal_(std=0.05)
    return m.eval()


def latent(sizes: tuple[int, ...], res: int = 8, ch: int = 8, seed: int = 0) -> SparseTensor:
    g = torch.Generator().manual_seed(seed)
    cells = []
    for n in sizes:
        perm = torch.randperm(res**3, generator=g)[:n]
        cells.append(torch.stack([perm // (res * res), (perm // res) % res, perm % res], 1))
    return SparseTensor.from_list(cells, [torch.randn(n, ch, generator=g) for n in sizes], res)


def cloud(b: int, p: int = 64, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    n = torch.nn.functional.normalize(torch.randn(b, p, 3, generator=g), dim=-1)
    return 0.4 * n, n


def test_point_structure_is_the_occupied_cells_and_dilation_grows_it() -> None:
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (300, 3))
    cells = point_cells(pts, 8)
    assert {tuple(c) for c in cells.tolist()} == {tuple(c) for c in voxelize(pts, 8).tolist()}
    keys = (cells[:, 0] * 64 + cells[:, 1] * 8 + cells[:, 2]).tolist()
    assert keys == sorted(set(keys))
    fn: StructureFn = PointStructure(dilation=1)
    grown = fn(pts[:5], 8)
    assert set(map(tuple, point_cells(pts[:5], 8).tolist())) < set(map(tuple, grown.tolist()))
    assert grown.min() >= 0 and grown.max() < 8
    with pytest.raises(ValueError, match="non-empty"):
        point_cells(np.zeros((0, 3)), 8)


def test_padded_round_trip_and_mask() -> None:
    x = latent((3, 5))
    dense = to_padded(x)
    assert dense.shape == (2, 5, 8) and padding_of(x).valid.sum() == 8
    assert torch.equal(from_padded(x, dense), x.feats)
    assert not dense[0, 3:].abs().sum() > 0


def test_condition_subset_draws_real_rows_without_replacement_then_cycles() -> None:
    pts = torch.arange(2 * 10 * 3, dtype=torch.float32).view(2, 10, 3)
    counts = torch.tensor([10, 3])
    p, _ = condition_subset(pts, pts.clone(), counts, 6, generator=torch.Generator().manual_seed(0))
    rows0 = {int(r) for r in (p[0, :, 0] // 3).tolist()}
    assert len(rows0) == 6  # without replacement
    rows1 = [int(r) - 10 for r in (p[1, :, 0] // 3).tolist()]
    assert set(rows1) == {0, 1, 2}  # only the 3 real rows, each twice


def test_condition_tokens_do_not_depend_on_point_order() -> None:
    torch.manual_seed(0)
    enc = PointCondition(8, 8, 16, 32, normals=True, fourier_width=12)
    pts, nrm = cloud(1)
    perm = torch.randperm(64)
    a, b = enc(pts, nrm), enc(pts[:, perm], nrm[:, perm])
    assert farthest_points(pts, 8).shape == (1, 8)
    assert torch.allclose(a, b, atol=1e-5)


def test_cell_point_features_see_only_their_own_cells_points() -> None:
    torch.manual_seed(0)
    enc = CellPoints(16, 32, normals=True)
    cells = torch.tensor([[0, 1, 1, 1], [0, 5, 5, 5], [0, 7, 0, 3]])
    x = SparseTensor(cells, torch.zeros(3, 8), 8, 1)
    centre = lambda c: (torch.tensor(c, dtype=torch.float32) + 0.5) / 8 - 0.5  # noqa: E731
    pts = torch.stack([centre([1, 1, 1]), centre([1, 1, 1]) + 0.01, centre([5, 5, 5])])[None]
    nrm = torch.nn.functional.normalize(torch.randn(1, 3, 3), dim=-1)
    f = enc(x, CellCloud.of_padded(pts, nrm))
    assert f.shape == (3, 32) and not f[2].abs().sum() > 0  # no point in the third cell
    moved = pts.clone()
    moved[0, 2] += 0.02  # a point of cell (5,5,5) moves inside it: only that row changes
    g = enc(x, CellCloud.of_padded(moved, nrm))
    assert torch.equal(g[0], f[0]) and not torch.allclose(g[1], f[1])
    drop = CellCloud.of_padded(pts, nrm, torch.tensor([False]))
    assert not enc(x, drop).abs().sum() > 0  # dropped condition


def test_velocity_is_equivariant_over_cells_and_padding_is_inert() -> None:
    m = make()
    x = latent((6, 9))
    t, n = torch.tensor([0.3, 0.7]), torch.tensor([50, 400])
    pts, nrm = cloud(2)
    v = m(x, t, n, pts, nrm)
    assert v.shape == x.feats.shape
    perm = torch.cat([torch.randperm(6), 6 + torch.randperm(9)])  # rows permuted within samples
    xp = SparseTensor(x.coords[perm], x.feats[perm], 8, 2)
    assert torch.allclose(m(xp, t, n, pts, nrm), v[perm], atol=1e-5)
    first = SparseTensor(x.coords[:6], x.feats[:6], 8, 1)  # sample 0 alone: no padding
    alone = m(first, t[:1], n[:1], pts[:1], nrm[:1])
    assert torch.allclose(alone, v[:6], atol=1e-5)


def test_count_embedding_and_condition_change_the_output() -> None:
    m = make()
    x, t = latent((7,)), torch.tensor([0.5])
    pts, nrm = cloud(1)
    few, many = (m(x, t, torch.tensor([k]), pts, nrm) for k in (16, 4096))
    assert not torch.allclose(few, many, atol=1e-4)
    dropped = m(x, t, torch.tensor([16]), pts, nrm, torch.tensor([True]))
    assert torch.allclose(dropped, m(x, t, torch.tensor([16])), atol=1e-6)  # = null token
    assert not torch.allclose(dropped, few, atol=1e-4)


def test_cfg_at_zero_is_the_conditional_velocity_and_both_paths_run() -> None:
    m = make()
    x, n = latent((7,)), torch.tensor([30])
    pts, nrm = cloud(1)

    def fn(z: torch.Tensor, t: torch.Tensor, c: tuple) -> torch.Tensor:
        return m(x.replace(z), t.reshape(1), n, *c)

    t = torch.tensor(0.4)
    cond = m(x, t.reshape(1), n, pts, nrm)
    assert torch.equal(guided(fn, (pts, nrm), (None, None), 0.0)(x.feats, t), cond)
    w3 = guided(fn, (pts, nrm), (None, None), 3.0)(x.feats, t)
    assert torch.allclose(w3, 4 * cond - 3 * m(x, t.reshape(1), n), atol=1e-5)


def test_sampler_is_deterministic_per_seed_and_key() -> None:
    m = make()
    stats = LatentStats(np.zeros(8, np.float32), np.ones(8, np.float32))
    cells = latent((10,)).coords[:, 1:].numpy()
    pts, nrm = (a[0].numpy() for a in cloud(1, 200))

    def run(seed: int, key: str = "a", cfg: float = 0.0) -> torch.Tensor:
        return sample_latent(m, stats, cells, pts, nrm, 100, 4, cfg, seed, key).feats

    a = run(0)
    assert torch.equal(a, run(0)) and not torch.equal(a, run(1)) and not torch.equal(a, run(0, "b"))
    assert torch.isfinite(run(0, cfg=2.0)).all()


def overfit(model: VFlow, batch: VFlowBatch, steps: int, lr: float = 3e-3) -> list[float]:
    """``steps`` Adam steps of the flow loss on one batch; the losses."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        loss = vflow_loss(model, batch, model.config)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses


@pytest.mark.slow
def test_loss_falls_when_overfitting_one_latent() -> None:
    """The flow learns one mesh's latent: its Euler sample lands near it (relative error).
    The issue's bar, decoded vertex F1 >= 0.95 through a trained V-VAE, is
    `test_vflow_decode.py` (a random-weight decoder is far more sensitive than a trained one)."""
    torch.manual_seed(0)
    m = VFlow(VFlowConfig(**{**TINY, "depth": 2, "width": 64, "cond_dropout": 0.0}))
    x = latent((12,))
    pts, nrm = cloud(1, 64)
    batch = VFlowBatch(["a"], x, torch.tensor([40]), pts, nrm, torch.tensor([64]))
    losses = overfit(m, batch, 400)
    assert np.mean(losses[-30:]) < 0.2 * np.mean(losses[:10]), (losses[:5], losses[-5:])
    stats = LatentStats(np.zeros(8, np.float32), np.ones(8, np.float32))
    z = sample_latent(m, stats, x.coords[:, 1:].numpy(), pts[0].numpy(), nrm[0].numpy(),
                      40, 24, 0.0, 0, "a")  # fmt: skip
    err = (z.feats - x.feats).norm() / x.feats.norm()
    assert err < 0.25, float(err)


def test_paper_config_runs_forward_and_backward_at_a_tiny_width() -> None:
    cfg = VFlowConfig.paper(width=32, heads=2, depth=1, cond_width=8, cond_points=128,
                            cond_tokens=16, pos_width=12, fourier_width=12)  # fmt: skip
    assert (cfg.latent_channels, cfg.latent_res, cfg.cond_group) == (32, 64, 32)
    torch.manual_seed(0)
    m = VFlow(cfg)
    x = latent((20, 11), res=64, ch=32)
    pts, nrm = cloud(2, 128)
    out = m(x, torch.rand(2), torch.tensor([500, 9000]), pts, nrm, torch.tensor([False, True]))
    (out - torch.randn_like(out)).square().sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in m.parameters())
    full = VFlowConfig.paper()
    assert (full.depth, full.width, full.heads) == (12, 1024, 16)
    with torch.device("meta"):
        n = sum(p.numel() for p in VFlow(full).parameters())
    assert 200e6 < n < 450e6, n  # 12 TRELLIS-width blocks with cross-attention


def test_class_defaults_equal_params_yaml() -> None:
    data = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert VFlowConfig().model_dump(mode="json") == VFlowConfig(**data["vflow"]).model_dump(
        mode="json"
    )
    assert GenerateConfig().model_dump(mode="json") == GenerateConfig(
        **data["generate"]
    ).model_dump(mode="json")


def test_a_velocity_head_narrower_than_the_latent_is_refused() -> None:
    """Linear(width -> channels) with width < channels has rank width: the other latent
    directions would keep their starting noise in every sample."""
    with pytest.raises(ValueError, match="must be >= latent_channels"):
        VFlowConfig(**{**TINY, "width": 32, "latent_channels": 64})
    from lato2.config import ParamsError, parse_params

    with pytest.raises(ParamsError, match="vflow"):
        parse_params({"vflow": {"width": 64, "latent_channels": 128}})
    m = VFlow(VFlowConfig(**{**TINY, "width": 16, "heads": 2, "latent_channels": 16}))
    assert torch.linalg.matrix_rank(m.out.weight.detach() + torch.randn(16, 16)) == 16
