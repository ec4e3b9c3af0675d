"""V-VAE: point-order invariance, teacher forcing / top-1 forcing, loss, ablations, paper-scale
size, overfitting one mesh, and the train-vvae / eval-vvae stages on tiny stores."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lato2.config import Params, ParamsError, parse_params
from lato2.config.vvae import VVAEConfig
from lato2.data import open_store
from lato2.data.dataset import as_tensors, collate
from lato2.data.store_write import sample_folders
from lato2.data.vdf import CONDITION_MODE
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.nn.io import load_model
from lato2.tvae.stage import torch_threads
from lato2.vvae.batch import TRAIN_KEYS, model_inputs, subsample_points
from lato2.vvae.evaluate import METRIC_KEYS, score_mesh
from lato2.vvae.loss import vvae_loss
from lato2.vvae.model import VVAE, decoded_vertices, surface_cloud
from lato2.vvae.stage import eval_vvae, train_vvae
from pipeline.cli import app

# committed meshes (data/raw/README.md): no machine-specific path
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
MESHES = ("oded_fish_control_mesh", "oded_spot_control_mesh", "quaternius_animals_red_fox")
FINE, LATENT = 32, 8
TINY = dict(
    point_width=16,
    enc_base_channels=16,
    enc_max_channels=32,
    width=32,
    heads=2,
    enc_depth=1,
    dec_depth=1,
    dec_base_channels=16,
    dec_max_channels=32,
    cross_heads=2,
)


def _params(store_train: dict | None = None, **vvae) -> Params:
    train = {"batch_size": 2, "max_steps": 4, "checkpoint_every": 2, "progress": False}
    return parse_params(
        {
            "seed": 3,
            "sample": {"num_points": 1024, "workers": 1},
            "grid": {"fine_res": FINE, "latent_res": LATENT},
            "split": {"val_fraction": 0.4, "test_fraction": 0.0},
            "vvae": {**TINY, **vvae, "train": {**train, **(store_train or {})}},
        }
    )


def _store(root: Path, names: tuple[str, ...], salt: str = "") -> Path:
    folder = root / "src"
    (folder / "meshes").mkdir(parents=True)
    for n in names:
        save_obj(folder / "meshes" / f"{n}.obj", normalize(load_obj(RAW / f"{n}.obj")))
    rows = "".join(f"{n},test,ok\n" for n in names)
    (folder / "manifest.csv").write_text("id,source,status\n" + rows)
    p = _params()
    p = p.model_copy(update={"split": p.split.model_copy(update={"salt": salt})})
    sample_folders([folder], root / "store", p)
    return root / "store"


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _store(tmp_path_factory.mktemp("vvae"), MESHES)


def _batch(store: Path, n: int = 2) -> dict:
    s = open_store(store)
    items = [s.get(i, keys=TRAIN_KEYS) for i in range(n)]
    return collate([as_tensors(it) for it in items])


def _model(**over: object) -> VVAE:
    torch.manual_seed(0)
    return VVAE(VVAEConfig(**{**TINY, **over}), FINE, LATENT)


def test_encoder_ignores_point_order(store: Path) -> None:
    b = _batch(store)
    m = _model().eval()
    kw, _ = model_inputs(b, FINE)
    perm = torch.randperm(len(b["points"]), generator=torch.Generator().manual_seed(1))
    kw_p = {
        **kw,
        **{k: kw[k][perm] for k in ("points", "normals", "vdf", "vdf_mode", "points_batch")},
    }
    with torch.no_grad():
        a, p = m.encode(**kw), m.encode(**kw_p)
    assert torch.equal(a.mu.coords, p.mu.coords)
    torch.testing.assert_close(a.mu.feats, p.mu.feats, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(a.logvar, p.logvar, atol=1e-5, rtol=1e-4)


def test_teacher_forcing_keeps_exactly_true_children(store: Path) -> None:
    b = _batch(store)
    m = _model()
    kw, t = model_inputs(b, FINE)
    d = m(**kw, targets=t).decoded
    # the truth at each level, from the batch alone (not through VertexTargets): the
    # ancestors of the mesh's fine vertex cells
    fine = torch.cat([b["fine_coords_batch"][:, None].long(), b["fine_coords"].long()], 1)
    assert [lv.res for lv in d.levels] == [LATENT * 2**k for k in range(len(d.levels))]
    for lv in d.levels:
        up = FINE // lv.res
        truth = {tuple(c) for c in torch.cat([fine[:, :1], fine[:, 1:] // up], 1).tolist()}
        # the labels mark exactly the candidates that hold a vertex ...
        assert lv.labels.tolist() == [tuple(c) in truth for c in lv.coords.tolist()]
        # ... and teacher forcing keeps those and reaches every true voxel, each once
        kept = lv.coords[lv.keep].tolist()
        assert len(kept) == len(truth) and {tuple(c) for c in kept} == truth, lv.res
    assert d.levels[-1].res == FINE
    assert {tuple(c) for c in d.coords.tolist()} == {tuple(c) for c in fine.tolist()}


def test_inference_keeps_at_least_one_child_per_parent(store: Path) -> None:
    b = _batch(store)
    m = _model(prune_threshold=0.999).eval()  # an untrained net would prune almost all
    kw, _ = model_inputs(b, FINE)
    with torch.no_grad():
        d = m(**kw).decoded
    for lv in d.levels[1:]:
        per_parent = lv.keep.view(-1, 8).sum(1)
        assert bool((per_parent >= 1).all())
    for cells, pos in decoded_vertices(d, FINE):
        assert len(cells) >= 1 and np.abs(pos).max() <= 0.5


def test_count_control_decodes_exactly_n_per_sample(store: Path) -> None:
    b = _batch(store)
    m = _model(prune_threshold=0.999).eval()  # the thresholds alone keep ~1 per parent
    kw, _ = model_inputs(b, FINE)
    with torch.no_grad():
        z = m.encode(**kw).mu
        free = m.decode(z)
        counts = {n: [len(c) for c, _ in decoded_vertices(m.decode(z, num_vertices=n), FINE)]
                  for n in (5, 40, 120)}  # fmt: skip
        again = decoded_vertices(m.decode(z, num_vertices=40), FINE)
    assert counts == {5: [5, 5], 40: [40, 40], 120: [120, 120]}  # each sample, whatever its size
    for (c0, _), (c1, _) in zip(decoded_vertices(m.decode(z, num_vertices=40), FINE), again,
                                strict=True):  # fmt: skip
        assert np.array_equal(c0, c1)  # deterministic
    # the kept voxels are the final level's most probable candidates of each sample
    last = m.decode(z, num_vertices=40).levels[-1]
    for bi in range(2):
        rows = last.coords[:, 0] == bi
        lg, kp = last.logits[rows], last.keep[rows]
        assert float(lg[kp].min()) >= float(lg[~kp].max())
    # without a count the thresholds decide, as before
    assert [len(c) for c, _ in decoded_vertices(free, FINE)] != counts[120]


def test_fresh_decoder_starts_from_the_prune_prior(store: Path) -> None:
    kw, t = model_inputs(_batch(store), FINE)
    for prior in (0.01, 0.5):
        m = _model(prune_prior=prior)
        with torch.no_grad():
            levels = m(**kw, targets=t).decoded.levels
        p = torch.sigmoid(torch.cat([lv.logits for lv in levels]))
        # random head weights spread the logits around the prior's logit
        assert abs(float(p.median()) - prior) < 0.5 * max(prior, 0.05), (prior, p.median())


def test_subsample_points_per_mesh(store: Path) -> None:
    b = _batch(store)
    counts = torch.bincount(b["points_batch"])
    assert subsample_points(b, 0) is b
    torch.manual_seed(5)
    s = subsample_points(b, 300)
    assert torch.equal(torch.bincount(s["points_batch"]), torch.full_like(counts, 300))
    # rows stay aligned: each kept point keeps its own normal, VDF and mesh
    key = torch.cat([b["points"], b["points_batch"][:, None].float()], 1)
    rows = {tuple(r) for r in torch.cat([key, b["normals"], b["vdf"]], 1).tolist()}
    kept = torch.cat([s["points"], s["points_batch"][:, None].float(), s["normals"], s["vdf"]], 1)
    assert all(tuple(r) in rows for r in kept.tolist())
    torch.manual_seed(5)
    assert torch.equal(subsample_points(b, 300)["points"], s["points"])
    assert not torch.equal(subsample_points(b, 300)["points"], s["points"])  # fresh per call
    big = subsample_points(b, 10**6)  # more than a mesh has: all of it
    assert torch.equal(torch.sort(big["points"], 0).values, torch.sort(b["points"], 0).values)
    with pytest.raises(ValueError, match="per_mesh"):
        subsample_points(b, -1)


def _train_steps(m: VVAE, b: dict, steps: int, lr: float) -> list[float]:
    opt = torch.optim.AdamW(m.parameters(), lr=lr)
    kw, t = model_inputs(b, FINE)
    losses = []
    with torch_threads(1):  # two threads on a shared 2-core CPU measured ~10x slower
        for _ in range(steps):
            loss, _ = vvae_loss(m(**kw, targets=t), t, m.config)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    return losses


def test_loss_goes_down(store: Path) -> None:
    losses = _train_steps(_model(), _batch(store), 12, 3e-3)
    assert np.mean(losses[-3:]) < 0.7 * np.mean(losses[:3])


@pytest.mark.parametrize(
    "over",
    [
        {"offset_head": False},
        {"vdf_downsample": False},
        {"attention": "window", "window": 4},
        {"latent_support": "points"},
        {"vertex_pool": True},
        {"vertex_pool": True, "vdf_downsample": True, "latent_support": "points"},
        {"decoder_points": True, "vertex_pool": False, "sketch_readout": False},
    ],
)
def test_ablation_switches_build_and_run(store: Path, over: dict) -> None:
    m = _model(**over)
    b = _batch(store)
    kw, t = model_inputs(b, FINE)
    loss, metrics = vvae_loss(m(**kw, targets=t), t, m.config)
    loss.backward()
    assert torch.isfinite(loss)
    assert ("offset" in metrics) == m.config.offset_head
    if not m.config.offset_head:
        assert m.offset_head is None
    if not m.config.vdf_downsample:
        assert len(m.downs) == 0 and m.pool_res == LATENT


def test_decoder_points_read_each_samples_own_surface_points(store: Path) -> None:
    m = _model(decoder_points=True).eval()
    kw, _ = model_inputs(_batch(store), FINE)
    cloud = surface_cloud(kw)
    assert len(cloud.points) == int((kw["vdf_mode"] == CONDITION_MODE).sum()) > 0
    with torch.no_grad():
        z = m.encode(**kw).mu
        with pytest.raises(ValueError, match="surface points"):
            m.decode(z)
        first = [lv.logits for lv in m.decode(z, cloud=cloud).levels[:1]][0]
        perm = torch.randperm(len(cloud.points), generator=torch.Generator().manual_seed(2))
        shuffled = type(cloud)(cloud.points[perm], cloud.normals[perm], cloud.batch[perm])
        again = m.decode(z, cloud=shuffled).levels[0].logits
        moved = cloud.points.clone()
        moved[cloud.batch == 1] += 0.01  # sample 1's surface moves: sample 0 decodes the same
        other = m.decode(z, cloud=type(cloud)(moved, cloud.normals, cloud.batch)).levels[0]
    torch.testing.assert_close(again, first, atol=1e-5, rtol=1e-4)
    rows = z.coords[:, 0] == 0
    torch.testing.assert_close(other.logits[rows], first[rows])
    assert not torch.allclose(other.logits[~rows], first[~rows])


def test_paper_scale_parameter_count() -> None:
    with torch.device("meta"):
        m = VVAE(VVAEConfig.paper(), 1024, 64)
    n = sum(p.numel() for p in m.parameters() if p.requires_grad)
    assert abs(n - 320e6) <= 0.2 * 320e6, n


def test_paper_profile_path_runs_forward_and_backward(store: Path) -> None:
    """The paper profile's encoder path (a unit VDF, no vertex sketch, the points pooled on
    the fine grid and strided convs down to the latent grid, windowed attention) at toy
    sizes; otherwise it is only parameter-counted."""
    b = _batch(store)
    d3 = b["vdf"].view(-1, 3, 3)  # the profile's store: sample.normalize_vdf (eps 1e-8)
    b = {**b, "vdf": (d3 / d3.norm(dim=-1, keepdim=True).clamp_min(1e-8)).view(-1, 9)}
    cfg = VVAEConfig.paper(**{**TINY, "enc_depth": 2, "dec_depth": 2, "window": 4})
    assert cfg.vdf_downsample and not cfg.vertex_pool and not cfg.sketch_readout
    assert cfg.attention == "window" and cfg.enc_blocks == cfg.dec_blocks == 3
    torch.manual_seed(0)
    m = VVAE(cfg, FINE, LATENT)
    assert m.pool_res == FINE and len(m.downs) == 2 and m.vertex_pool is None  # 32 -> 16 -> 8
    kw, t = model_inputs(b, FINE)
    out = m(**kw, targets=t)
    loss, _ = vvae_loss(out, t, m.config)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    # shapes: one Gaussian per support cell; levels latent -> fine; every true fine cell
    mu, n_support = out.posterior.mu, len(kw["support"])
    assert mu.res == LATENT and mu.feats.shape == (n_support, cfg.latent_channels)
    assert out.posterior.logvar.shape == mu.feats.shape
    assert {tuple(c) for c in mu.coords.tolist()} == {tuple(c) for c in kw["support"].tolist()}
    d = out.decoded
    assert [lv.res for lv in d.levels] == [8, 16, 32]
    assert all(lv.logits.shape == (len(lv.coords),) for lv in d.levels)
    n_fine = len(b["fine_coords"])
    assert d.coords.shape == (n_fine, 4) and d.offsets.shape == (n_fine, 3)
    assert bool(d.offsets.abs().max() <= 1)
    # gradients: finite everywhere, and non-zero in the point net, in each strided conv
    # (and its zero-initialised residual output conv), and through the decoder
    grads = {n: p.grad for n, p in m.named_parameters() if p.requires_grad}
    assert all(g is None or bool(torch.isfinite(g).all()) for g in grads.values())

    def reached(prefix: str) -> bool:
        got = [g for n, g in grads.items() if n.startswith(prefix) and g is not None]
        return bool(got) and any(float(g.abs().sum()) > 0 for g in got)

    for prefix in ("point_net.", "downs.0.down.", "downs.1.down.", "downs.1.blocks.2.conv2."):
        assert reached(prefix), prefix
    for prefix in ("from_latent.", "decoder.", "latent_head.", "offset_head."):
        assert reached(prefix), prefix
    for k in range(len(m.ups)):
        for part in ("subdivide.", "blocks.2.conv2.", "head.", "cross."):
            assert reached(f"ups.{k}.{part}"), (k, part)


def test_bad_inputs_are_errors(store: Path) -> None:
    with pytest.raises(ValueError, match="times 2"):
        VVAE(VVAEConfig(**TINY), 48, 16)
    with pytest.raises(ValueError, match="focal_level_weights"):
        VVAE(VVAEConfig(**TINY, focal_level_weights=(1.0,)), FINE, LATENT)
    kw, _ = model_inputs(_batch(store), FINE)
    with pytest.raises(ValueError, match="support"):
        _model().encode(**{**kw, "support": None})
    with pytest.raises(ValueError, match="turn vertex_pool on"):
        VVAEConfig(vertex_pool=False, sketch_readout=True)
    with pytest.raises(ParamsError, match="normalize_vdf"):
        parse_params({"sample": {"normalize_vdf": True}, "vvae": {"vertex_pool": True}})


def test_a_unit_vdf_store_is_refused_by_a_vertex_pool_model(store: Path, monkeypatch) -> None:
    from lato2.vvae.batch import check_grid

    s = open_store(store)
    check_grid(s, FINE, LATENT, raw_vdf=True)  # the test store is raw
    monkeypatch.setitem(s.params, "sample", {**s.params["sample"], "normalize_vdf": True})
    check_grid(s, FINE, LATENT, raw_vdf=False)
    with pytest.raises(ValueError, match="unit VDF"):
        check_grid(s, FINE, LATENT, raw_vdf=True)


@pytest.mark.slow
def test_overfit_one_mesh(store: Path) -> None:
    b = _batch(store, 1)
    m = _model(kl_weight=0.0)
    _train_steps(m, b, 250, 3e-3)
    m.eval()
    kw, _ = model_inputs(b, FINE)
    with torch.no_grad():
        ((cells, pos),) = decoded_vertices(m(**kw).decoded, FINE)
    gt = open_store(store).get(0, keys=["vertices"])["vertices"]
    s = score_mesh(cells, pos, np.asarray(gt, np.float64), FINE)
    assert s["vertex_f1"] >= 0.99, s
    assert s["cd_l1"] < 0.25 / FINE, s


def test_train_vvae_then_eval_on_unseen_store(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "vvae"
    threads = torch.get_num_threads()
    metrics = train_vvae(store, out, _params(num_threads=threads + 1, train_points=500))
    assert torch.get_num_threads() == threads  # the stage's thread count does not leak
    on_disk = json.loads((out / "scores.json").read_text())
    assert set(on_disk) == {*METRIC_KEYS, "num_meshes"} and on_disk == metrics
    top = json.loads((out / "metrics.json").read_text())
    assert top == {k: metrics[k] for k in ("vertex_f1", "cd_l1")}  # the DVC metrics
    assert on_disk["num_meshes"] == len(open_store(store).indices("val"))
    assert (out / "val_vertices.png").read_bytes()[:4] == b"\x89PNG"
    assert isinstance(load_model(out), VVAE)
    assert (out / "live").is_dir()
    png = (out / "val_vertices.png").read_bytes()
    # a rerun of a finished run (DVC reran it: something changed) retrains from scratch;
    # with the same seed it gives the same metrics and the same bytes
    assert train_vvae(store, out, _params(num_threads=threads + 1, train_points=500)) == metrics
    assert (out / "val_vertices.png").read_bytes() == png
    unseen = _store(tmp_path / "unseen", ("oded_penguin_control_mesh", "quaternius_fish_shark"))
    res = eval_vvae(out, unseen, tmp_path / "eval.json", _params())
    assert res["num_meshes"] == 2
    assert json.loads((tmp_path / "eval.json").read_text()) == res
    cli = ["eval-vvae", "--checkpoint", str(out), "--store", str(unseen), "--out"]
    run = CliRunner().invoke(app, [*cli, str(tmp_path / "cli.json")])
    assert run.exit_code == 0, run.output
    assert json.loads((tmp_path / "cli.json").read_text()) == res
    bad = CliRunner().invoke(app, [*cli[:2], str(tmp_path), *cli[3:], str(tmp_path / "x.json")])
    assert bad.exit_code == 1 and "model file not found" in bad.output
    val = eval_vvae(out, store, tmp_path / "val.json", _params(), split="val")
    assert val["num_meshes"] == len(open_store(store).indices("val"))
    assert val["vertex_f1"] == pytest.approx(metrics["vertex_f1"])  # the stage's val metrics


def test_use_synthetic_false_without_real_meshes_is_an_error(store: Path, tmp_path: Path) -> None:
    from lato2.vvae.batch import train_dataset

    s = open_store(store)
    assert len(train_dataset(s, False)) == len(train_dataset(s, True))  # no synth-* here
    s.ids = [f"synth-{i}" for i in s.ids]
    with pytest.raises(ValueError, match="no training meshes"):
        train_dataset(s, False)


def test_latent_skip_reads_each_voxels_own_latent_token(store: Path, monkeypatch) -> None:
    """Every decoder voxel's skip input is the latent token of the cell that contains it."""
    from lato2.vvae import blocks as vvae_blocks

    seen = []
    orig = vvae_blocks.LatentSkip.forward

    def spy(self, x, ctx, ancestor):  # type: ignore[no-untyped-def]
        seen.append((x.coords, ancestor, x.res))
        return orig(self, x, ctx, ancestor)

    monkeypatch.setattr(vvae_blocks.LatentSkip, "forward", spy)
    kw, t = model_inputs(_batch(store), FINE)
    m = _model()
    with torch.no_grad():
        z = m.encode(**kw).mu
        m.decode(z, t)
    assert [res for _, _, res in seen] == [2 * LATENT, 4 * LATENT]
    for coords, ancestor, res in seen:
        parent = z.coords[ancestor]
        assert torch.equal(parent[:, 0], coords[:, 0])
        assert torch.equal(parent[:, 1:], coords[:, 1:] // (res // LATENT))


def test_latent_skip_codes_the_position_inside_the_latent_cell() -> None:
    """The skip's code is indexed by the voxel's place in its latent cell: the same place in
    another cell reads the same code, another place in the same cell another one."""
    from lato2.sparse import SparseTensor

    m = _model()
    for k, up in enumerate(m.ups):
        assert up.skip is not None
        assert up.skip.scale == 2 ** (k + 1) and up.skip.pos.num_embeddings == 8 ** (k + 1)
    skip = m.ups[-1].skip
    s, res = skip.scale, LATENT * skip.scale
    base = torch.tensor([1, 2, 3])
    xyz = torch.stack([base, base + torch.tensor([s, 0, s]), base + torch.tensor([1, 0, 0])])
    coords = torch.cat([torch.zeros(3, 1, dtype=torch.long), xyz], dim=1)
    x = SparseTensor(coords, torch.zeros(3, skip.out.out_features), res, 1)
    ctx = torch.randn(1, skip.ctx.in_features)
    with torch.no_grad():
        out = skip(x, ctx, torch.zeros(3, dtype=torch.long)).feats
    assert torch.allclose(out[0], out[1])
    assert not torch.allclose(out[0], out[2])


def test_the_skip_reads_the_tokens_before_the_transformer(store: Path, monkeypatch) -> None:
    """The skip's tokens do not depend on the decoder's transformer weights, while the
    context that the cross-attention reads does."""
    from lato2.vvae import blocks as vvae_blocks

    seen: list[torch.Tensor] = []
    orig = vvae_blocks.LatentSkip.forward

    def spy(self, x, ctx, ancestor):  # type: ignore[no-untyped-def]
        seen.append(ctx.clone())
        return orig(self, x, ctx, ancestor)

    monkeypatch.setattr(vvae_blocks.LatentSkip, "forward", spy)
    kw, t = model_inputs(_batch(store), FINE)
    m = _model()
    with torch.no_grad():
        z = m.encode(**kw).mu
        first = m.decode(z, t)
        for p in m.decoder.parameters():
            p.add_(torch.randn_like(p))
        second = m.decode(z, t)
    before, after = seen[0], seen[len(seen) // 2]
    assert torch.equal(before, after)
    assert not torch.equal(first.levels[0].logits, second.levels[0].logits)


def test_latent_skip_off_builds_without_it(store: Path) -> None:
    m = _model(latent_skip=False)
    assert all(up.skip is None for up in m.ups)
    kw, t = model_inputs(_batch(store), FINE)
    total, _ = vvae_loss(m(**kw, targets=t), t, m.config)
    assert torch.isfinite(total)


def test_vdf_features_give_raw_vertices_in_half_voxels() -> None:
    from lato2.grid import to_offset_tensor, voxelize_tensor
    from lato2.vvae.blocks import VDF_REACH, vdf_features

    g = torch.Generator().manual_seed(0)
    res = 16
    p = torch.rand(64, 3, generator=g) - 0.5
    v = (p[:, None] + (torch.rand(64, 3, 3, generator=g) - 0.5) * 0.05).clamp(-0.5, 0.5)
    off = to_offset_tensor(p, voxelize_tensor(p, res), res)
    unit, verts = vdf_features((v - p[:, None]).reshape(64, 9), off, res)
    centre = (voxelize_tensor(p, res).double() + 0.5) / res - 0.5
    want = ((v.double() - centre[:, None]) * 2 * res).clamp(-VDF_REACH, VDF_REACH) / VDF_REACH
    torch.testing.assert_close(verts.double(), want, atol=1e-4, rtol=0)
    torch.testing.assert_close(unit.reshape(64, 3, 3).norm(dim=-1), torch.ones(64, 3))


def test_vertex_pool_sketches_the_vdf_vertices_sub_cells(store: Path) -> None:
    """With one-hot codes the pooled sum is each latent cell's sub-cell occupancy by the
    VDF's vertices: all of them mesh vertices (no edge-point pseudo-vertex), most of the
    mesh's vertex cells, and a latent cell's count of such cells."""
    from lato2.vvae.blocks import VertexPool

    b = _batch(store, n=2)
    kw, t = model_inputs(b, FINE)
    s = FINE // LATENT
    pool = VertexPool(s**3, s)
    with torch.no_grad():
        pool.codes[0].weight.copy_(torch.eye(s**3))
        pool.offset.weight.zero_()
        pool.offset.bias.zero_()
        v = pool(kw["points"], kw["vdf"], kw["vdf_mode"], kw["points_batch"], LATENT, 2)
    row, sub = torch.nonzero(v.feats > 0.5, as_tuple=True)
    assert torch.equal(v.feats, (v.feats > 0.5).float())  # each sub-cell at most once
    c = v.coords[row]
    local = torch.stack([sub // (s * s), sub // s % s, sub % s], dim=1)
    got = set(map(tuple, torch.cat([c[:, :1], c[:, 1:] * s + local], 1).tolist()))
    true = set(map(tuple, t.coords.tolist()))
    assert len(got & true) >= 0.99 * len(got)  # no pseudo-vertices
    assert len(got & true) >= 0.9 * len(true)
    # the edge points' third slot is not a vertex: treating it as one adds false cells
    fake = kw["vdf_mode"].clone().fill_(0)
    with torch.no_grad():
        w = pool(kw["points"], kw["vdf"], fake, kw["points_batch"], LATENT, 2)
    assert float(w.feats.sum()) > float(v.feats.sum()) * 1.05


@pytest.mark.parametrize("tree", [False, True])
def test_sketch_readout_ranks_true_fine_cells_first_at_init(store: Path, tree: bool) -> None:
    """A fresh model's latent is the pool's sketch, and the matched filter reads it back:
    under teacher forcing the fine level's sketch logits already separate the true cells
    from their siblings, before any training (with the tree code, every level's do)."""
    m = _model(vertex_pool=True, sketch_readout=True, sketch_tree=tree).eval()
    kw, t = model_inputs(_batch(store), FINE)
    seen: dict[int, torch.Tensor] = {}
    orig = m._sketch_logits

    def spy(k, coords, z, ancestor):
        out = orig(k, coords, z, ancestor)
        seen[k] = out
        return out

    m._sketch_logits = spy
    with torch.no_grad():
        out = m(**kw, targets=t)
    for k in range(m.steps) if tree else [m.steps - 1]:
        score, label = seen[k], out.decoded.levels[k + 1].labels
        pos, neg = score[label], score[~label]
        auc = (pos[:, None] > neg[None, :]).float().mean()
        assert auc > 0.9, (k, float(auc))
    # the matched filter is additive on the head's logits, per level
    assert m.sketch_scale is not None and m.sketch_scale.shape == (m.steps,)


def test_vertex_pool_needs_the_point_modes(store: Path) -> None:
    kw, _ = model_inputs(_batch(store), FINE)
    with pytest.raises(ValueError, match="vdf_mode"):
        _model(vertex_pool=True).encode(**{**kw, "vdf_mode": None})


def test_fresh_transformer_and_position_code_are_identity(store: Path) -> None:
    """Residual branches start at zero, so a fresh encoder transformer passes content on."""
    from lato2.vvae.blocks import PosEmbed, transformer

    kw, _ = model_inputs(_batch(store), FINE)
    x = _model().encode(**kw).mu
    with torch.no_grad():
        y = transformer(2, x.num_channels, 2, 4.0, None)(PosEmbed(x.num_channels)(x))
    assert torch.equal(y.feats, x.feats)


def test_calibrated_thresholds_are_per_level_and_travel_with_the_model(
    store: Path, tmp_path: Path
) -> None:
    from lato2.metrics.threshold import GRID
    from lato2.nn.io import save_model
    from lato2.vvae.calibrate import calibrate_thresholds

    m = _model()
    _train_steps(m, _batch(store, 1), 30, 3e-3)
    t = calibrate_thresholds(m, open_store(store), [0, 1])
    assert len(t) == m.steps + 1 and all(x in GRID.tolist() for x in t)
    c = m.with_thresholds(t)
    assert c.config.prune_thresholds == t
    pairs = zip(m.state_dict().values(), c.state_dict().values(), strict=True)
    assert all(torch.equal(a, b) for a, b in pairs)
    save_model(c, tmp_path)
    assert load_model(tmp_path).config.prune_thresholds == t
    # a level's own threshold decides it: at the fine level a child survives when its
    # probability reaches that level's threshold, or when it is its parent's best child
    kw, _ = model_inputs(_batch(store), FINE)
    strict = m.with_thresholds((0.5,) * m.steps + (0.999,)).eval()
    loose = m.with_thresholds((0.5,) * m.steps + (0.5,)).eval()
    with torch.no_grad():
        fine = strict(**kw).decoded.levels[-1]
        fine_loose = loose(**kw).decoded.levels[-1]
    probs = torch.sigmoid(fine.logits).view(-1, 8)
    best = torch.zeros_like(probs, dtype=torch.bool)
    best[torch.arange(probs.shape[0]), probs.argmax(1)] = True
    assert torch.equal(fine.keep.view(-1, 8), (probs >= 0.999) | best)
    assert torch.equal(fine.coords, fine_loose.coords)  # same parents: coarser levels at 0.5
    assert int(fine_loose.keep.sum()) > int(fine.keep.sum())
    with pytest.raises(ValueError, match="prune_thresholds"):
        VVAE(VVAEConfig(**TINY, prune_thresholds=(0.5,)), FINE, LATENT)


def test_fourier_codes_are_unit_smooth_and_fixed() -> None:
    """Fixed codes: unit norm (the matched filter reads a vertex's own code as 1), neighbours
    more alike than far sub-cells (the mean of nearby codes still points near them), and
    no gradient moves them."""
    from lato2.vvae.blocks import VertexPool, fourier_codes

    c = fourier_codes(8, 64)
    assert c.shape == (512, 64)
    torch.testing.assert_close(c.norm(dim=1), torch.ones(512), atol=1e-5, rtol=0)
    sim = c @ c.T
    idx = lambda i, j, k: (i * 8 + j) * 8 + k  # noqa: E731
    assert sim[idx(3, 3, 3), idx(3, 3, 4)] > 0.5 > sim[idx(3, 3, 3), idx(7, 0, 7)]
    mean = (c[idx(3, 3, 3)] + c[idx(3, 3, 4)]) / 2
    assert int((c @ mean).argmax()) in (idx(3, 3, 3), idx(3, 3, 4))
    pool = VertexPool(64, 8, tree=False, fourier=True)
    torch.testing.assert_close(pool.codes[0].weight, c)
    assert not pool.codes[0].weight.requires_grad
    with pytest.raises(ValueError, match="sketch_tree"):
        VertexPool(64, 8, tree=True, fourier=True)
