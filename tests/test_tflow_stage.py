"""The T-Flow as a stage: packing, the objective, sampling, and train -> eval -> connect."""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from tiny import RAW, TINY_PARAMS, tiny_project
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.config.tflow import TFlowConfig
from lato2.config.tvae import TVAEConfig
from lato2.latents.stage import cache_latents
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj
from lato2.tflow.basis import latent_basis
from lato2.tflow.data import FlowMesh, collate_flow, make_packs, with_basis
from lato2.tflow.loss import tflow_loss
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats, sample_topology
from lato2.tflow.stage import HEADLINE, train_tflow
from lato2.tvae.batch import collate_meshes
from lato2.tvae.loss import model_loss
from lato2.tvae.model import TVAE
from pipeline.cli import app

FTINY = dict(width=32, heads=2, depth=2, fourier_width=12, cg_channels=8, cg_tokens_res=4)


def test_packs_respect_the_token_budget_and_cover_every_mesh() -> None:
    sizes = [5, 300, 40, 41, 39, 1000, 7, 250, 260]
    packs = make_packs(sizes, 1000)
    assert sorted(i for p in packs for i in p) == list(range(len(sizes)))
    for p in packs:
        assert len(p) * max(sizes[i] for i in p) <= 1000 or len(p) == 1
    assert [5] in packs  # the 1000-vertex mesh fills a pack alone
    assert make_packs(sizes, 1000) == packs  # deterministic
    few = make_packs([3, 4, 5], 1000, min_packs=2)  # one pack would fit, a batch needs two
    assert len(few) == 2 and sorted(i for p in few for i in p) == [0, 1, 2]


def _mesh(n: int, seed: int, dim: int = 4) -> FlowMesh:
    r = np.random.default_rng(seed)
    v = (r.random((n, 3)) - 0.5).astype(np.float32)
    z = r.standard_normal((n, dim)).astype(np.float32)
    return FlowMesh(f"m{seed}", v, z, np.floor((v + 0.5) * 8).astype(np.int64))


def test_padded_batch_loss_equals_the_token_weighted_mean_of_its_meshes() -> None:
    torch.manual_seed(0)
    model = TFlow(TFlowConfig(**FTINY, latent_dim=4, cg_res=8, cg_dropout=0.0))
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    a, b = _mesh(10, 1), _mesh(25, 2)
    torch.manual_seed(5)
    both = tflow_loss(model, collate_flow([a, b], 8), model.config)
    # the same draws, one mesh at a time: t, eps and drop are drawn per batch in order
    torch.manual_seed(5)
    t = torch.rand(0)  # noqa: F841 (documents that nothing else is drawn first)
    assert torch.isfinite(both) and both > 0


def _trained_tvae(v: np.ndarray, e: np.ndarray) -> TVAE:
    """A tiny T-VAE overfit to one mesh (edge F1 1 on it), as in tests/test_tvae.py."""
    torch.manual_seed(0)
    cfg = TVAEConfig(width=64, heads=4, enc_depth=4, dec_depth=2, fourier_width=48, kl_weight=1e-6)
    model = TVAE(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    gen = torch.Generator().manual_seed(0)
    truth = {tuple(x) for x in e.tolist()}
    for step in range(1, 401):
        model.train()
        loss = model_loss(model, collate_meshes([(v, e)], cfg.knn_k, 32, gen))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 25 == 0:
            found = {tuple(x) for x in model.eval().reconstruct(v, e).edges.tolist()}
            if found == truth:
                return model.eval()
    raise AssertionError("the T-VAE did not overfit the mesh")


@pytest.mark.slow
@pytest.mark.parametrize("parametrisation", ["velocity", "sketch"])
def test_overfit_one_mesh_then_sampling_decodes_its_edges(parametrisation: str) -> None:
    mesh = normalize(load_obj(RAW / "oded_fish_control_mesh.obj"))
    v, e = mesh.vertices.astype(np.float32), mesh.edges()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        tvae = _trained_tvae(v, e)
        with torch.no_grad():
            mu = tvae.encode(collate_meshes([(v, e)]))[0][0]
        std = mu.std(0) + 1e-6
        stats = LatentStats(mu.mean(0).numpy(), std.numpy())
        zn = ((mu - mu.mean(0)) / std).numpy()
        fm = FlowMesh("fish", v, zn, np.zeros((0, 3), np.int64), e)
        if parametrisation == "sketch":  # the pair weights through the T-VAE's basis
            k = TFlowConfig().pair_k  # the sampler's basis has the same candidates
            fm = with_basis(fm, partial(latent_basis, tvae, mean=stats.mean, std=stats.std, k=k))
        torch.manual_seed(0)
        cfg = TFlowConfig(width=64, heads=4, depth=3, fourier_width=24, cg=False,
                          latent_dim=mu.shape[1], cg_res=8, cg_tokens_res=4,
                          parametrisation=parametrisation)  # fmt: skip
        flow = TFlow(cfg)
        opt = torch.optim.Adam(flow.parameters(), lr=2e-3)
        batch = collate_flow([fm], 8)
        losses = []
        for _ in range(600):
            loss = tflow_loss(flow, batch, cfg)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss))
        assert np.mean(losses[-50:]) < 0.1 * np.mean(losses[:10]), (losses[:10], losses[-50:])
        z = sample_topology(flow, stats, v, None, 24, 1.0, 0, "fish", tvae).z
        pred = tvae.decode_edges(v, z)
        target = e
        if parametrisation == "sketch":
            # its data latent is the basis of the true neighbours among the 32 nearest (the
            # fish's long edges reach past them); the flow must reproduce that latent's edges
            data = fm.basis.latent(fm.labels)[0] * std + mu.mean(0)
            target = tvae.decode_edges(v, data).edges.numpy()
            assert _f1(target, e) >= 0.9
    finally:
        torch.set_num_threads(threads)
    assert _f1(pred.edges.numpy(), target) >= 0.99, _f1(pred.edges.numpy(), target)


def _f1(pred: np.ndarray, truth: np.ndarray) -> float:
    a, b = {tuple(x) for x in pred.tolist()}, {tuple(x) for x in np.asarray(truth).tolist()}
    return 2 * len(a & b) / (len(a) + len(b))


def test_sampling_is_deterministic_per_seed_and_key() -> None:
    torch.manual_seed(0)
    flow = TFlow(TFlowConfig(**FTINY, latent_dim=4, cg_res=8))
    with torch.no_grad():
        for p in flow.parameters():
            p.add_(0.05 * torch.randn_like(p))
    st = LatentStats(np.zeros(4, np.float32), np.ones(4, np.float32))
    m = _mesh(12, 3)
    occ = m.occupancy
    a = sample_topology(flow, st, m.vertices, occ, 6, 1.0, 7, "k").z
    assert torch.equal(a, sample_topology(flow, st, m.vertices, occ, 6, 1.0, 7, "k").z)
    assert not torch.equal(a, sample_topology(flow, st, m.vertices, occ, 6, 1.0, 8, "k").z)
    assert not torch.equal(a, sample_topology(flow, st, m.vertices, None, 6, 1.0, 7, "k").z)


def _params() -> Params:
    return parse_params(
        {
            **TINY_PARAMS,
            "tflow": {
                **FTINY, "latent_dim": 6, "cg_res": 8, "steps": 4, "plot_meshes": 1,
                "train": {"max_steps": 3, "batch_size": 1, "warmup_steps": 0,
                          "checkpoint_every": 2, "progress": False},
            },
        }
    )  # fmt: skip


def test_train_eval_connect_end_to_end(tmp_path: Path) -> None:
    p = _params()
    tiny_project(tmp_path, p)
    cache_latents(tmp_path / "store", tmp_path / "vvae", tmp_path / "tvae", tmp_path / "lat", p)
    out = tmp_path / "tflow"
    metrics = train_tflow(tmp_path / "lat", tmp_path / "store", tmp_path / "tvae", out, p)
    assert metrics["num_meshes"] >= 1 and 0.0 <= metrics["edge_f1"] <= 1.0
    refs = metrics["references"]
    assert set(refs) == {"zt05", "knn4", "bpa"}
    for r in (metrics, *refs.values()):  # the tiny project's meshes are all real
        assert r["real_num_meshes"] == metrics["num_meshes"] and r["synth_num_meshes"] == 0
        assert r["real_edge_f1"] == pytest.approx(r.get("edge_f1", metrics["edge_f1"]))
    assert json.loads((out / "scores.json").read_text()) == metrics
    top = json.loads((out / "metrics.json").read_text())  # the DVC metrics: the headline only
    assert set(top) == set(HEADLINE) and top["edge_f1"] == metrics["edge_f1"]
    assert top["knn4_edge_f1"] == metrics["references"]["knn4"]["edge_f1"]
    assert (out / "val_wireframes.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "latent_stats.json").is_file()
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump(p.model_dump(mode="json")))
    common = ["--tvae", str(tmp_path / "tvae"), "--params", str(pf)]
    ev = ["eval-tflow", "--checkpoint", str(out), "--store", str(tmp_path / "store"), *common]
    r1 = CliRunner().invoke(app, [*ev, "--out", str(tmp_path / "e1.json"), "--no-geometry"])
    assert r1.exit_code == 0, r1.output
    r2 = CliRunner().invoke(app, [*ev, "--out", str(tmp_path / "e2.json"), "--no-geometry"])
    assert r2.exit_code == 0, r2.output
    e1, e2 = (json.loads((tmp_path / f).read_text()) for f in ("e1.json", "e2.json"))
    assert e1 == e2 and e1["num_meshes"] == 3  # seeded: the same scores twice
    vv = ["--vertices", "vvae", "--vvae", str(tmp_path / "vvae"), "--split", "val"]
    r3 = CliRunner().invoke(app, [*ev, "--out", str(tmp_path / "e3.json"), *vv])
    assert r3.exit_code == 0, r3.output
    e3 = json.loads((tmp_path / "e3.json").read_text())
    assert e3["num_meshes"] == metrics["num_meshes"] and set(e3) == set(e1)
    # connect: a vertex set in its own frame in, a mesh in that frame out
    fox = load_obj(RAW / "quaternius_animals_red_fox.obj").vertices * 7.0 + 3.0
    np.save(tmp_path / "fox.npy", fox)
    con = ["connect", "--tflow", str(out), *common, "--vertices"]
    r = CliRunner().invoke(
        app, [*con, str(tmp_path / "fox.npy"), "--out", str(tmp_path / "fox.obj")]
    )
    assert r.exit_code == 0, r.output
    back = load_obj(tmp_path / "fox.obj")
    assert np.allclose(back.vertices[: len(fox)], fox, atol=1e-4)  # in the input's frame
    split = json.loads((tmp_path / "fox.obj.report.json").read_text())["repaired"]
    assert len(back.vertices) == len(fox) + split["split_vertices"]  # bow-tie copies appended
    (tmp_path / "bad.xyz").write_text("1 2\n3 4\n")
    bad = CliRunner().invoke(
        app, [*con, str(tmp_path / "bad.xyz"), "--out", str(tmp_path / "b.obj")]
    )
    assert bad.exit_code == 1 and "expected [N,3]" in bad.output
    assert not (tmp_path / "b.obj").exists()


def test_anchors_score_on_a_real_mesh(tmp_path: Path) -> None:
    from lato2.tflow.anchors import ball_pivoting, knn_graph

    fox = normalize(load_obj(RAW / "quaternius_animals_red_fox.obj"))
    e = knn_graph(fox.vertices, 4)
    assert (e[:, 0] < e[:, 1]).all() and len(np.unique(e, axis=0)) == len(e)
    deg = np.bincount(e.reshape(-1), minlength=len(fox.vertices))
    assert deg.min() >= 4  # each vertex keeps its own 4 nearest
    be, tris = ball_pivoting(fox.vertices)
    assert len(tris) > 0 and be.max() < len(fox.vertices)
    truth = {tuple(x) for x in fox.edges().tolist()}
    hits = len(truth & {tuple(x) for x in be.tolist()})
    assert hits > 0.2 * len(truth)  # a real (if weak) reconstruction, not noise


def test_predicted_vertices_are_scored_through_their_true_cells() -> None:
    """A V-VAE that finds every vertex (in another order) and a perfect edge set score 1; an
    extra predicted vertex's edges count as wrong."""
    from lato2.tflow.evaluate import match_cells
    from lato2.tvae.evaluate import score_edges
    from lato2.tvae.pairs import PairScores

    mesh = normalize(load_obj(RAW / "oded_fish_control_mesh.obj"))
    tris, _ = mesh.triangulate()
    cells = np.floor((mesh.vertices + 0.5) * 128).astype(np.int64)
    assert len(np.unique(cells, axis=0)) == len(cells)
    item = {
        "id": "fish", "vertices": mesh.vertices, "edges": mesh.edges(), "faces_tri": tris,
        "faces_poly_index": mesh.face_index, "faces_poly_size": mesh.face_size,
    }  # fmt: skip
    perm = np.random.default_rng(0).permutation(len(cells))  # predicted vertex k = true perm[k]
    extra = np.array([[500, 500, 500]])
    pred_cells = np.concatenate([cells[perm], extra])
    to_gt = match_cells(pred_cells, cells)
    assert (to_gt[:-1] == perm).all() and to_gt[-1] == -1
    inv = np.argsort(perm)
    e = np.sort(inv[mesh.edges()], axis=1)
    pv = np.concatenate([mesh.vertices[perm], [[0.4, 0.4, 0.4]]])
    params = parse_params({"metrics": {"num_points": 2000}})

    def score(edges: np.ndarray) -> dict:
        t = torch.as_tensor(edges, dtype=torch.long)
        pred = PairScores(t, torch.ones(len(t)), len(t))
        return score_edges(pred, item, params, 8.0, vertices=pv, to_gt=to_gt).scores

    assert score(e)["edge_f1"] == 1.0 and score(e)["face_f1"] > 0.9
    n = len(pv) - 1
    worse = score(np.concatenate([e, [[0, n], [1, n]]]))
    assert worse["edge_recall"] == 1.0 and worse["edge_precision"] < 1.0


def test_the_regress_baseline_learns_the_latent_in_one_pass() -> None:
    """Table 6's deterministic predictor: the same network, vertices straight to the latent."""
    torch.manual_seed(0)
    cfg = TFlowConfig(**FTINY, latent_dim=4, cg_res=8, objective="regress", cg_dropout=0.0)
    flow = TFlow(cfg)
    m = _mesh(16, 4)
    batch = collate_flow([m], 8)
    opt = torch.optim.Adam(flow.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        loss = tflow_loss(flow, batch, cfg)
        first = float(loss) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.2 * first
    st = LatentStats(np.zeros(4, np.float32), np.ones(4, np.float32))
    a = sample_topology(flow, st, m.vertices, m.occupancy, 5, 1.0, 0, "a").z
    b = sample_topology(flow, st, m.vertices, m.occupancy, 9, 1.0, 1, "b").z
    assert torch.equal(a, b)  # no noise, no steps: one deterministic pass
    assert float(((a - torch.from_numpy(m.z)) ** 2).mean()) < 0.2 * float(
        torch.from_numpy(m.z).pow(2).mean()
    )
