"""T-VAE: masks, equivariance, symmetric edge head, candidates, losses, pair decoding."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from lato2.config import load_params
from lato2.config.tvae import TVAEConfig
from lato2.grid import voxelize
from lato2.mesh.obj import load_obj
from lato2.metrics.threshold import best_threshold, f1_curve
from lato2.nn.io import load_model, save_model
from lato2.nn.layers import Block, FourierEmbed, Rope3D, attend
from lato2.nn.losses import asymmetric_focal_loss, gaussian_kl
from lato2.nn.masks import AdjacencyMask
from lato2.nn.vertex_embed import dequantize, quantize
from lato2.topology import recover_faces
from lato2.tvae import model as tvae_module
from lato2.tvae.batch import TopoBatch, collate_meshes
from lato2.tvae.candidates import sample_candidates
from lato2.tvae.loss import loss_fn, model_loss
from lato2.tvae.model import TVAE
from lato2.tvae.pairs import decode_all_pairs, decode_knn, decode_pairs, knn_recall

ROOT = Path(__file__).resolve().parents[1]
FOX = ROOT / "data" / "raw" / "quaternius_animals_red_fox.obj"
TINY = dict(width=32, heads=2, enc_depth=2, dec_depth=2, fourier_width=24, edge_hidden=16)


def normalise(v: np.ndarray) -> np.ndarray:
    lo, hi = v.min(0), v.max(0)
    return (v - (lo + hi) / 2) / (hi - lo).max()


def grid_mesh(nx: int = 5, ny: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A wavy quad grid: vertices in [-0.5, 0.5]^3 and its polygon edges."""
    x, y = np.meshgrid(np.linspace(-0.5, 0.5, nx), np.linspace(-0.4, 0.4, ny), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), 0.2 * np.sin(3 * x.ravel() + 2 * y.ravel())], 1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    e = np.concatenate(
        [
            np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
        ]
    )
    return v, e


def model_with_latent(seed: int = 0, **kw: object) -> TVAE:
    """Tiny model whose zero-initialised latent projection is randomised, so mu depends on
    the input (with the zero init every latent is 0 and nothing could be tested)."""
    torch.manual_seed(seed)
    m = TVAE(TVAEConfig(**{**TINY, **kw})).eval()
    torch.nn.init.normal_(m.to_latent.weight, std=0.5)
    return m


def batch_of(v: np.ndarray, e: np.ndarray) -> TopoBatch:
    return collate_meshes([(v, e)])


# ---------------------------------------------------------------------------- attention
def test_masked_attention_matches_explicit_softmax_reference() -> None:
    g = torch.Generator().manual_seed(1)
    b, h, n, d = 2, 3, 37, 8
    q, k, v = (torch.randn(b, h, n, d, generator=g) for _ in range(3))
    edges = torch.cat(
        [torch.randint(b, (60, 1), generator=g), torch.randint(n, (60, 2), generator=g)], 1
    )
    edges = edges[edges[:, 1] != edges[:, 2]]
    allowed = torch.eye(n, dtype=torch.bool).repeat(b, 1, 1)
    allowed[edges[:, 0], edges[:, 1], edges[:, 2]] = True
    allowed[edges[:, 0], edges[:, 2], edges[:, 1]] = True
    scores = q @ k.transpose(-1, -2) / math.sqrt(d)
    scores = scores.masked_fill(~allowed[:, None], float("-inf"))
    ref = torch.softmax(scores, -1) @ v
    mask = AdjacencyMask(edges, b, n)
    torch.testing.assert_close(attend(q, k, v, mask, max_dense_n=4096), ref, atol=1e-5, rtol=1e-5)
    # query-chunked path (bounded memory for large N) gives the same answer
    torch.testing.assert_close(attend(q, k, v, mask, max_dense_n=16), ref, atol=1e-5, rtol=1e-5)


def test_rope_scores_depend_on_position_differences_only() -> None:
    rope = Rope3D(head_dim=12)
    g = torch.Generator().manual_seed(2)
    q, k = torch.randn(1, 1, 5, 12, generator=g), torch.randn(1, 1, 5, 12, generator=g)
    pos = torch.randint(0, 100, (1, 5, 3), generator=g)

    def scores(p: torch.Tensor) -> torch.Tensor:
        cs = rope.angles(p)
        return cs.rotate(q) @ cs.rotate(k).transpose(-1, -2)

    torch.testing.assert_close(
        scores(pos), scores(pos + torch.tensor([7, -3, 50])), atol=1e-4, rtol=1e-4
    )
    assert not torch.allclose(scores(pos), scores(pos * 2), atol=1e-3)


def test_adaln_block_starts_as_identity_and_needs_cond() -> None:
    blk = Block(16, 2, cond_dim=8)
    x = torch.randn(2, 5, 16)
    torch.testing.assert_close(blk(x, None, cond=torch.randn(2, 8)), x)
    with pytest.raises(ValueError, match="cond"):
        blk(x, None)


def test_fourier_frequencies_are_octaves_of_pi_and_quantisation_follows_grid() -> None:
    emb = FourierEmbed(width=6 * 10, out_dim=4, max_log2=9)  # 1024 bins
    torch.testing.assert_close(emb.freqs, math.pi * 2.0 ** torch.arange(10.0))
    p = np.random.default_rng(0).uniform(-0.5, 0.5, (200, 3))
    assert np.array_equal(quantize(torch.from_numpy(p), 64).numpy(), voxelize(p, 64))
    with pytest.raises(ValueError, match="multiple of 6"):
        FourierEmbed(width=64, out_dim=4, max_log2=9)
    for bad in ([[0.6, 0.0, 0.0]], [[float("nan"), 0.0, 0.0]]):
        with pytest.raises(ValueError, match="coordinates"):
            quantize(torch.tensor(bad), 64)


# ---------------------------------------------------------------------------- encoder
@pytest.mark.parametrize("sketch", [False, True])
def test_edges_enter_the_encoder_only_through_the_mask(
    monkeypatch: pytest.MonkeyPatch, sketch: bool
) -> None:
    model = model_with_latent(offset_sketch=sketch)
    v, e = grid_mesh()
    mu = model.encode(batch_of(v, e))[0]
    # the same graph written differently (order, orientation, duplicates): same bits
    same = np.concatenate([e[::-1, ::-1], e[:3]])
    assert torch.equal(model.encode(batch_of(v, same))[0], mu)
    # one edge changed: the latent changes
    changed = e.copy()
    changed[0] = [0, 7]
    assert not torch.allclose(model.encode(batch_of(v, changed))[0], mu, atol=1e-4)
    # no edges at all: exactly the encoder whose masked blocks see the identity mask only
    empty = model.encode(batch_of(v, np.zeros((0, 2), np.int64)))[0]

    class EyeOnly(AdjacencyMask):
        def __init__(self, edges: torch.Tensor, batch: int, n: int) -> None:
            super().__init__(edges[:0], batch, n)

    monkeypatch.setattr(tvae_module, "AdjacencyMask", EyeOnly)
    assert torch.equal(model.encode(batch_of(v, e))[0], empty)
    assert torch.equal(model.encode(batch_of(v, changed))[0], empty)


def test_decoder_never_sees_the_edges() -> None:
    model = model_with_latent()
    v, e = grid_mesh()
    z = torch.randn(1, len(v), model.config.latent_dim)
    h1 = model.decode(z, batch_of(v, e))
    h2 = model.decode(z, batch_of(v, e[:5]))
    assert torch.equal(h1, h2)


@pytest.mark.parametrize("sketch", [False, True])
def test_permuting_vertices_permutes_latents_and_adjacency(sketch: bool) -> None:
    model = model_with_latent(offset_sketch=sketch)
    if sketch:  # the randomised mu makes huge logits; keep every pair above the threshold
        model.sketch.gain.data.fill_(0.01)
    v, e = grid_mesh()
    perm = np.random.default_rng(3).permutation(len(v))
    inv = np.argsort(perm)  # new index of each old vertex
    out = model(batch_of(v, e), sample=False)
    out_p = model(batch_of(v[perm], inv[e]), sample=False)
    torch.testing.assert_close(out_p.mu[0], out.mu[0][perm], atol=1e-5, rtol=1e-4)
    n = len(v)
    f, f_p = (o.readout.mesh(0, n) if sketch else None for o in (out, out_p))
    full = decode_all_pairs(model.edge_head, out.h[0], threshold=1e-9, extra=f)
    full_p = decode_all_pairs(model.edge_head, out_p.h[0], threshold=1e-9, extra=f_p)
    assert full.num_scored == full_p.num_scored == n * (n - 1) // 2 == len(full.edges)
    adj = torch.zeros(n, n)
    adj[full.edges[:, 0], full.edges[:, 1]] = full.probs
    adj_p = torch.zeros(n, n)
    adj_p[full_p.edges[:, 0], full_p.edges[:, 1]] = full_p.probs
    adj, adj_p = adj + adj.T, adj_p + adj_p.T
    torch.testing.assert_close(adj_p, adj[perm][:, perm], atol=1e-5, rtol=1e-4)


def test_batch_with_padding_equals_each_mesh_alone_and_chunked_attention_agrees() -> None:
    model = model_with_latent()
    big, small = grid_mesh(6, 5), grid_mesh(3, 3)
    both = model(collate_meshes([big, small]), sample=False)
    for b, mesh in enumerate((big, small)):
        alone = model(batch_of(*mesh), sample=False)
        n = len(mesh[0])
        torch.testing.assert_close(both.h[b, :n], alone.h[0], atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(both.mu[b, :n], alone.mu[0], atol=1e-5, rtol=1e-4)
    chunked = model_with_latent(dense_mask_max_n=16)
    chunked.load_state_dict(model.state_dict())
    torch.testing.assert_close(
        chunked(collate_meshes([big, small]), sample=False).h, both.h, atol=1e-5, rtol=1e-4
    )


# ---------------------------------------------------------------------------- edge head
def test_edge_head_is_exactly_symmetric_and_equals_the_unfactorised_mlp() -> None:
    torch.manual_seed(4)
    model = TVAE(TVAEConfig(**{**TINY, "edge_depth": 2, "edge_rank": 4}))
    h = torch.randn(2, 9, model.edge_head.in_dim)
    ij = torch.combinations(torch.arange(9), 2)
    b = torch.randint(2, (len(ij), 1))
    fwd = torch.cat([b, ij], 1)
    rev = torch.cat([b, ij.flip(1)], 1)
    lf, lr = model.edge_head(h, fwd), model.edge_head(h, rev)
    assert torch.equal(lf, lr)
    flat = h.reshape(-1, h.shape[-1])
    naive = model.edge_head.naive_logits(flat, b[:, 0] * 9 + ij[:, 0], b[:, 0] * 9 + ij[:, 1])
    torch.testing.assert_close(lf, naive, atol=1e-5, rtol=1e-5)


def test_edge_coord_features_are_the_scaled_binned_coordinates() -> None:
    v, e = grid_mesh()
    model = TVAE(TVAEConfig(**TINY, edge_coord_scale=8.0)).eval()
    h = model(batch_of(v, e)).h[0]
    assert h.shape[-1] == model.edge_head.in_dim == TINY["width"] + 3
    centres = dequantize(quantize(torch.from_numpy(v).float(), 1024), 1024)  # in [-1, 1]
    torch.testing.assert_close(h[:, -3:], 4.0 * centres)


def test_chunked_all_pairs_decoding_equals_unchunked() -> None:
    torch.manual_seed(5)
    head = TVAE(TVAEConfig(**TINY, edge_rank=4)).edge_head  # the bilinear term included
    h = torch.randn(23, head.in_dim)
    ref = decode_all_pairs(head, h, threshold=1e-9, chunk_size=10**6)
    assert len(ref.edges) == ref.num_scored == 23 * 22 // 2
    for chunk in (1, 7, 64):
        out = decode_all_pairs(head, h, threshold=1e-9, chunk_size=chunk)
        assert torch.equal(out.edges, ref.edges)
        torch.testing.assert_close(out.probs, ref.probs, atol=1e-6, rtol=1e-6)
    listed = decode_pairs(head, h, torch.combinations(torch.arange(23), 2), 1e-9, chunk_size=5)
    assert torch.equal(listed.edges, ref.edges)
    torch.testing.assert_close(listed.probs, ref.probs, atol=1e-6, rtol=1e-6)
    # a real threshold keeps exactly the pairs at or above it
    mid = float(ref.probs.median())
    kept = decode_all_pairs(head, h, threshold=mid, chunk_size=7)
    assert torch.equal(kept.edges, ref.edges[ref.probs >= mid])
    with pytest.raises(ValueError, match="0 <= i < j"):
        decode_pairs(head, h, torch.tensor([[3, 3]]))


def test_knn_mode_scores_only_candidates_and_reports_recall() -> None:
    v, e = grid_mesh()
    torch.manual_seed(6)
    head = TVAE(TVAEConfig(**TINY)).edge_head
    h = torch.randn(len(v), head.in_dim)
    out = decode_knn(head, h, v, k=2, threshold=1e-9, true_edges=e)
    assert out.num_scored == len(out.edges) < len(v) * (len(v) - 1) // 2
    d = np.linalg.norm(v[:, None] - v[None], axis=-1) + np.eye(len(v)) * 1e9
    near = np.argsort(d, axis=1, kind="stable")[:, :2]
    reachable = {
        tuple(sorted(p)) for i in range(len(v)) for p in ((i, near[i, 0]), (i, near[i, 1]))
    }
    assert out.recall == pytest.approx(np.mean([tuple(x) in reachable for x in e.tolist()]))
    assert knn_recall(v, e, k=len(v) - 1) == 1.0


# ---------------------------------------------------------------------------- candidates
def test_candidates_cover_positives_hard_negatives_and_are_deterministic() -> None:
    v, e = grid_mesh(6, 5)
    k, r = 3, 4
    c = sample_candidates(v, e, k, r, torch.Generator().manual_seed(7))
    pairs = c.pairs.numpy()
    assert (pairs[:, 0] < pairs[:, 1]).all()  # canonical, so no self pairs
    assert len(np.unique(pairs, axis=0)) == len(pairs)
    cand = {tuple(p): lab for p, lab in zip(pairs.tolist(), c.labels.tolist(), strict=True)}
    truth = {tuple(p) for p in e.tolist()}
    assert all(cand.get(p) == 1.0 for p in truth)
    assert sum(cand.values()) == len(truth)  # every other candidate is labelled negative
    d = np.linalg.norm(v[:, None] - v[None], axis=-1)
    for i in range(len(v)):
        others = [
            j
            for j in np.argsort(d[i], kind="stable")
            if j != i and tuple(sorted((i, j))) not in truth
        ]
        assert all(cand.get(tuple(sorted((i, int(j))))) == 0.0 for j in others[:k])
    assert len(pairs) <= len(truth) + k * len(v) + r * len(v)
    again = sample_candidates(v, e, k, r, torch.Generator().manual_seed(7))
    assert torch.equal(again.pairs, c.pairs) and torch.equal(again.labels, c.labels)
    other = sample_candidates(v, e, k, r, torch.Generator().manual_seed(8))
    assert not torch.equal(other.pairs, c.pairs)
    with pytest.raises(ValueError, match="self loop"):
        sample_candidates(v, np.array([[2, 2]]), k, r, torch.Generator())
    with pytest.raises(ValueError, match="out of range"):
        sample_candidates(v, np.array([[0, len(v)]]), k, r, torch.Generator())


# ---------------------------------------------------------------------------- losses
def test_asymmetric_focal_loss_matches_hand_computation() -> None:
    logits = torch.tensor([2.0, -1.0, 0.5, -4.0])
    targets = torch.tensor([1.0, 0.0, 0.0, 1.0])

    def sig(x: float) -> float:
        return 1 / (1 + math.exp(-x))

    def pos(x: float) -> float:
        return -(1 - sig(x)) * math.log(sig(x))

    def neg(x: float) -> float:
        pm = max(sig(x) - 0.05, 0.0)
        return -(pm**4) * math.log(1 - pm)

    expected = (pos(2.0) + neg(-1.0) + neg(0.5) + pos(-4.0)) / 2  # two positives
    assert float(asymmetric_focal_loss(logits, targets)) == pytest.approx(expected, rel=1e-6)
    # a negative below the clip margin costs exactly nothing
    assert float(asymmetric_focal_loss(torch.tensor([-5.0]), torch.tensor([0.0]))) == 0.0
    with pytest.raises(ValueError, match="differ"):
        asymmetric_focal_loss(logits, targets[:2])


def test_gaussian_kl_known_values() -> None:
    mu = torch.tensor([[1.0, 0.0]])
    logvar = torch.tensor([[0.0, math.log(2.0)]])
    expected = 0.5 * 1.0 + 0.5 * (2.0 - 1.0 - math.log(2.0))
    assert float(gaussian_kl(mu, logvar)[0]) == pytest.approx(expected, rel=1e-6)
    assert float(gaussian_kl(torch.zeros(3, 4), torch.zeros(3, 4)).abs().max()) == 0.0


# ---------------------------------------------------------------------------- model
def test_loss_is_deterministic_and_trains_every_parameter() -> None:
    v, e = grid_mesh()
    losses = []
    for _ in range(2):
        torch.manual_seed(9)
        model = TVAE(TVAEConfig(**TINY)).train()
        batch = collate_meshes([(v, e)], 3, 2, torch.Generator().manual_seed(1))
        out = model_loss(model, batch, generator=torch.Generator().manual_seed(2))
        out["loss"].backward()
        losses.append(out["loss"])
    assert torch.equal(losses[0], losses[1])
    assert all(p.grad is not None for p in model.parameters())
    # the trainer's interface: same loss through loss_fn(net, batch)
    torch.manual_seed(3)
    loss, metrics = loss_fn(model.eval(), batch)
    assert set(metrics) == {"asl", "kl"} and loss.item() > 0
    assert loss.item() == pytest.approx(model_loss(model, batch)["loss"].item(), rel=1e-6)
    with pytest.raises(ValueError, match="candidate pairs"):
        model_loss(model, batch_of(v, e))


def test_focal_knobs_reach_the_loss() -> None:
    """``focal_gamma_neg = focal_gamma_pos = focal_clip = 0`` is BCE summed per positive."""
    v, e = grid_mesh()
    torch.manual_seed(9)
    cfg = TVAEConfig(**TINY, kl_weight=0.0, focal_gamma_neg=0, focal_gamma_pos=0, focal_clip=0)
    model = TVAE(cfg).eval()
    batch = collate_meshes([(v, e)], 3, 2, torch.Generator().manual_seed(1))
    logits = model(batch).logits
    bce = torch.nn.functional.binary_cross_entropy_with_logits(
        logits, batch.labels, reduction="sum"
    )
    expected = bce / batch.labels.sum()
    assert float(model_loss(model, batch)["loss"]) == pytest.approx(float(expected), rel=1e-5)
    focal = TVAE(TVAEConfig(**TINY, kl_weight=0.0)).eval()
    focal.load_state_dict(model.state_dict())
    assert float(model_loss(focal, batch)["loss"]) < float(expected)  # the focal terms discount


def test_deterministic_ablation_has_no_encoder_and_ignores_edges() -> None:
    torch.manual_seed(10)
    model = TVAE(TVAEConfig(**TINY, deterministic=True)).eval()
    assert not any(
        n.startswith(("encoder", "enc_", "to_latent")) for n, _ in model.named_parameters()
    )
    v, e = grid_mesh()
    out = model(batch_of(v, e))
    assert out.mu is None and torch.equal(out.h, model(batch_of(v, e[:3])).h)
    batch = collate_meshes([(v, e)], 3, 2, torch.Generator().manual_seed(1))
    assert float(model_loss(model, batch)["kl"]) == 0.0
    with pytest.raises(RuntimeError, match="no encoder"):
        model.encode(batch)


def test_save_load_roundtrip(tmp_path: Path) -> None:
    model = model_with_latent(pair_mode="knn", infer_knn_k=4)
    v, e = grid_mesh()
    save_model(model, tmp_path, "tvae")
    loaded = load_model(tmp_path, "tvae").eval()
    assert isinstance(loaded, TVAE) and loaded.config == model.config
    a, b = model.reconstruct(v, e), loaded.reconstruct(v, e)
    assert torch.equal(a.edges, b.edges) and torch.equal(a.probs, b.probs)
    assert a.recall is not None
    # a checkpoint written while sketch_k / sketch_ridge were settings loads as the same model
    path = tmp_path / "tvae.json"
    meta = json.loads(path.read_text())
    meta["args"]["config"].update(sketch_k=4, sketch_ridge=0.05)
    path.write_text(json.dumps(meta))
    assert load_model(tmp_path, "tvae").config == model.config
    meta["args"]["config"]["sketch_k"] = 6  # a value the code no longer honours
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="sketch_k is no longer a setting"):
        load_model(tmp_path, "tvae")


def test_bad_batches_are_rejected() -> None:
    v, e = grid_mesh()
    with pytest.raises(ValueError, match="padding"):
        TopoBatch(
            torch.zeros(1, 4, 3),
            torch.tensor([[True, True, True, False]]),
            torch.tensor([[0, 0, 3]]),
        )
    with pytest.raises(ValueError, match="coordinates"):
        model_with_latent()(batch_of(v * 3, e))
    with pytest.raises(ValueError, match="divisible"):
        TVAEConfig(width=30, heads=4)


def test_threshold_calibration_picks_the_best_mean_f1_cut() -> None:
    # two true edges at 0.9 and 0.7, non-edges at 0.6, 0.5, 0.2: only a cut in (0.6, 0.7]
    # keeps both edges and nothing else; the lowest grid point there is 0.625
    probs = np.array([0.9, 0.7, 0.6, 0.5, 0.2])
    curve = f1_curve(probs, np.array([True, True, False, False, False]), num_true=2)
    assert curve.max() == 1.0
    assert best_threshold([curve]) == pytest.approx(0.625)
    # a second mesh whose edge sits at 0.55 pulls the mean optimum below 0.6
    other = f1_curve(np.array([0.55]), np.array([True]), num_true=1)
    assert best_threshold([curve, other, other]) < 0.55
    with pytest.raises(ValueError, match="no items"):
        best_threshold([])


def test_class_defaults_equal_params_yaml() -> None:
    """`TVAEConfig()` is the model params.yaml trains, so code and pipeline cannot drift."""
    yaml_tvae = load_params(ROOT / "params.yaml").tvae
    assert TVAEConfig().model_dump() == yaml_tvae.model_dump()


def test_paper_scale_parameter_count_is_about_180m() -> None:
    with torch.device("meta"):
        model = TVAE(TVAEConfig.paper())
    count = sum(p.numel() for p in model.parameters() if p.requires_grad)
    assert abs(count - 180e6) / 180e6 < 0.2, count


# ---------------------------------------------------------------------------- overfit
@pytest.mark.slow
def test_overfits_a_real_quad_mesh_to_edge_f1_one() -> None:
    mesh = load_obj(FOX)
    v, e = normalise(mesh.vertices), mesh.edges()
    assert mesh.counts()["num_quad"] > mesh.counts()["num_tri"]  # quad-dominant
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the CPU is shared; one thread is faster than oversubscribing
    try:
        torch.manual_seed(0)
        cfg = TVAEConfig(
            width=64, heads=4, enc_depth=4, dec_depth=2, fourier_width=48, kl_weight=1e-6
        )
        model = TVAE(cfg)
        opt = torch.optim.Adam(model.parameters(), lr=5e-3)
        gen = torch.Generator().manual_seed(0)
        truth = {tuple(x) for x in e.tolist()}
        f1 = 0.0
        for step in range(1, 401):
            model.train()
            batch = collate_meshes([(v, e)], cfg.knn_k, 32, gen)
            loss = model_loss(model, batch)["loss"]
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step % 25 == 0:
                pred = model.eval().reconstruct(v, e)
                found = {tuple(x) for x in pred.edges.tolist()}
                f1 = 2 * len(found & truth) / (len(found) + len(truth))
                if f1 == 1.0:
                    break
    finally:
        torch.set_num_threads(threads)
    assert f1 == 1.0, f"edge F1 {f1:.4f} after {step} steps"
    # exact face recovery from the predicted graph: every authored triangle and quad, and
    # nothing else (the fox's six n-gons are beyond the default max_face_sides = 4)
    faces = recover_faces(v, pred.edges.numpy(), pred.probs.numpy())
    authored = {frozenset(p.tolist()) for p in mesh.polygons() if len(p) <= 4}
    assert {frozenset(f) for f in faces} == authored


def test_fresh_posterior_is_near_deterministic() -> None:
    """z must carry signal from step 0 (see INIT_LOGVAR), else the decoder learns to ignore it."""
    from lato2.tvae.model import INIT_LOGVAR

    torch.manual_seed(0)
    m = TVAE(TVAEConfig(width=32, heads=2, enc_depth=2, dec_depth=1, fourier_width=12))
    v = torch.rand(10, 3).numpy() - 0.5
    b = collate_meshes([(v, np.array([[0, 1], [1, 2], [2, 3]]))])
    mu, logvar = m.encode(b)
    assert torch.allclose(logvar, torch.full_like(logvar, INIT_LOGVAR))
    assert float(mu.detach().abs().max()) > 0


def test_rope_base_sets_the_rotary_frequencies() -> None:
    """``tvae.rope_base`` reaches the model: per-axis frequencies ``base^(-k/F)``."""
    for base in (10000.0, 100.0):
        m = TVAE(TVAEConfig(width=64, heads=4, rope_base=base))
        half = m.rope.half
        want = base ** (-torch.arange(half, dtype=torch.float32) / half)
        torch.testing.assert_close(m.rope.inv_freq, want)
    with pytest.raises(ValueError, match="rope_base"):
        TVAEConfig(rope_base=1.0)


# ---------------------------------------------------------------------------- offset sketch
def _rank_auc(scores: torch.Tensor, labels: torch.Tensor) -> float:
    """Rank AUC of positives over negatives (ties are not expected with float scores)."""
    y = labels.bool()
    rank = torch.empty_like(scores)
    rank[torch.argsort(scores)] = torch.arange(len(scores), dtype=scores.dtype)
    pos, neg = int(y.sum()), int((~y).sum())
    return float((rank[y].sum() - pos * (pos - 1) / 2) / (pos * neg))


def test_masked_sum_equals_dense_mask_product() -> None:
    v, e = grid_mesh(5, 4)
    b = batch_of(v, e)
    adj = AdjacencyMask(b.edges, 1, len(v))
    vals = torch.randn(1, len(v), 6)
    dense = adj.rows(0, len(v))[:, 0].float()
    for chunk in (3, 64):
        torch.testing.assert_close(adj.masked_sum(vals, chunk), dense @ vals)


def test_offset_sketch_pair_term_factorises_exactly() -> None:
    """The factorised readout that every decoding path scores (per pair, and in all-pairs
    blocks) equals the per-pair formula ``g env (<z_i, P phi(d_ij)> + <z_j, P phi(d_ji)>)``."""
    torch.manual_seed(11)
    model = TVAE(TVAEConfig(**TINY, offset_sketch=True)).eval()
    v, e = grid_mesh(6, 5)
    b = collate_meshes([(v, e), grid_mesh(3, 3)], 3, 2, torch.Generator().manual_seed(0))
    out = model(b, sample=False)
    frame = model.sketch_frame(b)
    xq, scale = frame.x, frame.scale
    ref = model.sketch.pair_term(out.z, frame, b.pairs)
    assert ref.abs().max() > 0.1
    torch.testing.assert_close(
        out.logits - model.edge_head(out.h, b.pairs), ref, atol=1e-4, rtol=1e-4
    )
    n = len(v)
    one = out.readout.mesh(0, b.num_vertices)
    full = decode_all_pairs(model.edge_head, out.h[0, :n], threshold=1e-9, extra=one)
    assert len(full.edges) == n * (n - 1) // 2
    for chunk in (5, 10**6):
        listed = decode_pairs(model.edge_head, out.h[0, :n], full.edges, 1e-9, chunk, extra=one)
        torch.testing.assert_close(listed.probs, full.probs, atol=1e-6, rtol=1e-5)
    mine = b.pairs[b.pairs[:, 0] == 0]
    lo, hi = torch.minimum(mine[:, 1], mine[:, 2]), torch.maximum(mine[:, 1], mine[:, 2])
    at = torch.searchsorted(full.edges[:, 0] * n + full.edges[:, 1], lo * n + hi)
    torch.testing.assert_close(
        full.probs[at], torch.sigmoid(out.logits[b.pairs[:, 0] == 0]), atol=1e-5, rtol=1e-4
    )
    # the envelope: a pair 4+ local spacings apart reads nothing once rho is half a spacing
    far = torch.tensor([[0, 0, n - 1]])
    local = frame.local[0, 0] * frame.local[0, n - 1]
    assert float(((xq[0, 0] - xq[0, n - 1]).norm() / scale[0]) / local.sqrt()) > 4
    assert model.sketch.pair_term(out.z, frame, far).abs().item() > 1e-3
    model.sketch.log_radius.data.fill_(math.log(0.5))
    assert model.sketch.pair_term(out.z, frame, far).abs().item() < 1e-9


def test_offset_sketch_finds_a_real_meshes_edges_before_training() -> None:
    """At init the latent is the sketch alone and its matched filter already ranks the true
    edges of a real mesh above its hard (kNN) and random negatives."""
    mesh = load_obj(ROOT / "data/raw/quaternius_animals_red_fox.obj")
    v, e = normalise(mesh.vertices), mesh.edges()
    torch.manual_seed(0)
    model = TVAE(TVAEConfig(offset_sketch=True)).eval()
    b = collate_meshes([(v, e)], 16, 8, torch.Generator().manual_seed(0))
    out = model(b, sample=False)
    frame = model.sketch_frame(b)
    assert _rank_auc(model.sketch.pair_term(out.z, frame, b.pairs), b.labels) > 0.9
    off = TVAE(TVAEConfig(offset_sketch=False)).eval()
    assert off.sketch is None and off(b, sample=False).readout is None


def test_deterministic_ablation_turns_the_sketch_off() -> None:
    """``-S tvae.deterministic=true`` alone must give the Table 5 model: no latent, no sketch."""
    v, e = grid_mesh()
    model = TVAE(TVAEConfig(**TINY, deterministic=True, offset_sketch=True)).eval()
    out = model(collate_meshes([(v, e)], 3, 2, torch.Generator().manual_seed(0)))
    assert model.sketch is None and out.z is None and out.readout is None
    assert out.logits is not None


def test_sketch_frame_neighbours_match_a_kd_tree_and_skip_padding() -> None:
    from lato2.tvae.knn import knn_indices
    from lato2.tvae.offset_sketch import sketch_frame

    big, small = grid_mesh(6, 5), grid_mesh(2, 2)  # 30 and 4 vertices
    b = collate_meshes([big, small])
    f = sketch_frame(b.coords, b.valid, 4, 8, chunk=7)
    assert f.nbr.shape == (2, 30, 8)
    d_ours = (b.coords[0, :, None] - b.coords[0][f.nbr[0]]).norm(dim=-1)
    ref = knn_indices(big[0], 8)
    d_ref = np.linalg.norm(big[0][:, None] - big[0][ref], axis=-1)
    np.testing.assert_allclose(d_ours.numpy(), d_ref, atol=1e-6)  # same distances (ties)
    # the 4-vertex mesh has only 3 others: the rest are flagged, and padding is never used
    assert f.nbr_ok[0].all() and (f.nbr_ok[1, :4].sum(1) == 3).all()
    assert (f.nbr[1, :4][f.nbr_ok[1, :4]] < 4).all()
    # spacing: median over vertices of the mean distance to the 4 nearest
    mean4 = np.sort(np.linalg.norm(big[0][:, None] - big[0][None], axis=-1), 1)[:, 1:5].mean(1)
    assert float(f.scale[0]) == pytest.approx(np.median(mean4), rel=1e-5)
    torch.testing.assert_close(f.local[0], torch.from_numpy(mean4 / np.median(mean4)).float())


def test_least_squares_sketch_beats_the_plain_sum_at_init() -> None:
    """Whitening by each vertex's candidate codes cuts the cross-talk (offset_sketch.py)."""
    mesh = load_obj(ROOT / "data/raw/quaternius_animals_red_fox.obj")
    v, e = normalise(mesh.vertices), mesh.edges()
    b = collate_meshes([(v, e)], 16, 0, torch.Generator().manual_seed(0))
    aucs = []
    for k in (0, 64):
        torch.manual_seed(0)
        model = TVAE(TVAEConfig(offset_sketch=True, latent_dim=32, sketch_solve_k=k)).eval()
        out = model(b, sample=False)
        aucs.append(
            _rank_auc(model.sketch.pair_term(out.z, model.sketch_frame(b), b.pairs), b.labels)
        )
    assert 1 - aucs[1] < 0.5 * (1 - aucs[0]), aucs  # measured: 0.9901 -> 0.9997
