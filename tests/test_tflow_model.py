"""T-Flow velocity network: equivariance, padding, the c_g / null-token paths, gradients,
paper-sized structure, save/load, config and input validation, occupancy helpers."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from lato2.config import ParamsError, parse_params
from lato2.config.tflow import TFlowConfig
from lato2.grid import voxelize
from lato2.nn.io import load_model, save_model
from lato2.tflow.model import TFlow
from lato2.tflow.occupancy import occupancy_grid, voxelize_vertices
from lato2.utils.threads import torch_threads

TINY = dict(
    width=24,
    heads=2,
    depth=2,
    fourier_width=12,
    latent_dim=4,
    time_freq_dim=16,
    cg_res=8,
    cg_channels=4,
    cg_tokens_res=4,
)


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    with torch_threads(1):  # two threads on the shared 2-core CPU measured ~25x slower
        yield


def dezero_(m: torch.nn.Module, std: float = 0.3) -> torch.nn.Module:
    """Randomise the zero-initialised layers (adaLN, cross-attention and output projections):
    with them at zero the output is identically 0 and no behaviour could be tested."""
    with torch.no_grad():
        for p in m.parameters():
            if not p.any():
                p.normal_(std=std)
    return m


def make(seed: int = 0, **kw: object) -> TFlow:
    torch.manual_seed(seed)
    return dezero_(TFlow(TFlowConfig(**{**TINY, **kw}))).eval()


def mesh(n: int, seed: int, latent_dim: int = 4) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, latent_dim, generator=g), torch.rand(n, 3, generator=g) - 0.5


def pad_batch(
    meshes: list[tuple[torch.Tensor, torch.Tensor]], junk: float = float("nan")
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """z, coords, valid padded to the largest N; padding rows hold ``junk``."""
    n = max(len(z) for z, _ in meshes)
    z = torch.full((len(meshes), n, meshes[0][0].shape[1]), junk)
    x = torch.full((len(meshes), n, 3), junk)
    valid = torch.zeros(len(meshes), n, dtype=torch.bool)
    for b, (zb, xb) in enumerate(meshes):
        z[b, : len(zb)], x[b, : len(xb)], valid[b, : len(zb)] = zb, xb, True
    return z, x, valid


def occ_of(meshes: list[tuple[torch.Tensor, torch.Tensor]], res: int = 8) -> torch.Tensor:
    return occupancy_grid([voxelize_vertices(x, res) for _, x in meshes], res)


def test_fresh_model_predicts_zero_with_the_right_shape() -> None:
    torch.manual_seed(0)
    m = TFlow(TFlowConfig(**TINY))
    meshes = [mesh(9, 1), mesh(6, 2)]
    z, x, valid = pad_batch(meshes)
    out = m(z, torch.rand(2), x, valid, occ_of(meshes))
    assert out.shape == (2, 9, 4)
    assert torch.equal(out, torch.zeros_like(out))  # zero-initialised output layer (TRELLIS)
    out = dezero_(m)(z, torch.rand(2), x, valid, occ_of(meshes))
    assert torch.isfinite(out).all() and out[valid].abs().min() > 0
    assert torch.equal(out[~valid], torch.zeros_like(out[~valid]))


def test_fresh_model_trains_from_the_zero_init() -> None:
    """Only the output layer gets a gradient at step 0; a few steps must still fit a target."""
    torch.manual_seed(0)
    m = TFlow(TFlowConfig(**TINY))
    meshes = [mesh(8, 1), mesh(8, 2)]
    z, x, valid = pad_batch(meshes)
    t, occ, target = torch.rand(2), occ_of(meshes), torch.randn(2, 8, 4)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    losses = []
    for _ in range(25):
        loss = (m(z, t, x, valid, occ) - target).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.7 * losses[0]
    assert m.blocks[0].ada.weight.abs().sum() > 0  # the gates left zero: the blocks learn too


@pytest.mark.parametrize("case", ["cg", "occupancy None", "config cg off", "knn attention"])
def test_permuting_vertices_permutes_the_velocity(case: str) -> None:
    extra = {"attention": "knn", "attn_k": 5} if case == "knn attention" else {}
    m = make(cg=case != "config cg off", **extra)
    meshes = [mesh(12, 3)]
    z, x, valid = pad_batch(meshes)
    occ = None if case == "occupancy None" else occ_of(meshes)
    t = torch.tensor([0.3])
    out = m(z, t, x, valid, occ)
    perm = torch.randperm(12, generator=torch.Generator().manual_seed(4))
    out_p = m(z[:, perm], t, x[:, perm], valid, occ)
    torch.testing.assert_close(out_p, out[:, perm], atol=1e-5, rtol=0)
    assert out[0].std(0).min() > 1e-3  # vertices get different velocities: not trivially equal


@pytest.mark.parametrize("attention", ["full", "knn"])
def test_a_mesh_is_unaffected_by_its_batch_and_its_padding(attention: str) -> None:
    m = make(attention=attention, attn_k=5)
    a = mesh(7, 5)
    za, xa, va = pad_batch([a])
    t = torch.tensor([0.6, 0.2])
    alone = m(za, t[:1], xa, va, occ_of([a]))
    for other, junk in ((mesh(11, 6), float("nan")), (mesh(13, 7), 1e3), (mesh(4, 8), 0.0)):
        z, x, valid = pad_batch([a, other], junk)
        out = m(z, t, x, valid, occ_of([a, other]))
        torch.testing.assert_close(out[0, :7], alone[0], atol=1e-5, rtol=0)
        assert torch.equal(out[0, 7:], torch.zeros_like(out[0, 7:]))
        assert torch.isfinite(out).all()
    # the other mesh really is read: its own rows change with its values
    z, x, valid = pad_batch([a, mesh(7, 9)])
    z2, x2, valid2 = pad_batch([a, mesh(7, 10)])
    o1 = m(z, t, x, valid, occ_of([a, mesh(7, 9)]))
    o2 = m(z2, t, x2, valid2, occ_of([a, mesh(7, 10)]))
    assert (o1[1] - o2[1]).abs().max() > 1e-3


def test_null_token_and_cg_paths_differ() -> None:
    m = make()
    meshes = [mesh(10, 11), mesh(10, 12)]
    z, x, valid = pad_batch(meshes)
    t, occ = torch.tensor([0.5, 0.5]), occ_of(meshes)
    with_cg = m(z, t, x, valid, occ)
    null = m(z, t, x, valid, None)
    dropped = m(z, t, x, valid, occ, torch.ones(2, dtype=torch.bool))
    torch.testing.assert_close(dropped, null, atol=1e-6, rtol=0)
    assert (with_cg - null).abs().max() > 1e-2
    other_occ = occupancy_grid([torch.tensor([[0, 0, 0]])] * 2, 8)
    assert (m(z, t, x, valid, other_occ) - with_cg).abs().max() > 1e-3  # S is read
    off = make(cg=False)
    assert off.geo is None
    torch.testing.assert_close(off(z, t, x, valid, occ), off(z, t, x, valid, None))


def test_dropping_cg_for_one_sample_leaves_the_other_alone() -> None:
    m = make()
    meshes = [mesh(10, 13), mesh(8, 14)]
    z, x, valid = pad_batch(meshes)
    t, occ = torch.tensor([0.4, 0.7]), occ_of(meshes)
    keep = m(z, t, x, valid, occ, torch.tensor([False, False]))
    mixed = m(z, t, x, valid, occ, torch.tensor([False, True]))
    torch.testing.assert_close(mixed[0], keep[0], atol=1e-5, rtol=0)
    z1, x1, v1 = pad_batch([meshes[1]])
    alone_null = m(z1, t[1:], x1, v1, None)
    torch.testing.assert_close(mixed[1, :8], alone_null[0], atol=1e-5, rtol=0)
    assert (mixed[1] - keep[1]).abs().max() > 1e-2


def test_gradients_reach_every_parameter() -> None:
    m = make().train()
    meshes = [mesh(9, 15), mesh(6, 16)]
    z, x, valid = pad_batch(meshes)
    out = m(z, torch.rand(2), x, valid, occ_of(meshes), torch.tensor([False, True]))
    (out - torch.randn_like(out)).square().sum().backward()
    dead = [n for n, p in m.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not dead, dead


def test_paper_config_runs_forward_and_backward_at_a_tiny_width() -> None:
    cfg = TFlowConfig.paper(width=32, heads=2, depth=1, cg_channels=4)
    assert cfg.qk_norm and cfg.cg and cfg.rope and cfg.bins == 1024 and cfg.latent_dim == 16
    assert (cfg.cg_res, cfg.cg_tokens_res, cfg.fourier_width) == (64, 16, 768)
    torch.manual_seed(0)
    m = dezero_(TFlow(cfg), std=0.05)
    assert len(m.geo.down) == 2 and m.geo.pos.shape == (16**3, 32)
    assert isinstance(m.blocks[0].attn.q_norm, torch.nn.RMSNorm)
    assert isinstance(m.blocks[0].cross.k_norm, torch.nn.RMSNorm)
    meshes = [mesh(20, 17, 16), mesh(12, 18, 16)]
    z, x, valid = pad_batch(meshes)
    out = m(z, torch.rand(2), x, valid, occ_of(meshes, 64), torch.tensor([False, True]))
    out.square().sum().backward()
    grads = {n: p.grad for n, p in m.named_parameters()}
    assert all(g is not None and torch.isfinite(g).all() for g in grads.values())
    assert m.geo.stem.weight.grad.abs().sum() > 0


def test_save_load_round_trip_gives_identical_outputs(tmp_path: Path) -> None:
    m = make(seed=3)
    save_model(m, tmp_path)
    m2 = load_model(tmp_path)
    assert isinstance(m2, TFlow) and m2.config == m.config
    meshes = [mesh(9, 19), mesh(5, 20)]
    z, x, valid = pad_batch(meshes)
    args = (z, torch.rand(2), x, valid, occ_of(meshes), torch.tensor([False, True]))
    assert torch.equal(m2.eval()(*args), m(*args))


@pytest.mark.parametrize(
    "kw, text",
    [
        (dict(width=30, heads=4), "width must be divisible by heads"),
        (dict(fourier_width=10), "fourier_width must be a multiple of 6"),
        (dict(cg_res=16, cg_tokens_res=6), "cg_res / cg_tokens_res"),
        (dict(cg_res=24, cg_tokens_res=8), "cg_res / cg_tokens_res"),
        (dict(width=24, heads=8), "rope needs width/heads"),
        (dict(cg_dropout=1.5), "cg_dropout"),
        (dict(depth=0), "depth"),
        (dict(time_freq_dim=15), "time_freq_dim"),
        (dict(widht=64), "widht"),
        (dict(width=32, latent_dim=48), "velocity head"),
        (dict(qk_norm=False, qk_logit_scale=10.0), "needs qk_norm"),
    ],
)
def test_config_errors_name_the_field(kw: dict, text: str) -> None:
    with pytest.raises(ValidationError, match=text):
        TFlowConfig(**kw)


def test_params_have_a_tflow_section() -> None:
    p = parse_params({})
    assert p.tflow == TFlowConfig()
    with pytest.raises(ParamsError, match=r"tflow.*divisible by heads"):
        parse_params({"tflow": {"width": 30, "heads": 4}})


def test_bad_inputs_are_refused() -> None:
    m = make()
    meshes = [mesh(6, 21)]
    z, x, valid = pad_batch(meshes)
    t = torch.rand(1)
    with pytest.raises(ValueError, match="cg_res = 8"):
        m(z, t, x, valid, torch.zeros(1, 1, 16, 16, 16))
    with pytest.raises(ValueError, match=r"\[-0.5, 0.5\]"):
        m(z, t, x * 3, valid)
    with pytest.raises(ValueError, match="latent_dim"):
        m(z[..., :3], t, x, valid)
    with pytest.raises(ValueError, match="drop_cg"):
        m(z, t, x, valid, occ_of(meshes), torch.tensor([0]))
    with pytest.raises(ValueError, match="t "):
        m(z, torch.rand(2), x, valid)


def test_occupancy_helpers_follow_the_grid_convention() -> None:
    v = torch.tensor([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [0.01, -0.26, 0.3], [0.02, -0.26, 0.3]])
    cells = voxelize_vertices(v, 4)
    expect = np.unique(voxelize(v.numpy(), 4), axis=0)
    assert np.array_equal(cells.numpy(), expect) and len(cells) == 3  # two share a cell
    assert cells.max() == 3  # the +0.5 face is clamped into the last cell
    grid = occupancy_grid([cells, torch.zeros(0, 3, dtype=torch.long)], 4)
    assert grid.shape == (2, 1, 4, 4, 4) and grid[1].sum() == 0 and grid[0].sum() == 3
    for i, j, k in cells.tolist():
        assert grid[0, 0, i, j, k] == 1
    with pytest.raises(ValueError, match="outside"):
        occupancy_grid([torch.tensor([[0, 4, 0]])], 4)
    with pytest.raises(ValueError, match="int"):
        occupancy_grid([torch.zeros(1, 3)], 4)


def test_query_chunked_attention_matches_dense() -> None:
    """Above ``dense_mask_max_n`` vertices, attention runs in query chunks: same velocity."""
    dense, chunked = make(seed=5), make(seed=5, dense_mask_max_n=16)
    meshes = [mesh(40, 22), mesh(29, 23)]
    z, x, valid = pad_batch(meshes)
    args = (z, torch.tensor([0.1, 0.9]), x, valid, occ_of(meshes), torch.tensor([True, False]))
    torch.testing.assert_close(chunked(*args), dense(*args), atol=1e-5, rtol=0)


def test_knn_attention_sees_only_each_vertexs_neighbours() -> None:
    """Moving a vertex far from vertex 0's neighbourhood changes vertex 0's velocity under
    full attention but not under kNN attention (c_g off, so nothing else carries it)."""
    z, x = mesh(12, 9)
    x = x * 0.2
    out = {}
    for attention in ("full", "knn"):
        m = make(attention=attention, attn_k=4, cg=False)
        far = x.clone()
        d = (x - x[0]).norm(dim=1)
        j = int(d.argmax())  # the farthest vertex from vertex 0: never among its 4 nearest
        far[j] = far[j] + 0.05 * (x[j] - x[0]) / d[j]
        valid = torch.ones(1, 12, dtype=torch.bool)
        t = torch.tensor([0.5])
        a, b = m(z[None], t, x[None], valid), m(z[None], t, far[None], valid)
        out[attention] = float((a[0, 0] - b[0, 0]).abs().max())
    assert out["knn"] == 0.0 and out["full"] > 1e-4, out
