"""The train-tvae / eval-tvae stage: scoring rules, end-to-end training on a tiny store,
resume without retraining, a deterministic PNG, and eval-tvae on an unseen store via the CLI.

The overfit check (one real quad mesh to edge F1 = 1 and exact faces) lives in
tests/test_tvae.py and is not repeated here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lato2.config import Params, parse_params
from lato2.config.split import SplitConfig
from lato2.config.tvae import TVAEConfig
from lato2.data import open_store
from lato2.data.split import split_of
from lato2.data.store_write import sample_folders
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.threshold import GRID
from lato2.tvae import stage as tvae_stage
from lato2.tvae.calibrate import calibrate_threshold
from lato2.tvae.evaluate import METRIC_KEYS, NO_SURFACE, score_mesh
from lato2.tvae.model import TVAE
from lato2.tvae.pairs import PairScores
from lato2.tvae.plot import edge_classes
from lato2.tvae.stage import TopoDataset, load_tvae, train_tvae
from pipeline.cli import app
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS

# committed meshes (data/raw/README.md): no machine-specific path
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
CALIBRATED = 0.3125  # off the calibration grid, so it can only come from the patch
TINY = dict(width=32, heads=2, enc_depth=2, dec_depth=2, fourier_width=24, edge_hidden=16)
TRAIN = dict(max_steps=4, batch_size=1, warmup_steps=0, checkpoint_every=2, progress=False)
STABLE_KEYS = {*METRIC_KEYS, "num_meshes"}


def _write_folder(folder: Path, meshes: dict[str, PolyMesh]) -> Path:
    (folder / "meshes").mkdir(parents=True)
    for name, mesh in meshes.items():
        save_obj(folder / "meshes" / f"{name}.obj", mesh)
    rows = "".join(f"{name},test,ok\n" for name in meshes)
    (folder / "manifest.csv").write_text("id,source,status\n" + rows)
    return folder


def _salt_with_val(ids: list[str], val_fraction: float) -> str:
    """The first salt that puts some, but not all, of ``ids`` in val (none in test)."""
    for k in range(1000):
        cfg = SplitConfig(val_fraction=val_fraction, test_fraction=0.0, salt=f"s{k}")
        splits = [split_of(i, cfg) for i in ids]
        if "val" in splits and "train" in splits:
            return cfg.salt
    raise AssertionError("no salt splits the ids")


def _params(salt: str = "", **tvae: object) -> Params:
    return parse_params(
        {
            "seed": 3,
            "sample": {"num_points": 256, "meshes_per_shard": 2, "workers": 1},
            "grid": {"fine_res": 64, "latent_res": 8},
            "split": {"val_fraction": 0.5, "test_fraction": 0.0, "salt": salt},
            "metrics": {"num_points": 2000},
            "tvae": {**TINY, "train": TRAIN, "plot_meshes": 2, **tvae},
        }
    )


def _cube(scale: float = 0.8) -> PolyMesh:
    return PolyMesh.from_polygons((CUBE_VERTS - 0.5) * scale, CUBE_QUADS)


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """A training store (cube, fish, spot; train + val) and an unseen one (fox, small cube)."""
    root = tmp_path_factory.mktemp("tvae_src")
    seen = {
        "cube": _cube(),
        "fish": normalize(load_obj(RAW / "oded_fish_control_mesh.obj")),
        "spot": normalize(load_obj(RAW / "oded_spot_control_mesh.obj")),
    }
    salt = _salt_with_val(sorted(seen), 0.5)
    train_store = root / "samples"
    sample_folders([_write_folder(root / "a", seen)], train_store, _params(salt))
    unseen = {
        "fox": normalize(load_obj(RAW / "quaternius_animals_red_fox.obj")),
        "c": _cube(0.5),
    }
    other_store = root / "other"
    sample_folders([_write_folder(root / "b", unseen)], other_store, _params(salt))
    return train_store, other_store, salt


# ---------------------------------------------------------------------------- scoring rules
@dataclass
class Oracle:
    """Stands in for a TVAE: returns a fixed edge set, so the scoring rules can be checked."""

    edges: np.ndarray | None  # None: the true edges of the mesh asked for
    config: TVAEConfig = TVAEConfig()

    def reconstruct(self, vertices: np.ndarray, edges: np.ndarray) -> PairScores:
        e = torch.as_tensor(edges if self.edges is None else self.edges, dtype=torch.long)
        return PairScores(e.reshape(-1, 2), torch.ones(len(e)), len(e))


def _cube_item() -> dict:
    cube = _cube()
    tris, _ = cube.triangulate()
    return {
        "id": "cube",
        "vertices": cube.vertices.astype(np.float32),
        "edges": cube.edges().astype(np.int32),
        "faces_tri": tris.astype(np.int32),
        "faces_poly_index": cube.face_index.astype(np.int32),
        "faces_poly_size": cube.face_size.astype(np.int32),
    }


def test_true_edges_score_perfectly() -> None:
    item = _cube_item()
    r = score_mesh(Oracle(None), item, _params())
    s = r.scores
    assert set(s) == set(METRIC_KEYS)
    assert s["edge_f1"] == s["edge_precision"] == s["edge_recall"] == 1.0
    assert s["face_f1"] == 1.0 and len(r.faces) == 6
    # same surface: CD at the sampling noise floor of 2000 points (spacing ~0.04); |NC| < 1 only near the cube edges
    assert s["cd_l1"] < 0.03 and s["hd"] < 0.15 and s["nc"] > 0.9


def test_no_surface_gets_the_worst_scores_and_dense_graphs_get_no_faces() -> None:
    item = _cube_item()
    empty = score_mesh(Oracle(np.zeros((0, 2), np.int64)), item, _params()).scores
    assert empty["edge_f1"] == empty["face_f1"] == 0.0
    assert {k: empty[k] for k in NO_SURFACE} == NO_SURFACE
    # all 28 pairs of the cube: mean degree 7 > 6 -> no face search, yet edge recall is 1
    every = torch.combinations(torch.arange(8), 2).numpy()
    dense = score_mesh(Oracle(every, TVAEConfig(recover_max_degree=6.0)), item, _params())
    assert dense.faces == [] and dense.scores["edge_recall"] == 1.0
    assert dense.scores["edge_precision"] == pytest.approx(12 / 28)
    # with a higher cap the same graph is searched (and finds faces)
    assert score_mesh(Oracle(every, TVAEConfig(recover_max_degree=8.0)), item, _params()).faces


def test_stored_polygons_with_a_repeated_corner_are_left_out_of_the_face_set() -> None:
    item = _cube_item()
    item["faces_poly_index"] = np.concatenate([item["faces_poly_index"], [0, 1, 3, 1]])
    item["faces_poly_size"] = np.concatenate([item["faces_poly_size"], [4]])
    assert score_mesh(Oracle(None), item, _params()).scores["face_f1"] == 1.0


def test_edge_classes_split_correct_missing_extra() -> None:
    pred = np.array([[0, 1], [1, 2], [2, 5]])
    gt = np.array([[0, 1], [1, 2], [3, 4]])
    c = edge_classes(pred, gt, 6)
    assert c["correct"].tolist() == [[0, 1], [1, 2]]
    assert c["missing"].tolist() == [[3, 4]] and c["extra"].tolist() == [[2, 5]]


def test_dataset_caps_vertices_and_honours_use_synthetic(stores) -> None:
    store = open_store(stores[0])
    train = store.indices("train").tolist()
    sizes = [int(store.get(i, keys=())["num_vertices"]) for i in train]
    cap = sorted(sizes)[0]
    ds = TopoDataset(store, cap, use_synthetic=True)
    assert ds.skipped == sum(n > cap for n in sizes) and len(ds) == len(train) - ds.skipped
    assert all(len(ds[j]["vertices"]) <= cap for j in range(len(ds)))
    with pytest.raises(ValueError, match="no training meshes"):
        TopoDataset(store, 2, use_synthetic=True)


# ---------------------------------------------------------------------------- the stage
def _bytes(out: Path) -> dict[str, bytes]:
    return {
        n: (out / n).read_bytes()
        for n in ("model.safetensors", "metrics.json", "val_wireframes.png")
    }


def test_calibrated_threshold_is_a_grid_point_and_leaves_the_model_alone(stores) -> None:
    train_store, _, _ = stores
    store = open_store(train_store)
    torch.manual_seed(0)
    model = TVAE(TVAEConfig(**TINY))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    t = calibrate_threshold(model, store, store.indices("train").tolist())
    assert t in GRID.tolist()
    assert model.config.threshold == TVAEConfig(**TINY).threshold
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
    retuned = model.with_inference(threshold=t)
    assert retuned.config.threshold == t
    with pytest.raises(ValueError, match="inference knobs"):
        model.with_inference(width=8)


@pytest.mark.slow
def test_train_tvae_end_to_end_then_rerun_is_deterministic(
    stores, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    train_store, _, salt = stores
    out = tmp_path / "tvae"
    params = _params(salt)
    monkeypatch.setattr(tvae_stage, "calibrate_threshold", lambda *_: CALIBRATED)
    metrics = train_tvae(train_store, out, params)
    on_disk = json.loads((out / "scores.json").read_text())
    assert on_disk == metrics and set(metrics) == STABLE_KEYS
    top = json.loads((out / "metrics.json").read_text())
    assert top == {k: metrics[k] for k in ("edge_f1", "face_f1")}  # the DVC metrics
    assert all(math.isfinite(v) for v in metrics.values())
    assert metrics["num_meshes"] == len(open_store(train_store).indices("val"))
    assert all(0.0 <= metrics[k] <= 1.0 for k in METRIC_KEYS if k.startswith(("edge", "face")))
    assert (out / "model.json").is_file() and (out / "checkpoints" / "last").is_dir()
    # the saved model carries the threshold calibrated on train meshes (here: patched)
    assert load_tvae(out).config.threshold == CALIBRATED
    assert list((out / "live").rglob("*.tsv")), "no dvclive curves"
    png = (out / "val_wireframes.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    first = _bytes(out)

    # DVC reruns a finished stage only when a dependency changed, so the stage retrains from
    # scratch (old weights must not pass for new code); with the same seed, the same bytes
    assert train_tvae(train_store, out, params) == metrics
    assert _bytes(out) == first  # same weights, same metrics, byte-identical PNG

    # decoding from a latent alone: noise 0 scores exactly as the reconstruction does, noise
    # is seeded per mesh, and noise moves the result
    from lato2.tvae.robustness import noisy_latent_scores

    model, store = load_tvae(out), open_store(train_store)
    val = store.split_indices("val")
    clean = tvae_stage.mean_scores(noisy_latent_scores(model, store, val, params, 0.0))
    assert clean == metrics
    noisy = tvae_stage.mean_scores(noisy_latent_scores(model, store, val, params, 3.0))
    assert noisy == tvae_stage.mean_scores(noisy_latent_scores(model, store, val, params, 3.0))
    assert noisy != clean


@pytest.mark.slow
def test_eval_tvae_cli_on_an_unseen_store(stores, tmp_path: Path) -> None:
    train_store, other_store, salt = stores
    out = tmp_path / "tvae"
    params_file = tmp_path / "params.yaml"
    params = _params(salt, train={**TRAIN, "max_steps": 2})
    params_file.write_text(json.dumps(params.model_dump(mode="json")))  # JSON is valid YAML
    run = CliRunner().invoke(
        app,
        [
            "train-tvae",
            "--store",
            str(train_store),
            "--out",
            str(out),
            "--params",
            str(params_file),
        ],
    )
    assert run.exit_code == 0, run.output
    res = tmp_path / "eval.json"
    cli = ["eval-tvae", "--checkpoint", str(out), "--store", str(other_store), "--out", str(res)]
    run = CliRunner().invoke(app, [*cli, "--params", str(params_file)])
    assert run.exit_code == 0, run.output
    got = json.loads(res.read_text())
    assert set(got) == STABLE_KEYS and got["num_meshes"] == 2
    assert all(math.isfinite(v) for v in got.values())
    # the json path works as the checkpoint too, and --split restricts the meshes
    store = open_store(other_store)
    split = store.split(0)
    one = tmp_path / "one.json"
    run = CliRunner().invoke(
        app,
        [
            "eval-tvae",
            "--checkpoint",
            str(out / "model.json"),
            "--store",
            str(other_store),
            "--out",
            str(one),
            "--split",
            split,
            "--params",
            str(params_file),
        ],
    )
    assert run.exit_code == 0, run.output
    assert json.loads(one.read_text())["num_meshes"] == len(store.indices(split))
    cli[2] = str(tmp_path)  # no model files there
    bad = CliRunner().invoke(app, [*cli, "--params", str(params_file)])
    assert bad.exit_code == 1 and "model file not found" in bad.output
