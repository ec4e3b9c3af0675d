"""Paper-profile models, sparse conv and VDF sampling on one GPU: throughput, memory, MFU.

Prepared command for the GPU run (one H100, at most ~8 minutes of device time; the default
``--budget-s 420`` leaves the rest for the machine's start, the imports and CUDA init):

    PYTHONUNBUFFERED=1 python bench/bench_gpu.py --device cuda \\
        --out docs/gpu/bench_gpu_nvidia_h100_80gb_hbm3.json

(without ``--out`` the file is ``docs/gpu/bench_gpu_<device name slug>.json``; the device
image lacks pydantic: docs/gpu/README.md says which wheels to carry and how). The CPU smoke
run of the same code path at tiny sizes, in seconds (tests/test_bench_gpu.py runs it):

    .venv/bin/python bench/bench_gpu.py --tiny --device cpu --out /tmp/bench_gpu_tiny.json

What it measures, in this order, each item guarded (an OOM or an unsupported kernel is
recorded with its error text and the run goes on) and under one time budget (the items left
when ``--budget-s`` is spent are skipped with a note):

1. ``matmul``: bf16 ``[n,n] @ [n,n]`` TFLOP/s, the reference of every MFU below.
2. ``vdf``: `lato2.data.vdf.sample_vdf` at ``sample.num_points`` (819,200) on one mesh of
   data/raw (default the goathead, 2,763 vertices), after `cluster_vertices` on the fine
   grid, as the sample stage does. numpy on the host CPU, on any device. Its sample is the
   synthetic batch of every model below, so all token counts come from one real mesh.
3. ``vvae``, ``tvae``, ``vflow``, ``tflow``: each model built from the paper profile's
   config (params.yaml + profiles/paper.yaml: the paper's widths and depths), a few
   training forward+backward steps (its own loss, no optimizer step) under bf16 autocast on
   that batch: tokens/s, peak memory (``torch.cuda.max_memory_allocated``; None on CPU),
   parameter count, model FLOPs per step (`lato2.nn.flops.flop_counter`, torch's
   ``FlopCounterMode`` plus CPU attention, over one whole step) and MFU against (1). The
   attention calls of one step are recorded and replayed under ``sdpa_kernel`` restricted to
   FLASH_ATTENTION, then EFFICIENT_ATTENTION, with the model's real q/k/v shapes, masks and
   dtype: ``sdpa_backend`` is the best that runs for every call (``math`` = neither ran, a
   reported failure with ``ok: false``; ``cpu`` on CPU). A CUDA OOM at the profile's batch
   is retried once at batch 1 (both recorded).
4. ``sparse_conv``: `lato2.sparse.subm_conv3d` (3^3, the V-VAE's fine-grid channel width)
   on the fine-grid cells of the VDF points (1024^3 surface occupancy), forward+backward,
   both algorithms, against a dense ``conv3d`` on the active region's bounding box, or a
   crop of it when the box would not fit ``--dense-max-voxels`` (the JSON says which, and
   the sparse conv is timed on that crop's voxels too).

The flow losses are the velocity objective of `lato2.vflow.loss.vflow_loss` /
`lato2.tflow.loss.tflow_losses` written out here (one condition subset drawn once instead
of per step), and the V-VAE's inputs are `lato2.vvae.batch.model_inputs`'s, because those
modules import the Zarr store, which the GPU image lacks and a benchmark does not need.
The JSON (``lato2.utils.atomic.write_json``) holds the device name, torch and CUDA
versions, ``token_counts`` (each with its ``why``) and one entry per item; a compact table
is printed last.
"""

from __future__ import annotations

import argparse
import gc
import math
import platform
import re
import sys
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.overrides import TorchFunctionMode

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python bench/bench_gpu.py` from anywhere, without install
    sys.path.insert(0, str(ROOT))

from lato2.config import Params  # noqa: E402
from lato2.config.profile import apply_profile  # noqa: E402
from lato2.data.cells import point_cells, unique_cells  # noqa: E402
from lato2.data.cluster import cluster_vertices  # noqa: E402
from lato2.data.vdf import sample_vdf  # noqa: E402
from lato2.flow import flow_loss, interpolate, sample_times, velocity_target  # noqa: E402
from lato2.mesh.normalize import normalize  # noqa: E402
from lato2.mesh.obj import load_obj  # noqa: E402
from lato2.nn.flops import flop_counter  # noqa: E402
from lato2.sparse import SparseTensor, subm_conv3d, subm_kernel_map  # noqa: E402
from lato2.tflow.model import TFlow  # noqa: E402
from lato2.tflow.occupancy import occupancy_grid  # noqa: E402
from lato2.tvae.batch import collate_meshes  # noqa: E402
from lato2.tvae.loss import tvae_loss  # noqa: E402
from lato2.tvae.model import TVAE  # noqa: E402
from lato2.utils.atomic import write_json  # noqa: E402
from lato2.vflow.model import VFlow  # noqa: E402
from lato2.vvae.loss import vvae_loss  # noqa: E402
from lato2.vvae.model import VVAE  # noqa: E402
from lato2.vvae.targets import VertexTargets  # noqa: E402

MODELS = ("vvae", "tvae", "vflow", "tflow")
ITEMS = ("vdf", *MODELS, "sparse_conv")
PAPER_MESH = "oded_goathead.obj"  # data/raw's one larger mesh (2,763 vertices), for benchmarks
TINY_MESH = "quaternius_animals_red_fox.obj"  # 247 vertices, quad-dominant
ERROR_CHARS = 1500

# --tiny: the profile's configs with these fields replaced (the test sizes of tests/)
TINY_GRID = {"fine_res": 32, "latent_res": 8}
TINY_POINTS = 4096
TINY = {
    "vvae": dict(
        point_width=16, enc_base_channels=16, enc_max_channels=32, enc_blocks=1, width=32,
        heads=2, enc_depth=2, dec_depth=2, window=4, dec_base_channels=16,
        dec_max_channels=32, dec_blocks=1, cross_heads=2,
    ),
    "tvae": dict(fourier_width=12, width=32, heads=2, enc_depth=2, dec_depth=1, edge_hidden=16),
    "vflow": dict(
        width=32, heads=2, depth=1, cond_width=8, cond_points=128, cond_tokens=16,
        cond_group=8, pos_width=12, fourier_width=12, latent_res=TINY_GRID["latent_res"],
    ),
    "tflow": dict(
        width=32, heads=2, depth=1, fourier_width=12, cg_channels=4,
        cg_res=TINY_GRID["latent_res"], cg_tokens_res=TINY_GRID["latent_res"] // 2,
    ),
}  # fmt: skip


# ------------------------------------------------------------------------------ set-up
@dataclass
class Setup:
    """Everything the items read: the device, the (possibly tiny) paper-profile params, the
    time budget and the mesh sample they all share."""

    dev: torch.device
    params: Params
    tiny: bool
    steps: int
    repeats: int
    deadline: float
    t0: float
    mesh_path: Path
    dense_max_voxels: int
    vvae_points: int
    matmul_tflops: float | None = None
    mesh: dict[str, np.ndarray] = field(default_factory=dict)

    def left_s(self) -> float:
        return self.deadline - time.perf_counter()


def profile_params(base: Path, profile: Path, tiny: bool) -> Params:
    """The paper profile laid over params.yaml; with ``tiny``, small widths on small grids
    (every other field, the switches included, stays the profile's)."""
    merged, p = apply_profile(base, profile)
    if not tiny:
        return p
    merged = {**merged, "grid": {**merged.get("grid", {}), **TINY_GRID}}
    merged["sample"] = {**merged.get("sample", {}), "num_points": TINY_POINTS}
    for section, over in TINY.items():
        merged[section] = {**merged.get(section, {}), **over}
    return type(p).model_validate(merged)


def sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def free(dev: torch.device) -> None:
    gc.collect()
    if dev.type == "cuda":
        torch.cuda.empty_cache()


def peak_mib(dev: torch.device) -> float | None:
    return torch.cuda.max_memory_allocated(dev) / 2**20 if dev.type == "cuda" else None


def reset_peak(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)


def autocast(dev: torch.device) -> torch.autocast:
    return torch.autocast(dev.type, dtype=torch.bfloat16)


def error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"[:ERROR_CHARS]


def device_name(dev: torch.device) -> str:
    if dev.type == "cuda":
        return torch.cuda.get_device_name(dev)
    return f"cpu {platform.machine()}".strip()


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_") or "device"


# ------------------------------------------------------------------------------ matmul
def matmul_tflops(dev: torch.device, n: int, reps: int) -> dict[str, Any]:
    """bf16 ``[n,n] @ [n,n]``: the best of ``reps`` timed products after a warm-up."""
    g = torch.Generator(device=dev).manual_seed(0)
    a = torch.randn(n, n, device=dev, dtype=torch.bfloat16, generator=g)
    b = torch.randn(n, n, device=dev, dtype=torch.bfloat16, generator=g)
    for _ in range(2):
        a @ b
    times = []
    for _ in range(reps):
        sync(dev)
        t = time.perf_counter()
        a @ b
        sync(dev)
        times.append(time.perf_counter() - t)
    best = min(times)
    return {"n": n, "dtype": "bfloat16", "seconds": best, "tflops": 2 * n**3 / best / 1e12}


# ------------------------------------------------------------------------------ mesh / VDF
def bench_vdf(s: Setup) -> dict[str, Any]:
    """Cluster the mesh's vertices on the fine grid and time `sample_vdf` at the profile's
    ``sample.num_points``; keeps the sample (and the cells derived from it) in ``s.mesh``."""
    p = s.params
    fine, latent, n = p.grid.fine_res, p.grid.latent_res, p.sample.num_points
    mesh = normalize(load_obj(s.mesh_path))
    t = time.perf_counter()
    cm = cluster_vertices(mesh, fine)
    cluster_s = time.perf_counter() - t
    times, sample = [], None
    for k in range(s.repeats):
        rng = np.random.default_rng(k)
        t = time.perf_counter()
        sample = sample_vdf(cm.mesh, n, rng, p.sample.normalize_vdf)
        times.append(time.perf_counter() - t)
    assert sample is not None
    verts = cm.mesh.vertices.astype(np.float32)
    s.mesh = {
        "points": sample.points,
        "normals": sample.normals,
        "vdf": sample.vdf,
        "mode": sample.mode,
        "vertices": verts,
        "edges": cm.mesh.edges(),
        "fine_coords": cm.fine_coords,
        "fine_offsets": cm.fine_offsets,
        # the store's coarse_coords: cells of the points and the vertices (record.py)
        "coarse": unique_cells(np.concatenate([verts, sample.points]), latent),
        # the structure S: cells of the points (latents.vvae_support: points)
        "structure": point_cells(sample.points, latent),
        # the fine-grid cells the V-VAE's encoder convs run on (its points pooled at fine_res)
        "fine_cells": unique_cells(sample.points, fine),
    }
    out_mib = sum(a.nbytes for a in (sample.points, sample.normals, sample.vdf, sample.mode))
    best = min(times)
    return {
        "mesh": s.mesh_path.name,
        "mesh_vertices": int(mesh.num_vertices),
        "clustered_vertices": int(cm.mesh.num_vertices),
        "faces": int(cm.mesh.num_faces),
        "num_points": n,
        "normalize_vdf": p.sample.normalize_vdf,
        "where": "host CPU (numpy), whatever --device",
        "cluster_s": cluster_s,
        "seconds": best,
        "seconds_all": times,
        "points_per_s": n / best,
        "output_mib": out_mib / 2**20,
    }


def token_counts(s: Setup) -> dict[str, dict[str, Any]]:
    """How many tokens each model sees per step, and why that many."""
    p, m = s.params, s.mesh
    name, nv, ne = s.mesh_path.name, len(m["vertices"]), len(m["edges"])
    lat, fine = p.grid.latent_res, p.grid.fine_res
    n_cells, n_struct = len(m["coarse"]), len(m["structure"])
    n_pts = s.vvae_points
    mesh_why = (
        f"one real mesh, data/raw/{name} ({nv} vertices after clustering at {fine}^3), "
        f"sampled as the profile's sample stage does ({p.sample.num_points} VDF points)"
    )
    b = {k: getattr(p, k).train.batch_size for k in MODELS}
    return {
        "vvae": {
            "tokens_per_step": b["vvae"] * n_cells,
            "latent_cells_per_mesh": n_cells,
            "points_per_mesh": n_pts,
            "fine_vertex_cells_per_mesh": len(m["fine_coords"]),
            "fine_point_cells_per_mesh": len(m["fine_cells"]),
            "batch": b["vvae"],
            "why": (
                f"tokens = the latent cells at {lat}^3 of {mesh_why}: the store's "
                f"coarse_coords (cells of its points and vertices; vvae.latent_support: "
                f"{p.vvae.latent_support}), {n_cells} per mesh, the V-VAE transformer's tokens; "
                f"the encoder reads all {n_pts} points (sample.num_points; the profile keeps "
                f"params.yaml's vvae.train_points = {p.vvae.train_points} per training step), "
                f"pooled into {len(m['fine_cells'])} fine cells at {fine}^3; the decoder is "
                f"teacher-forced to the mesh's {len(m['fine_coords'])} vertex cells; "
                f"batch = vvae.train.batch_size = {b['vvae']} copies of the mesh"
            ),
        },
        "tvae": {
            "tokens_per_step": b["tvae"] * nv,
            "vertices_per_mesh": nv,
            "edges_per_mesh": ne,
            "batch": b["tvae"],
            "why": (
                f"tokens = vertices of {mesh_why}: {nv} per mesh, its {ne} edges in the "
                f"encoder's adjacency mask and knn_k {p.tvae.knn_k} + "
                f"{p.tvae.num_random_negatives} random candidate pairs per vertex; "
                f"batch = tvae.train.batch_size = {b['tvae']}. The profile inherits "
                f"params.yaml's tvae.max_vertices = {p.tvae.max_vertices} (CPU scale), which "
                f"would leave a mesh this size out of training; ingest.max_vertices is "
                f"{p.ingest.max_vertices}"
            ),
        },
        "vflow": {
            "tokens_per_step": b["vflow"] * n_struct,
            "cells_per_mesh": n_struct,
            "cond_points": p.vflow.cond_points,
            "cond_tokens": p.vflow.cond_tokens,
            "batch": b["vflow"],
            "why": (
                f"tokens = the cells of the structure S at {lat}^3 (cells of the points, "
                f"lato2.data.cells.point_cells, as cache-latents and generation take S) of "
                f"{mesh_why}: {n_struct} per mesh; condition {p.vflow.cond_points} of its "
                f"face_area points in {p.vflow.cond_tokens} tokens (vflow.cond_points / "
                f"cond_tokens); batch = vflow.train.batch_size = {b['vflow']}. The profile "
                f"inherits params.yaml's vflow.max_cells = {p.vflow.max_cells} (CPU scale)"
            ),
        },
        "tflow": {
            "tokens_per_step": b["tflow"] * nv,
            "vertices_per_mesh": nv,
            "context_tokens": p.tflow.cg_tokens_res**3,
            "batch": b["tflow"],
            "why": (
                f"tokens = vertices of {mesh_why}: {nv} per mesh, cross-attending to "
                f"{p.tflow.cg_tokens_res}^3 c_g tokens of its {p.tflow.cg_res}^3 occupancy "
                f"(the store's coarse_coords); batch = tflow.train.batch_size = "
                f"{b['tflow']} meshes, one per pack. The profile inherits params.yaml's "
                f"tflow.max_vertices = token_budget = {p.tflow.token_budget} (CPU scale), "
                f"below this mesh"
            ),
        },
    }


# ------------------------------------------------------------------------------ attention
@dataclass
class SdpaCall:
    args: tuple[Any, ...]
    kwargs: dict[str, Any]


def _detach(x: Any) -> Any:
    return x.detach() if isinstance(x, Tensor) else x


def _kind(args: tuple[Any, ...], kwargs: dict[str, Any]) -> tuple[Any, ...]:
    """What decides which SDPA kernels can run a call: head sizes, self or cross (query and
    key lengths equal or not), the mask's presence and dtype, the input dtypes."""
    q, k, v = args[:3]
    mask = kwargs.get("attn_mask", args[3] if len(args) > 3 else None)
    return (
        q.shape[-1],
        v.shape[-1],
        q.shape[-2] == k.shape[-2],
        None if mask is None else str(mask.dtype),
        tuple(str(t.dtype) for t in (q, k, v)),
        tuple(sorted(k for k in kwargs if k != "attn_mask")),
    )


class SdpaRecorder(TorchFunctionMode):
    """Records the first call of each kind (`_kind`) of ``F.scaled_dot_product_attention``
    made inside it, at most ``limit`` kinds, and counts all calls."""

    def __init__(self, limit: int = 6) -> None:
        super().__init__()
        self.limit, self.count = limit, 0
        self.calls: list[SdpaCall] = []
        self._seen: set[Any] = set()

    def __torch_function__(self, func, types, args=(), kwargs=None):  # type: ignore[override]
        kwargs = kwargs or {}
        if func is F.scaled_dot_product_attention:
            self.count += 1
            key = _kind(args, kwargs)
            if key not in self._seen and len(self.calls) < self.limit:
                self._seen.add(key)
                detached = {k: _detach(v) for k, v in kwargs.items()}
                self.calls.append(SdpaCall(tuple(_detach(a) for a in args), detached))
        return func(*args, **kwargs)


RANK = {"math": 0, "efficient": 1, "flash": 2, "cpu": 3}


def probe_sdpa(call: SdpaCall, dev: torch.device, probe_cpu: bool = False) -> dict[str, Any]:
    """Which SDPA backend runs one recorded call (forward and backward, under bf16 autocast
    as in training): ``flash``, else ``efficient``, else ``math`` (``ok`` false); ``cpu``
    on CPU, where only the CPU kernels exist (``probe_cpu`` runs the probe there anyway:
    the test's way through the CUDA branch)."""
    q, k, v = call.args[:3]
    rest = dict(call.kwargs)
    mask = rest.get("attn_mask", call.args[3] if len(call.args) > 3 else None)
    info: dict[str, Any] = {
        "q": list(q.shape),
        "k": list(k.shape),
        "v": list(v.shape),
        "dtype_in": str(q.dtype),
        "mask": None if mask is None else {"shape": list(mask.shape), "dtype": str(mask.dtype)},
    }
    if dev.type != "cuda" and not probe_cpu:
        return {**info, "sdpa_backend": "cpu", "ok": True}
    from torch.nn.attention import SDPBackend, sdpa_kernel

    for name, backend in (
        ("flash", SDPBackend.FLASH_ATTENTION),
        ("efficient", SDPBackend.EFFICIENT_ATTENTION),
    ):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                qkv = [t.detach().clone().requires_grad_(t.is_floating_point()) for t in (q, k, v)]
                with sdpa_kernel([backend]), autocast(dev):
                    out = F.scaled_dot_product_attention(*qkv, *call.args[3:], **rest)
                out.float().sum().backward()
                sync(dev)
            info[name] = "ok"
            info["dtype_run"] = str(out.dtype)
        except RuntimeError as exc:
            why = "; ".join(str(w.message) for w in caught)[:ERROR_CHARS]
            info[name] = error_text(exc) + (f" [warnings: {why}]" if why else "")
    best = next((n for n in ("flash", "efficient") if info.get(n) == "ok"), "math")
    return {**info, "sdpa_backend": best, "ok": best != "math"}


def attention_report(rec: SdpaRecorder, dev: torch.device) -> dict[str, Any]:
    calls = []
    for c in rec.calls:
        try:
            calls.append(probe_sdpa(c, dev))
        except Exception as exc:  # a probe failure is a finding, not the end of the model
            calls.append({"sdpa_backend": "math", "ok": False, "error": error_text(exc)})
    if not calls:
        return {"sdpa_backend": None, "ok": False, "calls_per_step": 0, "calls": []}
    worst = min((c["sdpa_backend"] for c in calls), key=RANK.__getitem__)
    return {
        "sdpa_backend": worst,
        "ok": all(c["ok"] for c in calls),
        "calls_per_step": rec.count,
        "calls": calls,
    }


# ------------------------------------------------------------------------------ models
@dataclass
class ModelCase:
    """A model, its loss on a fixed device batch, and what a step holds."""

    model: nn.Module
    loss: Callable[[], Tensor]
    tokens: int  # per step
    extra: dict[str, Any] = field(default_factory=dict)


def build(make: Callable[[], nn.Module], dev: torch.device) -> nn.Module:
    """Construct on the device (a 300M-parameter init is slow on the host); modules that
    refuse to be built there are built on the host and moved."""
    try:
        with torch.device(dev):
            m = make()
    except Exception:
        m = make()
    return m.to(dev)


def _repeat(a: np.ndarray, b: int) -> Tensor:
    return torch.from_numpy(np.concatenate([a] * b))


def _owner(n: int, b: int) -> Tensor:
    return torch.arange(b).repeat_interleave(n)


def case_vvae(s: Setup, b: int) -> ModelCase:
    p, m, dev = s.params, s.mesh, s.dev
    fine, latent = p.grid.fine_res, p.grid.latent_res
    model = build(lambda: VVAE(p.vvae, fine, latent), dev)
    k = min(s.vvae_points, len(m["points"]))
    pts = {key: _repeat(m[key][:k], b).to(dev) for key in ("points", "normals", "vdf", "mode")}
    pts_batch = _owner(k, b).to(dev)
    nc, nf = len(m["coarse"]), len(m["fine_coords"])
    support = torch.cat([_owner(nc, b)[:, None], _repeat(m["coarse"], b).long()], 1).to(dev)
    fine_coords = _repeat(m["fine_coords"], b).to(dev)
    fine_batch = _owner(nf, b).to(dev)
    fine_offsets = _repeat(m["fine_offsets"], b).to(dev)

    def loss() -> Tensor:  # lato2.vvae.batch.model_inputs, then the stage's loss
        targets = VertexTargets(fine_coords, fine_batch, fine_offsets, fine)
        out = model(
            points=pts["points"], normals=pts["normals"], vdf=pts["vdf"],
            points_batch=pts_batch, batch_size=b, support=support, targets=targets,
            vdf_mode=pts["mode"],
        )  # fmt: skip
        return vvae_loss(out, targets, p.vvae)[0]

    return ModelCase(model, loss, b * nc, {"points_per_step": b * k})


def case_tvae(s: Setup, b: int) -> ModelCase:
    p, m, dev = s.params, s.mesh, s.dev
    model = build(lambda: TVAE(p.tvae), dev)
    g = torch.Generator().manual_seed(0)
    mesh = (m["vertices"].astype(np.float64), m["edges"])
    batch = collate_meshes([mesh] * b, p.tvae.knn_k, p.tvae.num_random_negatives, g).to(dev)
    assert batch.pairs is not None

    def loss() -> Tensor:
        return tvae_loss(model(batch), batch, p.tvae)["loss"]

    return ModelCase(
        model, loss, b * len(m["vertices"]), {"candidate_pairs_per_step": len(batch.pairs)}
    )


def case_vflow(s: Setup, b: int) -> ModelCase:
    p, m, dev = s.params, s.mesh, s.dev
    c = p.vflow
    model = build(lambda: VFlow(c), dev)
    g = torch.Generator().manual_seed(0)
    cells = torch.from_numpy(m["structure"].astype(np.int64))
    z = SparseTensor.from_list(
        [cells] * b, [torch.randn(len(cells), c.latent_channels, generator=g)] * b, c.latent_res
    ).to(dev)
    face = m["mode"] == 0  # the face_area points: the condition pool (vflow.data)
    pool_p, pool_n = torch.from_numpy(m["points"][face]), torch.from_numpy(m["normals"][face])
    idx = torch.randint(len(pool_p), (b, c.cond_points), generator=g)
    pts = (pool_p[idx] + c.cond_noise * torch.randn(b, c.cond_points, 3, generator=g)).to(dev)
    nrm = pool_n[idx].to(dev) if c.cond_normals else None
    nv = torch.full((b,), len(m["vertices"]), dtype=torch.int64, device=dev)
    rows = z.coords[:, 0].long()

    def loss() -> Tensor:  # vflow_loss, the condition subset drawn once (above)
        t = sample_times(b, c.t_distribution, c.t_mean, c.t_std, device=dev)
        eps = torch.randn(z.feats.shape, device=dev, dtype=z.feats.dtype)
        drop = torch.rand(b, device=dev) < c.cond_dropout
        z_t = z.replace(interpolate(z.feats, eps, t, rows))
        return flow_loss(model(z_t, t, nv, pts, nrm, drop), velocity_target(z.feats, eps))

    return ModelCase(model, loss, b * len(cells), {"cond_points": c.cond_points})


def case_tflow(s: Setup, b: int) -> ModelCase:
    p, m, dev = s.params, s.mesh, s.dev
    c = p.tflow
    if c.parametrisation != "velocity" or c.objective != "flow":
        raise ValueError("this bench times the paper's velocity flow (tflow.parametrisation)")
    model = build(lambda: TFlow(c), dev)
    g = torch.Generator().manual_seed(0)
    n = len(m["vertices"])
    coords = torch.from_numpy(m["vertices"])[None].expand(b, n, 3).contiguous().to(dev)
    valid = torch.ones(b, n, dtype=torch.bool, device=dev)
    z = torch.randn(b, n, c.latent_dim, generator=g).to(dev)
    cells = torch.from_numpy(m["coarse"].astype(np.int64))
    occ = occupancy_grid([cells] * b, c.cg_res).to(dev)

    def loss() -> Tensor:  # tflow_losses, velocity parametrisation
        t = sample_times(b, c.t_distribution, c.t_mean, c.t_std, device=dev)
        eps = torch.randn(z.shape, device=dev, dtype=z.dtype)
        drop = torch.rand(b, device=dev) < c.cg_dropout
        v = model(interpolate(z, eps, t), t, coords, valid, occ, drop)
        return flow_loss(v, velocity_target(z, eps), valid)

    return ModelCase(model, loss, b * n, {"context_tokens": c.cg_tokens_res**3})


CASES: dict[str, Callable[[Setup, int], ModelCase]] = {
    "vvae": case_vvae,
    "tvae": case_tvae,
    "vflow": case_vflow,
    "tflow": case_tflow,
}


def run_case(s: Setup, name: str, b: int) -> dict[str, Any]:
    """Build the model's case at batch ``b`` and `measure` it; everything is freed after."""
    free(s.dev)
    torch.manual_seed(0)
    t = time.perf_counter()
    case = CASES[name](s, b)
    build_s = time.perf_counter() - t
    try:
        return {"batch": b, "build_s": build_s, **measure(s, case)}
    finally:
        del case
        free(s.dev)


def measure(s: Setup, case: ModelCase) -> dict[str, Any]:
    """Warm-up step (attention recorded), one FLOP-counted step, then ``s.steps`` timed
    steps (fewer if the budget runs out), each forward under bf16 autocast + backward."""
    dev, model = s.dev, case.model
    model.train()
    losses: list[float] = []

    def step() -> None:
        with autocast(dev):
            loss = case.loss()
        loss.backward()
        model.zero_grad(set_to_none=True)
        losses.append(float(loss.detach()))

    sync(dev)
    reset_peak(dev)
    rec = SdpaRecorder()
    with rec:
        step()
    sync(dev)
    flops: int | None = None
    flop_error, by_op = None, {}
    try:  # a counter failure costs the MFU, not the timings
        with flop_counter() as fc:
            step()
        flops = int(fc.get_total_flops())
        by_op = {str(k).split(".")[-2 if str(k).endswith("default") else -1]: int(v)
                 for k, v in fc.get_flop_counts().get("Global", {}).items()}  # fmt: skip
    except Exception as exc:
        flop_error = error_text(exc)
        model.zero_grad(set_to_none=True)
    sync(dev)
    times: list[float] = []
    for _ in range(s.steps):
        sync(dev)
        t = time.perf_counter()
        step()
        sync(dev)
        times.append(time.perf_counter() - t)
        if s.left_s() < 0:
            break
    peak = peak_mib(dev)
    sec = float(np.median(times))
    achieved = flops / sec if flops else None
    ref = s.matmul_tflops
    return {
        "params": sum(q.numel() for q in model.parameters()),
        "trainable_params": sum(q.numel() for q in model.parameters() if q.requires_grad),
        "tokens_per_step": case.tokens,
        **case.extra,
        "steps_timed": len(times),
        "step_s": sec,
        "step_s_all": times,
        "tokens_per_s": case.tokens / sec,
        "peak_memory_mib": peak,
        "flops_per_step": flops,
        "flops_by_op": by_op,
        "flop_count_error": flop_error,
        "achieved_tflops": achieved / 1e12 if achieved else None,
        "mfu_vs_matmul": achieved / (ref * 1e12) if achieved and ref else None,
        "losses": losses,
        "loss_finite": all(math.isfinite(x) for x in losses),
        "attention": attention_report(rec, dev),
    }


def bench_model(s: Setup, name: str) -> dict[str, Any]:
    """`run_case` at the profile's batch; after a CUDA OOM there, once more at batch 1."""
    b = getattr(s.params, name).train.batch_size
    try:
        return run_case(s, name, b)
    except torch.OutOfMemoryError as exc:
        if b == 1:
            raise
        first = error_text(exc)
    free(s.dev)
    return {**run_case(s, name, 1), "oom_at_batch": b, "oom_error": first}


# ------------------------------------------------------------------------------ sparse conv
def _timed(fn: Callable[[], object], dev: torch.device, repeats: int) -> dict[str, Any]:
    """Best time of ``repeats`` calls after a warm-up, and the peak memory of one call above
    what was allocated before it (CUDA; None on CPU)."""
    fn()
    sync(dev)
    reset_peak(dev)
    base = torch.cuda.memory_allocated(dev) if dev.type == "cuda" else 0
    fn()
    sync(dev)
    peak = None if dev.type != "cuda" else (torch.cuda.max_memory_allocated(dev) - base) / 2**20
    times = []
    for _ in range(repeats):
        sync(dev)
        t = time.perf_counter()
        fn()
        sync(dev)
        times.append(time.perf_counter() - t)
    return {"seconds": min(times), "peak_memory_mib": peak}


def _rate(entry: dict[str, Any], flops: float, ref: float | None) -> dict[str, Any]:
    tf = flops / entry["seconds"] / 1e12
    return {**entry, "tflops": tf, "of_matmul": tf / ref if ref else None}


def _sparse_cases(
    x: SparseTensor, weight: nn.Parameter, s: Setup, ref: float | None
) -> dict[str, Any]:
    """Both algorithms, forward+backward (input and weight gradients) under bf16 autocast."""
    c = weight.shape[1]
    pairs = subm_kernel_map(x).num_pairs
    out: dict[str, Any] = {"voxels": x.num_voxels, "pairs": pairs}
    for algo in ("im2col", "gather_scatter"):

        def step(algo: str = algo) -> None:
            inp = x.feats.detach().requires_grad_(True)
            with autocast(s.dev):
                y = subm_conv3d(x.replace(inp), weight, algo=algo).feats  # type: ignore[arg-type]
            y.backward(torch.ones_like(y))
            weight.grad = None

        try:
            out[algo] = _rate(_timed(step, s.dev, s.repeats), 3 * 2 * pairs * c * c, ref)
        except Exception as exc:
            out[algo] = {"ok": False, "error": error_text(exc)}
    return out


def dense_region(cells: np.ndarray, max_voxels: int) -> tuple[str, np.ndarray, np.ndarray, str]:
    """The active region's bounding box if it has at most ``max_voxels`` voxels, else a crop
    of it (each side at most ``max_voxels^(1/3)``) centred on the active voxel nearest the
    cells' centroid, so that it holds surface."""
    lo, hi = cells.min(0).astype(np.int64), cells.max(0).astype(np.int64) + 1
    box = hi - lo
    if int(np.prod(box)) <= max_voxels:
        return "bbox", lo, box, f"the bounding box ({int(np.prod(box))} voxels) fits"
    side = int(math.floor(max_voxels ** (1 / 3) + 1e-9))
    size = np.minimum(box, side)
    anchor = cells[np.argmin(np.abs(cells - cells.mean(0)).sum(1))].astype(np.int64)
    start = np.clip(anchor - size // 2, lo, hi - size)
    why = (
        f"the bounding box {box.tolist()} ({int(np.prod(box))} voxels) exceeds "
        f"--dense-max-voxels {max_voxels}: a {size.tolist()} crop around the active voxel "
        f"nearest the centroid; the sparse conv is also timed on the crop's voxels"
    )
    return "crop", start, size, why


def _dense_conv(
    xr: SparseTensor, weight: nn.Parameter, start: np.ndarray, size: np.ndarray, s: Setup
) -> dict[str, Any]:
    """Dense ``conv3d`` (padding 1, cuDNN) forward+backward on the zero-filled region holding
    the voxels of ``xr``, and its relative difference from the sparse conv there."""
    dev, c = s.dev, weight.shape[1]
    ijk = (xr.coords[:, 1:] - torch.from_numpy(start).to(dev)).long()
    grid = torch.zeros(1, c, *size.tolist(), dtype=torch.bfloat16, device=dev)
    grid[0][:, ijk[:, 0], ijk[:, 1], ijk[:, 2]] = xr.feats.T
    w = nn.Parameter(weight.detach().reshape(3, 3, 3, c, c).permute(4, 3, 0, 1, 2).contiguous())

    def step() -> None:
        inp = grid.detach().requires_grad_(True)
        with autocast(dev):
            y = F.conv3d(inp, w, padding=1)
        y.backward(torch.ones_like(y))
        w.grad = None

    flops = 3 * 2 * 27 * int(np.prod(size)) * c * c
    out = _rate(_timed(step, dev, s.repeats), flops, s.matmul_tflops)
    with torch.no_grad(), autocast(dev):  # the two agree at the active voxels
        yd = F.conv3d(grid, w, padding=1)[0][:, ijk[:, 0], ijk[:, 1], ijk[:, 2]].T.float()
        ys = subm_conv3d(xr, weight).feats.float()
    out["max_rel_err_vs_sparse"] = float((yd - ys).norm() / ys.norm().clamp_min(1e-12))
    return out


def bench_sparse_conv(s: Setup) -> dict[str, Any]:
    """The V-VAE's fine-grid submanifold conv (3^3, ``enc_channels(0)`` channels) on the
    fine cells of the VDF points, against dense ``conv3d`` on the same region."""
    dev, p = s.dev, s.params
    res, c = p.grid.fine_res, p.vvae.enc_channels(0)
    cells = s.mesh["fine_cells"].astype(np.int64)
    ref = s.matmul_tflops
    g = torch.Generator().manual_seed(0)
    weight = nn.Parameter((torch.randn(27, c, c, generator=g) / math.sqrt(27 * c)).to(dev))

    def sparse(ijk: np.ndarray) -> SparseTensor:
        coords = torch.from_numpy(np.concatenate([np.zeros((len(ijk), 1), np.int64), ijk], 1))
        feats = torch.randn(len(ijk), c, generator=g).to(torch.bfloat16)
        return SparseTensor(coords.to(dev), feats.to(dev), res, 1)

    x = sparse(cells)
    maps = []
    for _ in range(2):  # a fresh tensor has no cached map; the second build is the one kept
        fresh = SparseTensor(x.coords, x.feats, res, 1, check=False)
        sync(dev)
        t = time.perf_counter()
        subm_kernel_map(fresh)
        sync(dev)
        maps.append(time.perf_counter() - t)
    del fresh
    lo, hi = cells.min(0), cells.max(0) + 1
    out: dict[str, Any] = {
        "fine_res": res,
        "channels": c,
        "feats_dtype": "bfloat16 (weights fp32, bf16 autocast)",
        "what": (
            "3^3 submanifold conv (a ResBlock's), forward + backward (input and weight "
            "gradients), at the fine-grid feature width vvae.enc_channels(0) (the point "
            "net's output) on the cells of the VDF points"
        ),
        "occupancy": len(cells) / res**3,
        "active_bbox": (hi - lo).tolist(),
        "kernel_map_s": maps[-1],
        "sparse_full": _sparse_cases(x, weight, s, ref),
    }
    del x
    free(dev)
    region, start, size, why = dense_region(cells, s.dense_max_voxels)
    inside = np.all((cells >= start) & (cells < start + size), 1)
    xr = sparse(cells[inside])
    out["sparse_region"] = _sparse_cases(xr, weight, s, ref)
    dense: dict[str, Any] = {
        "region": region,
        "start": start.tolist(),
        "shape": size.tolist(),
        "why": why,
        "voxels": int(np.prod(size)),
        "active_voxels": int(inside.sum()),
    }
    bench_flag = torch.backends.cudnn.benchmark
    try:
        torch.backends.cudnn.benchmark = True  # the dense baseline gets cuDNN's best algorithm
        dense.update(_dense_conv(xr, weight, start, size, s))
        best = min(
            (out["sparse_region"][a] for a in ("im2col", "gather_scatter")),
            key=lambda e: e.get("seconds", math.inf),
        )
        if "seconds" in best:
            out["speedup_vs_dense"] = dense["seconds"] / best["seconds"]
    except Exception as exc:  # an OOM here keeps the sparse numbers
        dense.update(ok=False, error=error_text(exc))
    finally:
        torch.backends.cudnn.benchmark = bench_flag
    out["dense"] = dense
    return out


# ------------------------------------------------------------------------------ driver
def guarded(s: Setup, results: dict[str, Any], name: str, fn: Callable[[], dict]) -> None:
    """``results[name] = fn()`` with ``ok``; an exception becomes its error text, a spent
    budget a skip note."""
    if s.left_s() <= 0:
        spent = time.perf_counter() - s.t0
        results[name] = {"ok": False, "skipped": f"time budget spent ({spent:.0f} s elapsed)"}
        print(f"[bench_gpu] {name}: skipped (budget spent)", flush=True)
        return
    print(f"[bench_gpu] {name} ...", flush=True)
    t = time.perf_counter()
    try:
        out = {"ok": True, **fn()}
    except Exception as exc:
        out = {
            "ok": False,
            "error": error_text(exc),
            "traceback": traceback.format_exc()[-ERROR_CHARS:],
        }
    out["item_s"] = time.perf_counter() - t
    results[name] = out
    free(s.dev)
    status = "ok" if out["ok"] else f"FAILED: {out['error'].splitlines()[0][:200]}"
    print(f"[bench_gpu] {name}: {status} ({out['item_s']:.1f} s)", flush=True)


def run_item(s: Setup, item: str) -> dict[str, Any]:
    if not s.mesh:
        raise RuntimeError("no mesh sample: the vdf item failed")
    return bench_sparse_conv(s) if item == "sparse_conv" else bench_model(s, item)


def clean(x: Any) -> Any:
    """JSON-ready: numpy scalars to Python, tuples to lists, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _count(n: int) -> str:
    return f"{n / 1e6:.1f}M" if n >= 1e6 else f"{n / 1e3:.1f}k"


def table(r: dict[str, Any]) -> str:
    mm = r.get("matmul", {})
    lines = [
        f"bench_gpu: {r['device_name']} (torch {r['torch_version']}, CUDA {r['cuda_version']})"
        f"{' --tiny' if r['tiny'] else ''}; bf16 matmul {_fmt(mm.get('tflops'), '.4g')} "
        f"TFLOP/s; {r['elapsed_s']:.0f} s",
        f"{'model':<6} {'tok/step':>9} {'tok/s':>10} {'step s':>8} {'peak MiB':>9} "
        f"{'params':>8} {'TFLOP/st':>9} {'MFU':>6}  sdpa",
    ]
    for name in MODELS:
        e = r.get(name)
        if e is None:
            continue
        if not e.get("ok"):
            lines.append(f"{name:<6} {e.get('skipped') or e.get('error', '').splitlines()[0]}")
            continue
        att = e["attention"]
        sdpa = f"{att['sdpa_backend']}{'' if att['ok'] else ' (not ok)'}"
        fl = e["flops_per_step"]
        lines.append(
            f"{name:<6} {e['tokens_per_step']:>9d} {e['tokens_per_s']:>10.4g} "
            f"{e['step_s']:>8.4f} {_fmt(e['peak_memory_mib'], '9.0f'):>9} "
            f"{_count(e['params']):>8} {_fmt(fl and fl / 1e12, '9.4g'):>9} "
            f"{_fmt(e['mfu_vs_matmul'], '6.3f'):>6}  {sdpa}"
        )
    c = r.get("sparse_conv")
    if c is not None and c.get("ok"):
        full, reg, d = c["sparse_full"], c["sparse_region"], c["dense"]
        lines.append(
            f"sparse conv C={c['channels']} at {c['fine_res']}^3: {full['voxels']} voxels "
            f"(occupancy {c['occupancy']:.2e}), fwd+bwd im2col "
            f"{_fmt(full['im2col'].get('seconds'), '.4f')} s, gather_scatter "
            f"{_fmt(full['gather_scatter'].get('seconds'), '.4f')} s, map {c['kernel_map_s']:.4f} s"
        )
        dense = (
            f"{_fmt(d.get('seconds'), '.4f')} s, {_fmt(d.get('peak_memory_mib'), '.0f')} MiB"
            if d.get("ok", True)
            else f"FAILED {d['error'].splitlines()[0][:120]}"
        )
        lines.append(
            f"  dense conv3d on the {d['region']} {d['shape']} ({reg['voxels']} active): "
            f"{dense}; sparse im2col there "
            f"{_fmt(reg['im2col'].get('seconds'), '.4f')} s; speedup_vs_dense "
            f"{_fmt(c.get('speedup_vs_dense'), '.2f')}"
        )
    elif c is not None:
        lines.append(f"sparse conv: {c.get('skipped') or c.get('error', '').splitlines()[0]}")
    v = r.get("vdf")
    if v is not None and v.get("ok"):
        lines.append(
            f"vdf: {v['num_points']} points on {v['mesh']} in {v['seconds']:.3f} s "
            f"({v['points_per_s'] / 1e6:.2f} M points/s, host CPU)"
        )
    elif v is not None:
        lines.append(f"vdf: {v.get('skipped') or v.get('error', '').splitlines()[0]}")
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="tiny sizes (CPU, seconds)")
    ap.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    ap.add_argument("--out", type=Path, default=None, help="JSON (docs/gpu/bench_gpu_<dev>.json)")
    ap.add_argument("--budget-s", type=float, default=420.0, help="skip items after this")
    ap.add_argument("--steps", type=int, default=None, help="timed steps per model (3; tiny 2)")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--profile", type=Path, default=ROOT / "profiles" / "paper.yaml")
    ap.add_argument("--mesh", type=Path, default=None, help="an OBJ (default: data/raw's)")
    ap.add_argument("--items", nargs="+", choices=ITEMS, default=list(ITEMS))
    ap.add_argument("--vvae-points", type=int, default=None, help="(default sample.num_points)")
    ap.add_argument("--dense-max-voxels", type=int, default=256**3)
    args = ap.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the bench; returns the JSON's dict. A ``--tiny`` CPU run uses one torch thread
    (a shared 2-core CPU stalls oversubscribed threads; ARCHITECTURE.md) and restores the
    count after."""
    args = parse_args(argv)
    threads = torch.get_num_threads()
    on_cpu = args.device == "cpu" or (args.device == "auto" and not torch.cuda.is_available())
    if args.tiny and on_cpu:
        torch.set_num_threads(1)
    try:
        return _run(args)
    finally:
        torch.set_num_threads(threads)


def _run(args: argparse.Namespace) -> dict[str, Any]:
    t0 = time.perf_counter()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda, but torch sees no CUDA device")
    use_cuda = args.device == "cuda" or (args.device == "auto" and torch.cuda.is_available())
    dev = torch.device("cuda", torch.cuda.current_device()) if use_cuda else torch.device("cpu")
    params = profile_params(args.params, args.profile, args.tiny)
    mesh = args.mesh or ROOT / "data" / "raw" / (TINY_MESH if args.tiny else PAPER_MESH)
    s = Setup(
        dev=dev,
        params=params,
        tiny=args.tiny,
        steps=args.steps or (2 if args.tiny else 3),
        repeats=2 if args.tiny else 3,
        deadline=t0 + args.budget_s,
        t0=t0,
        mesh_path=mesh,
        dense_max_voxels=args.dense_max_voxels,
        vvae_points=args.vvae_points or params.sample.num_points,
    )
    name = device_name(dev)
    r: dict[str, Any] = {
        "device_name": name,
        "device_type": dev.type,
        "torch_version": torch.__version__,
        "cuda_version": torch.version.cuda,
        "cudnn_version": torch.backends.cudnn.version() if use_cuda else None,
        "python": platform.python_version(),
        "torch_threads": torch.get_num_threads(),
        "tiny": args.tiny,
        "budget_s": args.budget_s,
        "argv": args.argv,
        "profile": f"{args.params.name} + {args.profile.name}",
        "grid": params.grid.model_dump(),
        "autocast": "bfloat16",
        "note": "forward + backward per step (the model's training loss), no optimizer step",
    }
    if use_cuda:
        props = torch.cuda.get_device_properties(dev)
        r["device_memory_gib"] = props.total_memory / 2**30
        r["device_capability"] = f"{props.major}.{props.minor}"
    print(
        f"[bench_gpu] {name}, torch {torch.__version__}, budget {args.budget_s:.0f} s", flush=True
    )
    n = 8192 if use_cuda else (256 if args.tiny else 1024)
    guarded(s, r, "matmul", lambda: matmul_tflops(dev, n, 10 if use_cuda else 3))
    s.matmul_tflops = r["matmul"].get("tflops")
    guarded(s, r, "vdf", lambda: bench_vdf(s))
    if s.mesh:
        r["token_counts"] = token_counts(s)
    for item in ITEMS[1:]:
        if item in args.items:
            guarded(s, r, item, lambda item=item: run_item(s, item))
    r["elapsed_s"] = time.perf_counter() - t0
    out = (
        args.out
        or ROOT / "docs" / "gpu" / f"bench_gpu_{slug(name)}{'_tiny' if args.tiny else ''}.json"
    )
    r = clean(r)
    write_json(out, r)
    print(table(r))
    print(f"[bench_gpu] wrote {out}", flush=True)
    return r


if __name__ == "__main__":
    main()
