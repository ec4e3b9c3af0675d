"""`lato2 generate` / `eval-generate` / `evaluate` end to end on tiny trained models, the
structure-of-files path and the one-line errors; the generation helpers' scores."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from tiny import MESHES, RAW, TINY_PARAMS, tiny_project
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.config.generate import GenerateConfig
from lato2.generate.evaluate import boundary_edge_share, quad_share
from lato2.generate.stage import EVALUATE_HEADLINE
from lato2.latents.stage import cache_latents
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.stage import train_tflow
from lato2.vflow.stage import train_vflow
from pipeline.cli import app

STEPS = {"max_steps": 3, "batch_size": 1, "warmup_steps": 0, "checkpoint_every": 2,
         "progress": False, "procs": 1}  # fmt: skip
VFLOW = dict(width=32, heads=2, depth=1, latent_channels=8, latent_res=8, cond_points=64,
             cond_tokens=8, cond_group=8, cond_width=16, fourier_width=12, pos_width=12,
             steps=3, train=STEPS)  # fmt: skip
TFLOW = dict(width=32, heads=2, depth=1, fourier_width=12, cg_channels=8, cg_tokens_res=4,
             latent_dim=6, cg_res=8, steps=3, plot_meshes=1, train=STEPS)  # fmt: skip


def _params(**vvae: object) -> Params:
    return parse_params(
        {**TINY_PARAMS, "vflow": VFLOW, "tflow": TFLOW,
         "vvae": {**TINY_PARAMS["vvae"], **vvae},
         # random-weight flows connect at random, and the agreement filter would drop most
         # of those faces with their vertices: off, so that the vertex count can be checked
         "generate": {"split": "val", "gallery_meshes": 2, "poisson_depth": 5,
                      "min_normal_agreement": 0.0}}
    )  # fmt: skip


def test_boundary_and_quad_shares() -> None:
    quad = PolyMesh.from_polygons(np.eye(4, 3), [[0, 1, 2, 3]])
    assert boundary_edge_share(quad) == 1.0 and quad_share(quad) == 1.0
    tet = PolyMesh.from_polygons(
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
        [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    )
    assert boundary_edge_share(tet) == 0.0 and quad_share(tet) == 0.0


@pytest.mark.slow
def _a_custom_structure_reaches_the_vflow(models_dir: Path, points: np.ndarray, p: Params) -> None:
    """`generate(structure_fn=...)`: S is computed once, by the plug-in (the image
    condition's structure flow will be one), and the V-Flow samples on exactly those cells."""
    import lato2.vflow.sample as vflow_sample
    from lato2.generate.pipeline import generate, load_models
    from lato2.mesh.normalize import bbox_transform
    from lato2.vflow.structure import PointStructure

    centre, scale = bbox_transform(points)
    x = ((points - centre) / scale).astype(np.float32)

    def lower_half(pts: np.ndarray, res: int) -> np.ndarray:  # a StructureFn
        cells = PointStructure(0)(pts, res)
        return cells[cells[:, 2] <= np.median(cells[:, 2])]

    seen: list[np.ndarray] = []
    real = vflow_sample.sample_latent

    def spy(vflow, stats, cells, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        seen.append(np.asarray(cells))
        return real(vflow, stats, cells, *args, **kwargs)

    vflow_sample.sample_latent = spy
    try:
        models = load_models(models_dir)
        g = generate(x, None, 20, models, p, vflow_sample.sampler_of(p), structure_fn=lower_half)
    finally:
        vflow_sample.sample_latent = real
    want = lower_half(x, p.grid.latent_res)
    assert len(want) < len(PointStructure(0)(x, p.grid.latent_res))  # a real restriction
    assert len(seen) == 1 and np.array_equal(seen[0], want) and np.array_equal(g.structure, want)


# the CPU default: the decoder reads the condition's points (vvae.decoder_points)
DECODER_POINTS = {"decoder_points": True, "vertex_pool": False, "sketch_readout": False}


@pytest.mark.parametrize("vvae", [{}, DECODER_POINTS], ids=["pool", "decoder_points"])
def test_generate_end_to_end_on_tiny_models(tmp_path: Path, vvae: dict) -> None:
    p = _params(**vvae)
    store, _, _ = tiny_project(tmp_path, p, latent_std=0.3)
    cache_latents(store, tmp_path / "vvae", tmp_path / "tvae", tmp_path / "lat", p)
    m = train_vflow(tmp_path / "lat", store, tmp_path / "vvae", tmp_path / "vflow", p)
    assert m["num_meshes"] == 1 and 0.0 <= m["vertex_f1"] <= 1.0
    refs = m["references"]
    assert set(refs) == {
        "flow", "posterior", "other_condition", "constant", "gaussian", "regressor", "fps",
        "random",
    }  # fmt: skip
    assert refs["flow"]["cd_l1"] == pytest.approx(m["cd_l1"])  # the same seeded samples
    assert refs["fps"]["surface_dist"] == 0.0 == refs["random"]["surface_dist"]  # cloud points
    assert refs["flow"]["real_cd_l1"] == refs["flow"]["cd_l1"] and "synth_cd_l1" not in refs["fps"]
    train_tflow(tmp_path / "lat", store, tmp_path / "tvae", tmp_path / "tflow", p)
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump(p.model_dump(mode="json")))
    models = ["--models", str(tmp_path), "--params", str(pf)]
    # a mesh condition in its own frame: surface-sampled, and the output maps back to it
    fox = load_obj(RAW / f"{MESHES[2]}.obj")
    fox = fox.with_vertices(fox.vertices * 5.0 + 2.0)
    from lato2.mesh.obj import save_obj

    save_obj(tmp_path / "fox.obj", fox)
    gen = ["generate", *models, "--num-vertices", "60", "--seed", "1"]
    r = CliRunner().invoke(app, [*gen, "--condition", str(tmp_path / "fox.obj"),
                                 "--out", str(tmp_path / "out.ply")])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "generate: structure S:" in r.output and "V-Flow + V-VAE" in r.output
    out = trimesh.load(tmp_path / "out.ply", process=False)
    split = json.loads((tmp_path / "out.ply.report.json").read_text())["repaired"]
    # generate.count_control: decode gives the count asked for (save_mesh appends a copy of
    # a vertex for each extra fan at a bow-tie)
    assert len(out.vertices) == 60 + split["split_vertices"]
    assert len(np.unique(out.vertices, axis=0)) == 60
    lo, hi = fox.vertices.min(0), fox.vertices.max(0)
    slack = (hi - lo).max() / p.grid.latent_res  # S's cells reach a cell past the points
    _a_custom_structure_reaches_the_vflow(tmp_path, fox.vertices, p)
    assert (out.vertices >= lo - slack).all() and (out.vertices <= hi + slack).all()
    # a point-cloud condition (NPY) and OBJ output, with the default agreement filter (on
    # random weights the closing may leave no face at all: the file then holds the vertices)
    np.save(tmp_path / "pts.npy", fox.vertices)
    filtered = p.model_copy(update={"generate": p.generate.model_copy(
        update={"min_normal_agreement": GenerateConfig().min_normal_agreement})})  # fmt: skip
    pf2 = tmp_path / "params_filtered.yaml"
    pf2.write_text(yaml.safe_dump(filtered.model_dump(mode="json")))
    gen2 = ["generate", "--models", str(tmp_path), "--params", str(pf2), "--num-vertices", "60"]
    r = CliRunner().invoke(app, [*gen2, "--condition", str(tmp_path / "pts.npy"),
                                 "--out", str(tmp_path / "out.obj")])  # fmt: skip
    assert r.exit_code == 0, r.output
    kept = load_obj(tmp_path / "out.obj")
    assert 3 <= kept.num_vertices <= 60
    assert (kept.vertices >= lo - slack).all() and (kept.vertices <= hi + slack).all()
    # one-line errors, nothing written
    (tmp_path / "bad.xyz").write_text("1 2\n3 4\n")
    bad = CliRunner().invoke(app, [*gen, "--condition", str(tmp_path / "bad.xyz"),
                                   "--out", str(tmp_path / "b.obj")])  # fmt: skip
    assert (
        bad.exit_code == 1 and "expected [N,3]" in bad.output and not (tmp_path / "b.obj").exists()
    )
    huge = ["generate", *models, "--num-vertices", "10000000", "--condition",
            str(tmp_path / "pts.npy"), "--out", str(tmp_path / "h.obj")]  # fmt: skip
    r = CliRunner().invoke(app, huge)
    assert r.exit_code == 1 and "impossible" in r.output and not (tmp_path / "h.obj").exists()
    # eval-generate (the generate DVC stage's command) and evaluate
    ev = ["eval-generate", "--store", str(store), *models, "--out", str(tmp_path / "g" / "scores.json"),
          "--meshes", str(tmp_path / "g" / "meshes"), "--gallery", str(tmp_path / "g" / "gallery.png")]  # fmt: skip
    r = CliRunner().invoke(app, ev)
    assert r.exit_code == 0, r.output
    g = json.loads((tmp_path / "g" / "scores.json").read_text())
    for key in ("cd_l1", "cd_l2", "hd", "nc", "vertex_count_rel_err", "boundary_edge_share",
                "gt_boundary_edge_share", "num_meshes", "poisson_cd_l1", "poisson_cd_l2",
                "poisson_hd", "poisson_nc", "per_mesh"):  # fmt: skip
        assert key in g, key
    assert g["num_meshes"] == 1 and set(g["per_mesh"][0]) == {
        "id",
        "requested",
        "generated",
        "cd_l1",
    }
    # each mesh's quality report, aggregated: ours beside the truth and Poisson (issue 30)
    assert set(g["quality"]) == {"ours", "truth", "poisson"}
    q = g["quality"]["ours"]
    assert q["non_manifold_edges"] == 0 and q["meshes_non_manifold"] == 0  # manifold by design
    if not vvae:  # random weights: the decoder-points models leave their one mesh no face
        assert q["components"] >= 1 and q["surface_drift_p99"] is not None
    # the truth is reported as it is: an input may be non-manifold (one tiny mesh is)
    assert {"non_manifold_edges", "surface_drift_p99"} <= set(g["quality"]["truth"])
    assert (tmp_path / "g" / "gallery.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list((tmp_path / "g" / "meshes").glob("*.obj"))) == 1
    # a mesh whose decoder gives < 3 vertices is recorded with the worst scores; the stage
    # still finishes (CI once lost the whole generate stage to one such mesh)
    from lato2.generate import pipeline as gen_pipeline
    from lato2.tvae.evaluate import NO_SURFACE

    real = gen_pipeline.generate_vertices

    def one_vertex(*a, **k):  # noqa: ANN002, ANN003, ANN202
        c, f, v = real(*a, **k)
        return c, f, v[:1]

    gen_pipeline.generate_vertices = one_vertex
    try:
        r = CliRunner().invoke(app, [*ev[:-6], "--out", str(tmp_path / "g1" / "scores.json"),
                                     "--meshes", str(tmp_path / "g1" / "meshes"),
                                     "--gallery", str(tmp_path / "g1" / "gallery.png")])  # fmt: skip
    finally:
        gen_pipeline.generate_vertices = real
    assert r.exit_code == 0, r.output
    g1 = json.loads((tmp_path / "g1" / "scores.json").read_text())
    assert g1["num_meshes"] == 1 and g1["cd_l1"] == NO_SURFACE["cd_l1"]
    assert g1["per_mesh"][0]["generated"] == 1
    r = CliRunner().invoke(app, ["evaluate", "--store", str(store), *models, "--generated",
                                 str(tmp_path / "g"), "--out", str(tmp_path / "t.json")])  # fmt: skip
    assert r.exit_code == 0, r.output
    t = json.loads((tmp_path / "t.json").read_text())
    top = json.loads((tmp_path / "metrics.json").read_text())  # the headline, beside the tables
    assert set(top) == set(EVALUATE_HEADLINE) and top["table1_cd_l1"] == t["table1_vvae"]["cd_l1"]
    assert set(t["table5_pairs"]) == {"gt_tvae", "gt_tflow", "vvae_tflow", "vflow_tflow"}
    assert set(t["table2_generation"]) == {"ours", "poisson"}
    assert {
        "rel_err_median_x0.5",
        "rel_err_median_x1",
        "rel_err_median_x2",
        "increasing_share",
    } <= set(t["vertex_count"])
