"""`lato2 connect`: a mesh for a bare vertex set, and the calls that generation and editing
share (`TopologyModels`, `connect_loaded`, `connect_edges`, `decode_sample`).

Kept apart from the training stage so that it imports only what inference needs (no zarr,
matplotlib, pymeshlab or the trainer): the command is then mostly its own work.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from lato2.flow.trained import TrainedFlow, load_trained
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.points import MESH_FORMATS, load_points, save_mesh
from lato2.mesh.polymesh import PolyMesh
from lato2.sparse.tensor import find_keys
from lato2.tflow.model import TFlow
from lato2.tflow.sample import TopologySample, sample_topology, structure_of
from lato2.topology.faces import recover_faces
from lato2.tvae.model import TVAE
from lato2.tvae.pairs import PairScores

if TYPE_CHECKING:
    from lato2.config import Params
    from lato2.config.topo import TopoConfig


TopologyModels = TrainedFlow[TFlow, TVAE]
"""The topology half's trained models: the T-Flow, its latent statistics and the T-VAE that
decodes its latents into edges (what `lato2 connect`, generation and editing load)."""


def load_topology_models(tflow_dir: str | Path, tvae_dir: str | Path) -> TopologyModels:
    return load_trained(TFlow, tflow_dir, TVAE, tvae_dir)


def decode_sample(
    tflow: TFlow, tvae: TVAE, vertices: np.ndarray, sample: TopologySample
) -> PairScores:
    """The T-VAE decoder's edges of a sampled latent, carrying the flow's own pair weights
    when ``tflow.face_weak_prob`` is set (`flow_probs`)."""
    pred = tvae.decode_edges(vertices, sample.z)
    return pred if tflow.config.face_weak_prob is None else flow_probs(pred, sample)


def flow_probs(pred: PairScores, sample: TopologySample) -> PairScores:
    """``pred`` with each edge's probability replaced by the flow's last-step weight of that
    pair (kept where the pair is none of the flow's candidates).

    Why: a sketch latent is the basis of 0/1 weights, so the T-VAE decodes it back to
    near-certain edges, and face recovery can no longer tell the pairs the flow doubted
    (weights near ``sketch_threshold``) from sure ones. With the flow's weights, the doubted
    pairs count as weak edges (`face_config`): they close triangles but split no quad."""
    if sample.pair_edges is None or sample.pair_probs is None or not len(pred.edges):
        return pred
    e = pred.edges.cpu()
    pairs = torch.as_tensor(sample.pair_edges, dtype=torch.int64)
    n = int(max(int(e.max()), int(pairs.max()) if len(pairs) else 0)) + 1
    at, found = find_keys(pairs[:, 0] * n + pairs[:, 1], e[:, 0] * n + e[:, 1])  # sorted keys
    probs = pred.probs.cpu().clone()
    probs[found] = torch.as_tensor(sample.pair_probs, dtype=probs.dtype)[at[found]]
    return PairScores(pred.edges, probs.to(pred.probs.device), pred.num_scored, pred.recall)


def face_config(params: Params, tflow: TFlow) -> TopoConfig:
    """The face-recovery config for this T-Flow's edges: ``params.topo`` with the flow's
    ``face_weak_prob`` as the weak-edge threshold, when the flow sets one."""
    weak = tflow.config.face_weak_prob
    return params.topo if weak is None else params.topo.model_copy(update={"weak_edge_prob": weak})


def connect(
    vertices: np.ndarray,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
) -> PolyMesh:
    """A polygon mesh for a bare vertex set ``[N,3]`` already in [-0.5, 0.5]: the T-Flow
    samples a latent (c_g from the vertices' own coarse cells), the T-VAE decoder gives edges,
    face recovery gives polygons."""
    models = load_topology_models(tflow_dir, tvae_dir)
    return connect_loaded(vertices, models, params, steps=steps, seed=seed)


def connect_loaded(
    vertices: np.ndarray, models: TopologyModels, params: Params, **options: Any
) -> PolyMesh:
    """`connect` with loaded models: `connect_edges` (``options`` are its keywords), then
    face recovery."""
    v = np.asarray(vertices, np.float64)
    pred = connect_edges(vertices, models, params, **options)
    e, p = pred.edges.cpu().numpy(), pred.probs.cpu().numpy()
    topo = face_config(params, models.flow)
    return PolyMesh.from_polygons(v, recover_faces(v, e, p, topo.max_face_sides, topo))


def connect_edges(
    vertices: np.ndarray,
    models: TopologyModels,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
    structure: np.ndarray | None = None,
    key: str = "connect",
    hold: tuple[np.ndarray, np.ndarray] | None = None,
) -> PairScores:
    """The decoded edges of a T-Flow sample, before face recovery. ``structure`` (cells at
    ``cg_res``) is c_g's S, by default the vertices' own cells (generation passes the
    condition's S); ``hold`` (editing) keeps the latents of a known part
    (`lato2.tflow.sample.sample_topology`). With ``tflow.face_weak_prob`` set, the edges
    carry the flow's own pair weights (`decode_sample`). It runs on the caller's torch
    threads (the `lato2 connect` command: torch's default, every core)."""
    cfg = models.flow.config
    v = np.asarray(vertices, np.float32)
    occ = None
    if cfg.cg:
        occ = structure_of(v, cfg.cg_res) if structure is None else np.asarray(structure)
    s = sample_topology(
        models.flow, models.stats, v, occ, cfg.steps if steps is None else steps, cfg.rescale,
        params.seed if seed is None else seed, key, models.vae, hold,
    )  # fmt: skip
    return decode_sample(models.flow, models.vae, v, s)


def connect_file(
    vertices_path: str | Path,
    out: str | Path,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
) -> tuple[int, int]:
    """`lato2 connect`: read a vertex set (PLY, OBJ, XYZ, NPY), normalise it into the model's
    frame, `connect` it, and write the mesh (OBJ with polygons, PLY or GLB) back in the input's
    frame. Returns (vertices, faces). Nothing is written on an error."""
    out = Path(out)
    if out.suffix.lower() not in MESH_FORMATS:
        raise ValueError(f"{out}: output must be one of {', '.join(MESH_FORMATS)}")
    pts, _ = load_points(vertices_path)
    if len(pts) < 3:
        raise ValueError(f"{vertices_path}: {len(pts)} vertices; a mesh needs at least 3")
    centre, scale = bbox_transform(pts, str(vertices_path))
    mesh = connect((pts - centre) / scale, tflow_dir, tvae_dir, params, steps, seed)
    save_mesh(out, mesh.with_vertices(mesh.vertices * scale + centre), reference=pts)
    return len(pts), mesh.num_faces
