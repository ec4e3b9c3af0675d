"""Random recipes: primitive -> subdivision -> warps -> placement -> composition.

Vertex counts are drawn log-uniformly up to each part's share of ``max_vertices`` and every
step's vertex count is known before it runs, so the budget is met by construction instead of
by rejection. The recipe string names what was applied, e.g. ``synth:torus+twist+taper`` or
``synth:cube+cc&cone+open+noise|tri`` (``&`` joins parts, ``|`` precedes whole-mesh steps;
``open`` marks a cylinder/cone left without a cap).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lato2.config.synth import SynthConfig
from lato2.mesh.normalize import normalize
from lato2.mesh.polymesh import PolyMesh
from lato2.synth import deform, primitives
from lato2.synth.checks import sheared_quad_share
from lato2.synth.compose import concatenate, place, random_rotation
from lato2.synth.subdivide import (
    midpoint_split,
    midpoint_split_count,
    quad_split,
    quad_split_count,
    triangulate,
)

# Fewest vertices each primitive can have; a kind is only drawn when it fits the budget.
MIN_VERTICES = {"cube": 8, "cylinder": 6, "cone": 4, "uv_sphere": 5, "torus": 9, "icosphere": 12}
# Relative draw weights: the triangle-only icosphere less often, so most meshes stay quad-led.
WEIGHTS = {
    "cube": 1.0,
    "cylinder": 1.0,
    "cone": 1.0,
    "uv_sphere": 1.0,
    "torus": 1.0,
    "icosphere": 0.5,
}
MIN_PART_BUDGET = 12  # a composed mesh gives each part at least this many vertices
# A warp that shears more than this share of a part's quads past half an edge is retried
# weaker, down to an eighth of its drawn size, then left out (`_gentle_warp`).
MAX_NEW_SHEARED = 0.02
WARP_STRENGTHS = (1.0, 0.5, 0.25, 0.125)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if hi > lo else float(lo)


def _fit(target: int, count: Callable[[int, int], int], s_min: int, r_min: int, ratio: float):
    """Grid sizes (s, r) with s/r about ``ratio`` and count(s, r) as close to ``target`` as
    possible without exceeding it (count(s_min, r_min) <= target is the caller's promise)."""
    s = max(s_min, round((target * ratio) ** 0.5))
    while s > s_min and count(s, r_min) > target:
        s -= 1
    r = r_min
    while count(s, r + 1) <= target:
        r += 1
    return s, r


def _primitive(rng: np.random.Generator, kind: str, target: int) -> PolyMesh:
    """A primitive of ``kind`` with at most ``target`` (>= MIN_VERTICES[kind]) vertices."""
    vc = primitives.vertex_count
    if kind == "cube":
        return primitives.cube(max(1, int(((target - 2) / 6) ** 0.5)))
    if kind == "icosphere":
        mesh = primitives.icosahedron()
        while midpoint_split_count(mesh) <= target:
            mesh = midpoint_split(mesh)
        v = mesh.vertices
        return mesh.with_vertices(0.5 * v / np.linalg.norm(v, axis=1, keepdims=True))
    if kind == "torus":
        s, r = _fit(target, lambda a, b: vc("torus", major=a, minor=b), 3, 3, rng.uniform(1, 4))
        return primitives.torus(s, r, tube_ratio=rng.uniform(0.15, 0.6))
    if kind == "uv_sphere":
        s, r = _fit(target, lambda a, b: vc(kind, segments=a, rings=b), 3, 2, rng.uniform(1, 4))
        return primitives.uv_sphere(s, r)
    cap = str(rng.choice(["ngon", "fan", "none"], p=[0.6, 0.25, 0.15]))
    if cap == "fan" and target < MIN_VERTICES[kind] + 2:
        cap = "ngon"
    ratio = _log_uniform(rng, 0.5, 8.0)
    s, r = _fit(target, lambda a, b: vc(kind, segments=a, rings=b, cap=cap), 3, 1, ratio)
    build = primitives.cylinder if kind == "cylinder" else primitives.cone
    return build(s, r, cap=cap)


def _subdivided(
    rng: np.random.Generator, kind: str, target: int, budget: int
) -> tuple[PolyMesh, list[str]]:
    """Build a coarser primitive and quad-split it 1-2 times (linear or Catmull-Clark)."""
    levels = 1 if rng.random() < 0.7 else 2
    smooth = bool(rng.random() < 0.5)
    base = max(MIN_VERTICES[kind], target // 4**levels)
    mesh = _primitive(rng, kind, base)
    done = 0
    while done < levels and quad_split_count(mesh) <= budget:
        mesh = quad_split(mesh, smooth=smooth)
        done += 1
    name = ("cc" if smooth else "sub") + (str(done) if done > 1 else "")
    return mesh, [name] if done else []


def _warp(rng: np.random.Generator, v: np.ndarray, op: str, strength: float = 1.0) -> np.ndarray:
    """Warp ``v`` by ``op`` at ``strength`` times its drawn size. The draws do not depend on
    ``strength``, so a retry from the same RNG state draws the same warp, only weaker."""
    if op == "twist":
        return deform.twist(v, strength * rng.uniform(0.15, 0.6) * rng.choice([-1.0, 1.0]))
    if op == "taper":
        return deform.taper(v, 1.0 + strength * (rng.uniform(0.2, 1.8) - 1.0))
    if op == "bend":
        return deform.bend(
            v, strength * min(np.pi, rng.uniform(0.3, 1.0) * deform.max_bend_angle(v))
        )
    return deform.smooth_noise(v, rng, strength=strength * rng.uniform(0.15, 0.6))


def _gentle(
    rng: np.random.Generator, mesh: PolyMesh, v: np.ndarray, warp: Callable[[float], np.ndarray]
) -> np.ndarray | None:
    """``warp(strength)`` at the largest of ``WARP_STRENGTHS`` that shears at most
    ``MAX_NEW_SHEARED`` more of the quads than before (`sheared_quad_share`), or None when
    none does. ``warp`` draws from ``rng``, and the same draws at any strength, so the RNG
    ends where one call leaves it, however many strengths were tried."""
    before = sheared_quad_share(mesh.with_vertices(v))
    state, out = rng.bit_generator.state, None
    for strength in WARP_STRENGTHS:
        rng.bit_generator.state = state
        w = warp(strength)
        if sheared_quad_share(mesh.with_vertices(w)) <= before + MAX_NEW_SHEARED:
            out = w
            break
    return out


def draw_part(rng: np.random.Generator, budget: int, cfg: SynthConfig) -> tuple[PolyMesh, str]:
    """One primitive with at most ``budget`` vertices, subdivided and warped in its own frame."""
    kinds = [k for k, n in MIN_VERTICES.items() if n <= budget]
    weight = np.array([WEIGHTS[k] for k in kinds])
    kind = str(rng.choice(kinds, p=weight / weight.sum()))
    target = int(_log_uniform(rng, MIN_VERTICES[kind], budget))
    if rng.random() < cfg.subdivide_fraction:
        mesh, ops = _subdivided(rng, kind, target, budget)
    else:
        mesh, ops = _primitive(rng, kind, target), []
    if not mesh.is_watertight():
        ops.insert(0, "open")
    if rng.random() < 0.7:  # elongate/flatten before warping, so warps act on varied shapes
        v0 = mesh.vertices
        w = _gentle(rng, mesh, v0, lambda s: v0 * rng.uniform(0.35, 1.0, size=3) ** s)
        mesh = mesh if w is None else mesh.with_vertices(w)
    warps = [op for op in ("twist", "taper", "bend", "noise") if rng.random() < cfg.deform_fraction]
    v = mesh.vertices
    for op in rng.permutation(warps):
        w = _gentle(rng, mesh, v, lambda s, op=str(op), v=v: _warp(rng, v, op, s))
        if w is not None:
            v = w
            ops.append(str(op))
    return mesh.with_vertices(v), "+".join([kind, *ops])


def draw_mesh(rng: np.random.Generator, cfg: SynthConfig) -> tuple[PolyMesh, str]:
    """A full random mesh, normalised into [-0.5, 0.5]^3, with at most ``cfg.max_vertices``."""
    parts_max = min(cfg.max_parts, cfg.max_vertices // MIN_PART_BUDGET)
    n_parts = 1
    if parts_max >= 2 and rng.random() < cfg.compose_fraction:
        n_parts = int(rng.integers(2, parts_max + 1))
    budget = cfg.max_vertices // n_parts
    parts, names = [], []
    for _ in range(n_parts):
        mesh, name = draw_part(rng, budget, cfg)
        if n_parts > 1 or rng.random() < 0.5:
            offset = rng.normal(scale=0.3, size=3) if n_parts > 1 else np.zeros(3)
            scale = rng.uniform(0.35, 1.0) if n_parts > 1 else 1.0
            mesh = place(mesh, random_rotation(rng), scale, offset)
        parts.append(mesh)
        names.append(name)
    mesh = concatenate(parts)
    post = []
    if rng.random() < cfg.triangulate_fraction:
        mesh = triangulate(mesh)
        post.append("tri")
        if rng.random() < 0.3 and midpoint_split_count(mesh) <= cfg.max_vertices:
            mesh = midpoint_split(mesh)
            post.append("msplit")
    recipe = "synth:" + "&".join(names) + ("|" + "+".join(post) if post else "")
    return normalize(mesh), recipe
