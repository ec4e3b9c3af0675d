"""The inference pipeline of the paper, in one call: a normalised condition cloud and a
vertex count in, a polygon mesh out.

S = the cloud's occupied latent cells (`PointStructure`, the same S the V-Flow trained on)
-> V-Flow latent on S (count control log2 N, CFG) -> V-VAE decoder -> vertices (thinned to
N and snapped onto the condition, `refine`) -> T-Flow latent (c_g from the same S) -> T-VAE
decoder -> edges -> `recover_faces` -> polygons -> short holes closed (`refine`). Each
stage reports its wall time through ``report`` (the command's progress lines).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lato2.config import Params
from lato2.config.generate import GenerateConfig
from lato2.generate.refine import close_surface, refine_vertices
from lato2.mesh.manifold import make_edge_manifold
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.connect import TopologyModels, connect_loaded, load_topology_models
from lato2.vflow.sample import Sampler, VertexModels, generate_vertices, load_vertex_models
from lato2.vflow.structure import PointStructure, StructureFn

MODEL_DIRS = ("vvae", "tvae", "vflow", "tflow")
MIN_VERTICES = 4  # a closed polyhedron needs four


@dataclass(frozen=True)
class Models:
    """The four trained models, as the two halves of generation use them."""

    vertex: VertexModels
    topology: TopologyModels


def load_models(directory: str | Path) -> Models:
    """The four trained models under ``directory`` (``vvae/``, ``tvae/``, ``vflow/``,
    ``tflow/``, as `dvc repro` leaves them in ``build/``)."""
    root = Path(directory)
    missing = [d for d in MODEL_DIRS if not (root / d / "model.json").is_file()]
    if missing:
        raise FileNotFoundError(f"{root}: no trained {', '.join(missing)} (model.json missing)")
    vertex = load_vertex_models(root / "vflow", root / "vvae")
    return Models(vertex, load_topology_models(root / "tflow", root / "tvae"))


@dataclass
class Generated:
    mesh: PolyMesh
    structure: np.ndarray  # S cells [C,3]
    seconds: dict[str, float] = field(default_factory=dict)


def max_vertices(structure: np.ndarray, models: Models) -> int:
    """The most vertices a decoding on S can hold: one per fine cell (clustering)."""
    vvae = models.vertex.vae
    return len(structure) * (vvae.fine_res // vvae.latent_res) ** 3


class TooFewVertices(ValueError):
    """The V-VAE decoded fewer than 3 vertices, so there is no mesh to connect. `lato2
    generate` reports it in one line; evaluation records it as a mesh with no surface (the
    worst scores), so one such mesh never stops a stage."""

    def __init__(self, vertices: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, np.float64).reshape(-1, 3)
        super().__init__(f"the decoder gave {len(self.vertices)} vertices; a mesh needs at least 3")


def generate(
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    models: Models,
    params: Params,
    sampler: Sampler,
    key: str = "generate",
    report: Callable[[str], None] | None = None,
    structure_fn: StructureFn | None = None,
    structure_points: np.ndarray | None = None,
) -> Generated:
    """A mesh in [-0.5, 0.5] for the condition ``points [P,3]`` (already normalised) with
    about ``num_vertices`` vertices. S from ``structure_points`` (default ``points``)."""
    say = report or (lambda _: None)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    fn = structure_fn or PointStructure(sampler.dilation)
    src = points if structure_points is None else structure_points
    cells = fn(np.asarray(src, np.float32), models.vertex.flow.config.latent_res)
    top = max_vertices(cells, models)
    if not MIN_VERTICES <= num_vertices <= top:
        raise ValueError(
            f"--num-vertices {num_vertices} is impossible here: S has {len(cells)} cells, "
            f"which hold {MIN_VERTICES}..{top} vertices"
        )
    seconds["structure"] = time.perf_counter() - t0
    say(f"structure S: {len(cells)} cells ({seconds['structure']:.2f} s)")
    t0 = time.perf_counter()
    v = sample_vertices(models.vertex, params.generate, sampler, points, normals, num_vertices,
                        key, cells)  # fmt: skip
    v = v.astype(np.float32)
    seconds["vertices"] = time.perf_counter() - t0
    say(f"V-Flow + V-VAE: {len(v)} vertices ({seconds['vertices']:.2f} s)")
    if len(v) < 3:
        raise TooFewVertices(v)
    t0 = time.perf_counter()
    mesh = finish_surface(
        connect_on(v, cells, models, params, sampler, key), params, points, normals
    )
    seconds["topology"] = time.perf_counter() - t0
    say(f"T-Flow + T-VAE + faces: {mesh.num_faces} faces ({seconds['topology']:.2f} s)")
    return Generated(mesh, cells, seconds)


def connect_on(
    vertices: np.ndarray, cells: np.ndarray, models: Models, params: Params, sampler: Sampler,
    key: str,
) -> PolyMesh:  # fmt: skip
    """The topology half of generation: the T-Flow's polygons on ``vertices``, with c_g from
    S ``cells`` when the T-Flow's grid is S's (else from the vertices' own cells)."""
    same_grid = models.topology.flow.config.cg_res == models.vertex.flow.config.latent_res
    return connect_loaded(vertices, models.topology, params, seed=sampler.seed,
                          structure=cells if same_grid else None, key=key)  # fmt: skip


def sample_vertices(
    models: VertexModels,
    g: GenerateConfig,
    sampler: Sampler,
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    key: str,
    cells: np.ndarray | None = None,
) -> np.ndarray:
    """The vertex half of generation: the V-Flow + V-VAE vertices on S ``cells`` (None: the
    condition's occupied cells), refined toward the count and the surface
    (`refine_vertices`). Part-wise generation runs it per part, in the part's frame."""
    _, _, v = generate_vertices(
        models, points, normals, num_vertices, sampler, key, cells=cells,
        oversample=g.vertex_oversample,
    )  # fmt: skip
    return refine_vertices(v, num_vertices, points, g, sampler.count_decode, normals)


def finish_surface(
    mesh: PolyMesh, params: Params, points: np.ndarray, normals: np.ndarray | None
) -> PolyMesh:
    """The end of every generation path: the hole closing (`close_surface`), then the mesh
    made edge-manifold where its faces are made, so the scores describe the written mesh."""
    return make_edge_manifold(
        close_surface(mesh, params.generate, points, normals).without_unused()
    )[0]
