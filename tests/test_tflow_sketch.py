"""The T-Flow's sketch parametrisation: the latent basis, its pair labels and features, and
the network that predicts through it (equivariance, padding, the velocity it implies)."""

from __future__ import annotations

from collections.abc import Iterator
from functools import partial

import numpy as np
import pytest
import torch
from test_tflow_model import TINY, dezero_, occ_of
from torch import Tensor

from lato2.config.tflow import TFlowConfig
from lato2.config.tvae import TVAEConfig
from lato2.nn.masks import AdjacencyMask
from lato2.tflow.basis import LatentBasis, latent_basis, neighbour_labels, pad_bases
from lato2.tflow.data import FlowMesh, collate_flow, with_basis
from lato2.tflow.loss import tflow_losses
from lato2.tflow.model import TFlow
from lato2.tflow.pair_geometry import pair_features
from lato2.tflow.sample import LatentStats
from lato2.tvae.batch import collate_meshes
from lato2.tvae.model import TVAE
from lato2.utils.threads import torch_threads

K, L = 10, 4


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    with torch_threads(1):
        yield


def tiny_tvae() -> TVAE:
    torch.manual_seed(0)
    cfg = TVAEConfig(width=16, heads=2, enc_depth=2, dec_depth=1, fourier_width=12,
                     latent_dim=L, sketch_solve_k=K)  # fmt: skip
    return TVAE(cfg).eval()


def grid_mesh(n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """An n x n quad grid, slightly jittered: every vertex's neighbours are among its
    4 nearest, so all of them are candidates."""
    r = np.random.default_rng(0)
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    v = np.concatenate([0.9 * (ij / (n - 1) - 0.5), np.zeros((len(ij), 1))], 1)
    v[:, :2] += r.normal(scale=0.01, size=(len(v), 2))
    idx = np.arange(n * n).reshape(n, n)
    e = np.concatenate([np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
                        np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)])  # fmt: skip
    return v.astype(np.float32), e


def basis_of(
    tvae: TVAE, v: np.ndarray, mean: float = 0.0, std: float = 1.0, features: str = "basic"
) -> LatentBasis:
    x = torch.from_numpy(v)[None]
    ones = np.ones(L, np.float32)
    valid = torch.ones(1, len(v), dtype=torch.bool)
    return latent_basis(tvae, x, valid, mean * ones, std * ones, features=features)


def test_the_basis_of_the_true_neighbours_is_the_sketch_encoding() -> None:
    tvae, (v, e) = tiny_tvae(), grid_mesh()
    batch = collate_meshes([(v, e)])
    with torch.no_grad():
        frame = tvae.sketch_frame(batch)
        sketch = tvae.sketch.encode(frame, AdjacencyMask(batch.edges, 1, len(v)))
    b = basis_of(tvae, v)
    y = neighbour_labels(b.nbr, b.ok, [e])
    assert y.sum() == 2 * len(e)  # every true neighbour is a candidate here
    torch.testing.assert_close(b.latent(y), sketch, atol=1e-4, rtol=1e-4)
    # normalised units: (z - mean) / std
    bn = basis_of(tvae, v, mean=0.3, std=2.0)
    torch.testing.assert_close(bn.latent(y), (sketch - 0.3) / 2.0, atol=1e-4, rtol=1e-4)
    assert (b.latent(torch.zeros_like(y)) == 0).all()


def test_neighbour_labels_match_a_brute_force_lookup() -> None:
    tvae, (v, e) = tiny_tvae(), grid_mesh(4)
    b = basis_of(tvae, v)
    y = neighbour_labels(b.nbr, b.ok, [e])
    truth = {tuple(p) for p in e.tolist()} | {(j, i) for i, j in e.tolist()}
    for i in range(len(v)):
        for k in range(b.nbr.shape[2]):
            assert y[0, i, k] == float((i, int(b.nbr[0, i, k])) in truth)


def test_the_gabriel_count_finds_the_point_inside_the_diametral_sphere() -> None:
    x = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0.5, 0.1, 0], [0.0, 3.0, 0]]])
    nbr = torch.tensor([[[2, 1, 3], [2, 0, 3], [0, 1, 3], [2, 0, 1]]])
    ok = torch.ones(1, 4, 3, dtype=torch.bool)
    f = pair_features(x, nbr, ok, torch.ones(1, 4))
    inside = f[..., 5].expm1().round()
    assert inside[0, 0, 1] == 1  # 0-1: point 2 lies inside the sphere on that diameter
    assert inside[0, 0, 0] == 0 and inside[0, 1, 0] == 0  # 0-2 and 1-2 are Gabriel edges
    torch.testing.assert_close(f[0, 0, 1, :4], torch.tensor([1.0, 0, 0, 1.0]))  # offset, length
    torch.testing.assert_close(f[0, 0, :, 4], torch.tensor([0.0, 1 / 3, 2 / 3]))  # rank / K
    off = pair_features(x, nbr, torch.zeros_like(ok), torch.ones(1, 4))
    assert (off == 0).all()  # padding candidates carry nothing


def test_extended_pair_features_mutual_rank_shared_neighbours_and_normals() -> None:
    """Five points of the plane z = 0 with hand-made candidate lists."""
    x = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [1.0, 1.0, 0], [0.5, 0.5, 0]]])
    nbr = torch.tensor([[[4, 1, 2], [4, 0, 3], [4, 0, 3], [4, 1, 2], [0, 1, 2]]])
    ok = torch.ones(1, 5, 3, dtype=torch.bool)
    basic = pair_features(x, nbr, ok, torch.ones(1, 5))
    f = pair_features(x, nbr, ok, torch.ones(1, 5), features="extended")
    assert f.shape == (1, 5, 3, 14)
    torch.testing.assert_close(f[..., :7], basic)  # the basic features come first, unchanged
    # 0-1: 0 is 1's candidate at slot 1; shared candidates {4}
    torch.testing.assert_close(f[0, 0, 1, 7:10], torch.tensor([1.0, 1 / 3, 1 / 3]))
    # 0-4: 0 is 4's first candidate; shared {1, 2}
    torch.testing.assert_close(f[0, 0, 0, 7:10], torch.tensor([1.0, 0.0, 2 / 3]))
    # 3-4: 3 is not among 4's candidates (slot = K / K); shared {1, 2}
    torch.testing.assert_close(f[0, 3, 0, 7:10], torch.tensor([0.0, 1.0, 2 / 3]))
    # a flat patch: every offset lies in the tangent plane, normals agree, planarity 0
    torch.testing.assert_close(f[..., 10:12], torch.zeros(1, 5, 3, 2), atol=1e-5, rtol=0)
    torch.testing.assert_close(f[..., 12], torch.ones(1, 5, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(f[..., 13], torch.zeros(1, 5, 3), atol=1e-6, rtol=0)
    lifted = x.clone()
    lifted[0, 4, 2] = 0.5  # the centre point leaves the plane: 0-4 leaves 0's tangent plane
    g = pair_features(lifted, nbr, ok, torch.ones(1, 5), features="extended")
    assert g[0, 0, 0, 10] > 0.1 and g[0, 0, 0, 13] > 0.01  # 4 tilts 0's own normal too
    assert (
        pair_features(x, nbr, torch.zeros_like(ok), torch.ones(1, 5), features="extended") == 0
    ).all()


def sketch_flow(
    seed: int = 0,
    features: str = "basic",
    readout: bool = False,
    centre: bool = False,
    self_condition: bool = False,
) -> TFlow:
    torch.manual_seed(seed)
    cfg = TFlowConfig(**{**TINY, "latent_dim": L}, parametrisation="sketch", edge_hidden=16,
                      pair_features=features, zt_readout=readout, centre_tokens=centre,
                      self_condition=self_condition)  # fmt: skip
    return dezero_(TFlow(cfg)).eval()


def flow_inputs(v: np.ndarray, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.from_numpy(v)[None]
    return torch.randn(1, len(v), L, generator=g), x, torch.ones(1, len(v), dtype=torch.bool)


def test_sketch_velocity_points_from_z_t_to_the_predicted_clean_latent() -> None:
    tvae, (v, _) = tiny_tvae(), grid_mesh()
    m, b = sketch_flow(), basis_of(tvae, v)
    z, x, valid = flow_inputs(v, 1)
    t = torch.tensor([0.4])
    out = m(z, t, x, valid, None, None, b, details=True)
    assert out.logits.shape == b.nbr.shape and out.z0.shape == z.shape
    torch.testing.assert_close(z - t * out.v, out.z0, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.z0, b.latent(torch.sigmoid(out.logits) * b.ok))
    with pytest.raises(ValueError, match="LatentBasis"):
        m(z, t, x, valid)  # the sketch flow cannot run without its basis


# (features, zt_readout, centre_tokens)
VARIANTS = [("basic", False, False), ("extended", False, False), ("basic", True, True)]


@pytest.mark.parametrize(("features", "readout", "centre"), VARIANTS)
def test_permuting_vertices_permutes_the_sketch_velocity(
    features: str, readout: bool, centre: bool
) -> None:
    tvae, m = tiny_tvae(), sketch_flow(features=features, readout=readout, centre=centre)
    v = (np.random.default_rng(3).random((14, 3)) - 0.5).astype(np.float32)
    z, x, valid = flow_inputs(v, 2)
    t = torch.tensor([0.7])
    out = m(z, t, x, valid, occ_of([(z[0], x[0])]), None, basis_of(tvae, v, features=features))
    perm = torch.randperm(14, generator=torch.Generator().manual_seed(5))
    vp = v[perm.numpy()]
    bp = basis_of(tvae, vp, features=features)
    out_p = m(z[:, perm], t, x[:, perm], valid, occ_of([(z[0], x[0])]), None, bp)
    torch.testing.assert_close(out_p, out[:, perm], atol=1e-5, rtol=0)
    assert out[0].std(0).min() > 1e-3


def fmesh(v: np.ndarray, e: np.ndarray, tvae: TVAE, name: str, features: str = "basic") -> FlowMesh:
    z = np.zeros((len(v), L), np.float32)
    occ = np.floor((v + 0.5) * 8).astype(np.int64)
    ones = np.ones(L, np.float32)
    fn = partial(latent_basis, tvae, mean=0 * ones, std=ones, features=features)
    return with_basis(FlowMesh(name, v, z, occ, e), fn)


@pytest.mark.parametrize(("features", "readout", "centre"), VARIANTS)
def test_a_mesh_is_unaffected_by_its_batch_and_its_padding(
    features: str, readout: bool, centre: bool
) -> None:
    tvae, m = tiny_tvae(), sketch_flow(features=features, readout=readout, centre=centre)
    a = fmesh(*grid_mesh(3), tvae, "a", features)
    b = fmesh(*grid_mesh(5), tvae, "b", features)
    alone, both = collate_flow([a], 8), collate_flow([a, b], 8)
    assert both.basis.nbr.shape == (2, 25, K) and alone.basis.nbr.shape == (1, 9, 8)
    assert not both.basis.ok[0, :, 8:].any() and not both.basis.ok[0, 9:].any()
    z = torch.randn(2, 25, L, generator=torch.Generator().manual_seed(0))
    t = torch.tensor([0.3, 0.8])
    o1 = m(z[:1, :9], t[:1], alone.coords, alone.valid, alone.occupancy, None, alone.basis)
    o2 = m(z, t, both.coords, both.valid, both.occupancy, None, both.basis)
    torch.testing.assert_close(o2[0, :9], o1[0], atol=1e-5, rtol=0)
    assert (o2[0, 9:] == 0).all() and torch.isfinite(o2).all()
    pb = pad_bases([a.basis, b.basis], 25)
    torch.testing.assert_close(pb.atoms, both.basis.atoms)


def test_the_readout_finds_the_true_neighbours_in_a_noisy_latent() -> None:
    """At t = 0 the fit returns the 0/1 neighbour weights; along the path it returns
    (1 - t) times them plus noise, so the readout separates true from false pairs until
    the noise dominates (t -> 1)."""
    torch.manual_seed(0)
    tvae = TVAE(TVAEConfig(width=16, heads=2, enc_depth=1, dec_depth=1, fourier_width=12,
                           latent_dim=16, sketch_solve_k=6)).eval()  # fmt: skip
    v, e = grid_mesh(5)
    ones = np.ones(16, np.float32)
    b = latent_basis(tvae, torch.from_numpy(v)[None], torch.ones(1, 25, dtype=torch.bool),
                     0.3 * ones, 2.0 * ones)  # fmt: skip
    y = neighbour_labels(b.nbr, b.ok, [e])
    z = b.latent(y)
    torch.testing.assert_close(b.readout(z, torch.zeros(1)), y, atol=0.02, rtol=0)
    eps = torch.randn(z.shape, generator=torch.Generator().manual_seed(1))
    gaps = []
    for t in (0.2, 0.5, 0.99):
        r = b.readout((1 - t) * z + t * eps, torch.tensor([t]))
        gaps.append(float(r[y > 0].mean() - r[(y == 0) & b.ok].mean()))
    assert abs(gaps[0] - 0.8) < 0.15 and abs(gaps[1] - 0.5) < 0.15 and abs(gaps[2]) < 0.1, gaps
    assert (b.readout(z, torch.zeros(1))[~b.ok] == 0).all()


def test_sketch_loss_falls_and_reaches_every_parameter() -> None:
    tvae, m = tiny_tvae(), sketch_flow().train()
    batch = collate_flow([fmesh(*grid_mesh(4), tvae, "a"), fmesh(*grid_mesh(5), tvae, "b")], 8)
    cfg = m.config.model_copy(update={"cg_dropout": 0.0})
    torch.manual_seed(0)
    loss, parts = tflow_losses(m, batch, cfg)
    loss.backward()
    dead = [n for n, p in m.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert dead == ["null"], dead  # no sample drops c_g here, so the null token is unused
    assert set(parts) == {"x0_mse", "pair_bce"}
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    first = []
    for step in range(60):
        torch.manual_seed(step)
        loss, parts = tflow_losses(m, batch, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first.append(parts["pair_bce"])
    assert np.mean(first[-10:]) < 0.5 * np.mean(first[:5]), (first[:5], first[-10:])


def test_self_conditioning_reads_the_guess_per_pair_and_equivariantly() -> None:
    tvae, m = tiny_tvae(), sketch_flow(readout=True, self_condition=True)
    v = (np.random.default_rng(3).random((14, 3)) - 0.5).astype(np.float32)
    z, x, valid = flow_inputs(v, 2)
    b, t = basis_of(tvae, v), torch.tensor([0.6])
    none = m(z, t, x, valid, None, None, b, details=True)
    zero = m(
        z,
        t,
        x,
        valid,
        None,
        None,
        b,
        details=True,
        guess=torch.zeros_like(b.ok, dtype=torch.float32),
    )
    torch.testing.assert_close(none.logits, zero.logits)  # no guess yet reads as 0
    guess = torch.rand(b.ok.shape, generator=torch.Generator().manual_seed(4))
    out = m(z, t, x, valid, None, None, b, details=True, guess=guess)
    assert not torch.allclose(out.logits, none.logits)  # the guess reaches the decision
    junk = guess.masked_fill(~b.ok, 5.0)  # a missing candidate's guess is never read
    torch.testing.assert_close(m(z, t, x, valid, None, None, b, guess=junk), out.v)
    perm = torch.randperm(14, generator=torch.Generator().manual_seed(5))
    bp = basis_of(tvae, v[perm.numpy()])
    # the candidates of vertex i are its nearest in both orders: the guess moves with them
    assert torch.equal(perm[bp.nbr[0]], b.nbr[0, perm])
    out_p = m(z[:, perm], t, x[:, perm], valid, None, None, bp, guess=guess[:, perm])
    torch.testing.assert_close(out_p, out.v[:, perm], atol=1e-5, rtol=0)


def test_self_conditioning_trains_on_its_first_pass_and_samples_on_its_last_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from lato2.tflow import loss as loss_mod
    from lato2.tflow.sample import sample_topology

    tvae, m = tiny_tvae(), sketch_flow(readout=True, self_condition=True).train()
    batch = collate_flow([fmesh(*grid_mesh(4), tvae, "a"), fmesh(*grid_mesh(5), tvae, "b")], 8)
    seen: list[torch.Tensor | None] = []
    real = TFlow.forward

    def spy(self, *a, guess=None, **k):  # noqa: ANN001, ANN202
        seen.append(guess)
        return real(self, *a, guess=guess, **k)

    monkeypatch.setattr(TFlow, "forward", spy)
    monkeypatch.setattr(loss_mod, "SELF_CONDITION_RATE", 1.0)
    loss, _ = tflow_losses(m, batch, m.config)
    loss.backward()
    assert len(seen) == 2 and seen[0] is None and seen[1] is not None
    assert not seen[1].requires_grad and ((seen[1] > 0) & (seen[1] < 1)).all()
    monkeypatch.setattr(loss_mod, "SELF_CONDITION_RATE", 0.0)
    seen.clear()
    tflow_losses(m, batch, m.config)
    assert seen == [None]  # the other half of the batches: one pass, no guess
    seen.clear()
    ones = np.ones(L, np.float32)
    stats = LatentStats(0 * ones, ones)
    v, _ = grid_mesh(4)
    sample_topology(m.eval(), stats, v, None, 3, 1.0, 0, "a", tvae)
    assert len(seen) == 3 and seen[0] is None and all(g is not None for g in seen[1:])


def test_candidate_pairs_take_the_larger_weight_of_their_two_directions() -> None:
    from lato2.tflow.sample import _undirected

    nbr = torch.tensor([[1, 2], [0, 2], [0, 1]])
    ok = torch.tensor([[True, True], [True, True], [True, False]])
    w = torch.tensor([[0.2, 0.5], [0.7, 0.1], [0.4, 0.9]])
    e, p = _undirected(nbr, ok, w)
    assert e.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert np.allclose(p, [0.7, 0.5, 0.1])  # (1,2) only from vertex 1: vertex 2's is no candidate


def test_flow_probs_replace_the_decoded_probabilities_of_candidate_pairs() -> None:
    from lato2.tflow.connect import flow_probs
    from lato2.tflow.sample import TopologySample
    from lato2.tvae.pairs import PairScores

    pred = PairScores(torch.tensor([[0, 1], [0, 2], [1, 2], [2, 3]]), torch.full((4,), 0.99), 6)
    s = TopologySample(torch.zeros(4, L), np.array([[0, 1], [0, 3], [1, 2]]),
                       np.array([0.3, 0.9, 0.6], np.float32))  # fmt: skip
    got = flow_probs(pred, s)
    assert torch.equal(got.edges, pred.edges)
    assert torch.allclose(got.probs, torch.tensor([0.3, 0.99, 0.6, 0.99]))
    assert flow_probs(pred, TopologySample(torch.zeros(4, L))) is pred  # a velocity flow


def test_face_weak_prob_hands_the_flow_weights_to_face_recovery() -> None:
    from lato2.config import parse_params
    from lato2.tflow.connect import TopologyModels, connect_edges, face_config
    from lato2.tflow.sample import LatentStats, sample_topology

    tvae, (v, _) = tiny_tvae(), grid_mesh()
    flow = sketch_flow()
    st = LatentStats(np.zeros(L, np.float32), np.ones(L, np.float32))
    models, params = TopologyModels(flow, st, tvae), parse_params({})
    flow.config = flow.config.model_copy(update={"cg": False})
    plain = connect_edges(v, models, params, 3, 0, key="k")
    flow.config = flow.config.model_copy(update={"face_weak_prob": 0.35})
    mine = connect_edges(v, models, params, 3, 0, key="k")
    assert torch.equal(plain.edges, mine.edges)  # the same decoded edges ...
    s = sample_topology(flow, st, v, None, 3, 1.0, 0, "k", tvae)
    keys = {tuple(e): p for e, p in zip(s.pair_edges.tolist(), s.pair_probs, strict=True)}
    hit = [i for i, e in enumerate(mine.edges.tolist()) if tuple(e) in keys]
    assert hit  # ... and the candidate pairs among them carry the flow's weights
    for i in hit:
        assert mine.probs[i].item() == pytest.approx(float(keys[tuple(mine.edges[i].tolist())]))
    assert face_config(params, flow).weak_edge_prob == 0.35
    assert face_config(params, flow).max_face_sides == params.topo.max_face_sides
    flow.config = flow.config.model_copy(update={"face_weak_prob": None})
    assert face_config(params, flow) is params.topo


def synth_meshes(count: int, max_vertices: int = 120) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` small procedural meshes (quad grids, subdivided and warped primitives,
    some triangulated), normalised: the distribution the synthetic split draws from."""
    from lato2.config.synth import SynthConfig
    from lato2.mesh.normalize import normalize
    from lato2.synth.generate import make_mesh

    cfg = SynthConfig(max_vertices=max_vertices)
    out = []
    for i in range(count):
        m = normalize(make_mesh(11, i, cfg)[0])
        out.append((m.vertices.astype(np.float32), m.edges()))
    return out


def candidate_f1(pairs: np.ndarray, probs: np.ndarray, basis: LatentBasis, labels: Tensor) -> float:
    """Edge F1 of the candidate pairs above `sketch_threshold`'s 0.5 against the true ones."""
    i = torch.arange(basis.nbr.shape[1])[:, None].expand_as(basis.nbr[0])
    sel = (labels[0] > 0) & basis.ok[0]
    a, b = i[sel], basis.nbr[0][sel]
    truth = set(zip(torch.minimum(a, b).tolist(), torch.maximum(a, b).tolist(), strict=True))
    pred = {tuple(p) for p in pairs[probs > 0.5].tolist()}
    return 2 * len(pred & truth) / max(1, len(pred) + len(truth))


@pytest.mark.slow
def test_overfit_sixteen_synthetic_meshes_with_the_readout() -> None:
    """The issue's overfit bar: a readout flow samples the edges of 16 synthetic meshes it
    was trained on with edge F1 >= 0.99 (against their edges among the candidates), and
    its final states keep each token's identity."""
    from lato2.nn.token_share import block_token_shares
    from lato2.tflow.sample import sample_topology

    torch.manual_seed(0)
    tvae = TVAE(TVAEConfig(width=16, heads=2, enc_depth=1, dec_depth=1, fourier_width=12,
                           latent_dim=16, sketch_solve_k=16)).eval()  # fmt: skip
    ones = np.ones(16, np.float32)
    fn = partial(latent_basis, tvae, mean=0 * ones, std=ones, k=12)
    meshes = [with_basis(FlowMesh(f"s{j}", v, np.zeros((len(v), 16), np.float32),
                                  np.zeros((0, 3), np.int64), e), fn)
              for j, (v, e) in enumerate(synth_meshes(16))]  # fmt: skip
    cfg = TFlowConfig(width=64, heads=4, depth=3, fourier_width=24, cg=False, latent_dim=16,
                      cg_res=8, cg_tokens_res=4, parametrisation="sketch", pair_k=12,
                      edge_hidden=64, zt_readout=True, steps=8)  # fmt: skip
    flow = TFlow(cfg)
    opt = torch.optim.Adam(flow.parameters(), lr=2e-3)
    batches = [collate_flow(meshes[s : s + 4], 8) for s in range(0, 16, 4)]
    for step in range(800):
        loss, _ = tflow_losses(flow.train(), batches[step % 4], cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
    stats = LatentStats(0 * ones, ones)
    f1s, shares = [], []
    for m in meshes:
        s = sample_topology(flow, stats, m.vertices, None, cfg.steps, 1.0, 0, m.id, tvae)
        f1s.append(candidate_f1(s.pair_edges, s.pair_probs, m.basis, m.labels))
        run = partial(sample_topology, flow, stats, m.vertices, None, 1, 1.0, 0, m.id, tvae)
        shares.append(block_token_shares(flow.blocks, run)[-1])
    assert np.mean(f1s) >= 0.99, np.round(f1s, 3)
    assert min(shares) > 0.2, np.round(shares, 3)


def test_by_source_splits_synthetic_and_real_meshes() -> None:
    from lato2.tflow.evaluate import by_source
    from lato2.tvae.evaluate import METRIC_KEYS, MeshResult

    def res(name: str, f1: float) -> MeshResult:
        empty = np.zeros((0, 2), np.int64)
        return MeshResult(name, np.zeros((3, 3)), empty, empty, [], dict.fromkeys(METRIC_KEYS, f1))

    out = by_source([res("synth-000001", 0.2), res("synth-000002", 0.4), res("fox", 0.9)])
    assert out["synth_num_meshes"] == 2 and out["real_num_meshes"] == 1
    assert out["synth_edge_f1"] == pytest.approx(0.3) and out["real_face_f1"] == 0.9
    assert "synth_edge_f1" not in by_source([res("fox", 0.5)])
