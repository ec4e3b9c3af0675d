"""The regeneration step both edits share: held latents -> T-Flow -> edges -> faces.

The kept faces are copied verbatim; the T-Flow samples the junction vertices' latents with
every other vertex's latent held at that of its kept connectivity; the decoded edges that
touch the junction, together with the kept edges, go through `recover_faces`, and of its
polygons only those with a junction corner that leave every edge in at most two faces
(counting the kept ones first) are added, marked new. With ``edit.close_holes`` the
junction is then repaired (`repair`, which generation shares): the new faces that cut any
other face are dropped, and the loops that are still open around the junction are closed
(`lato2.topology.close`); those faces are marked ``filled`` as well as new: the T-Flow's
faces alone are too sparse at CPU scale to close a seam. A fill triangle is taken only when
it cuts nothing (pymeshlab's test, `quality.self_intersecting_mask`): a minimum-area fill of
a long twisted loop can cut through the surface, and a hole is the lesser defect. With
``edit.centre_fill``, a hole that is still open gets a fan from a new vertex at its
centroid (`centre_fans`), the only vertices an edit adds (numbered after the inputs').
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lato2.config import Params
from lato2.config.edit import EditConfig
from lato2.edit.quality import (
    face_components,
    self_intersecting_faces,
    self_intersecting_mask,
    vertex_components,
)
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.sampling import triangle_frames
from lato2.nn.io import load_checked
from lato2.tflow.connect import connect_edges, face_config, load_tflow
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats
from lato2.topology.close import boundary_loops, close_holes, polygon_edge_keys
from lato2.topology.faces import recover_faces
from lato2.tvae.model import TVAE


@dataclass(frozen=True)
class Models:
    tflow: TFlow
    stats: LatentStats
    tvae: TVAE

    @classmethod
    def load(cls, tflow_dir: str | Path, tvae_dir: str | Path) -> Models:
        tflow, stats = load_tflow(tflow_dir)
        return cls(tflow, stats, load_checked(tvae_dir, TVAE))


@dataclass(frozen=True)
class Edit:
    mesh: PolyMesh
    new: np.ndarray  # [F] bool: the regenerated faces (after the kept ones)
    junction: np.ndarray  # [V] bool: the vertices whose latents were sampled
    filled: np.ndarray  # [F] bool: the new faces of the hole closing (after the T-Flow's)
    repeated: int = 0  # input polygons dropped as repeats of another (stitching)


def add_faces(
    n: int, kept: list[np.ndarray], candidates: list[np.ndarray], junction: np.ndarray,
    bridge: np.ndarray | None = None,
) -> list[np.ndarray]:  # fmt: skip
    """The candidates that may join the kept faces: a junction corner, not a kept polygon,
    no edge in a third face; with ``bridge`` (a part label per vertex), only faces across
    two parts (``--keep-internal``)."""
    keys, counts = np.unique(polygon_edge_keys(kept, n), return_counts=True)
    used = dict(zip(keys.tolist(), counts.tolist(), strict=True))
    seen = {tuple(sorted(p.tolist())) for p in kept}
    out = []
    for p in candidates:
        if not junction[p].any() or tuple(sorted(p.tolist())) in seen:
            continue
        if bridge is not None and len(np.unique(bridge[p])) < 2:
            continue
        ek = polygon_edge_keys([p], n).tolist()
        if any(used.get(k, 0) >= 2 for k in ek):
            continue
        for k in ek:
            used[k] = used.get(k, 0) + 1
        seen.add(tuple(sorted(p.tolist())))
        out.append(p)
    return out


FILL_UNITS = ("loop", "triangle")


def clean_fills(
    vertices: np.ndarray,
    polygons: list[np.ndarray],
    loops: list[list[np.ndarray]],
    unit: str = "loop",
) -> list[np.ndarray]:
    """The loops' fill faces that leave the self-intersecting face count as it was.

    ``unit="loop"`` takes or refuses each loop's fill whole (largest loop first): a hole
    stays a hole or is closed. ``unit="triangle"`` keeps every triangle that cuts nothing
    (`prune_fills`): a long seam or gap whose minimum-area fill cuts the surface in one
    place still gets the rest of its band, which is what lowers the boundary edges of
    stitched seams and generated surfaces."""
    if unit not in FILL_UNITS:
        raise ValueError(f"fill unit must be one of {', '.join(FILL_UNITS)}, got {unit!r}")
    if not loops:
        return []
    if unit == "triangle":
        return prune_fills(vertices, polygons, [t for tris in loops for t in tris])
    # One pymeshlab pass with every fill in place first finds the fills that cut nothing:
    # those pass the one-at-a-time test whatever else is accepted, and no other fill's test
    # depends on them, so only the rest are tried one at a time.
    order = sorted(loops, key=len, reverse=True)
    every = PolyMesh.from_polygons(vertices, [*polygons, *(t for tris in order for t in tris)])
    hit = self_intersecting_mask(every)[len(polygons) :]
    ends = np.cumsum([len(tris) for tris in order])
    doubtful = [bool(hit[e - len(tris) : e].any()) for tris, e in zip(order, ends, strict=True)]
    base = (
        self_intersecting_faces(PolyMesh.from_polygons(vertices, polygons)) if any(doubtful) else 0
    )
    out: list[np.ndarray] = []
    for tris, doubt in zip(order, doubtful, strict=True):
        if doubt:
            mesh = PolyMesh.from_polygons(vertices, [*polygons, *out, *tris])
            if self_intersecting_faces(mesh) > base:
                continue
        out += tris
    return out


def prune_fills(
    vertices: np.ndarray, polygons: list[np.ndarray], fills: list[np.ndarray]
) -> list[np.ndarray]:
    """Of the fill faces ``fills``, those left when the ones that pymeshlab finds
    self-intersecting with everything in place are dropped, and then, repeatedly, every one
    that puts an edge in a third face or has free edges on at least half its sides (it would
    add as many boundary edges as it closes). Dropping only removes intersections, so one
    pymeshlab pass settles them all: the end has no fill face that cuts anything, and the
    original faces are hit as before. The rest is edge counting (a cascade can take many
    rounds: a fan whose first triangle goes frees the next)."""
    if not fills:
        return []
    n, k = len(vertices), len(polygons)
    mesh = PolyMesh.from_polygons(vertices, [*polygons, *fills])
    hit = self_intersecting_mask(mesh)[k:]
    fills = [t for t, b in zip(fills, hit, strict=True) if not b]
    base_keys, base_counts = np.unique(polygon_edge_keys(polygons, n), return_counts=True)
    while fills:
        fm = PolyMesh.from_polygons(vertices, fills)
        key = polygon_edge_keys(fills, n)  # in the order of fm's half-edges
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
        at = np.clip(np.searchsorted(base_keys, key), 0, max(len(base_keys) - 1, 0))
        old = np.where(base_keys[at] == key, base_counts[at], 0) if len(base_keys) else 0
        use, off = counts[inv] + old, fm.face_offsets[:-1]
        free = np.add.reduceat((use == 1).astype(np.int64), off)
        bad = (np.maximum.reduceat(use, off) > 2) | (2 * free >= fm.face_size)
        if not bad.any():
            return fills
        fills = [t for t, b in zip(fills, bad, strict=True) if not b]
    return []


def repair(
    vertices: np.ndarray,
    kept: list[np.ndarray],
    new: list[np.ndarray],
    region: np.ndarray,
    parts: np.ndarray | None,
    max_hole_edges: int,
    fill_unit: str = "triangle",
    drop_self_intersecting: bool = True,
    bridge: bool = False,
    quads: bool = True,
    regrow: int = 0,
    refill_plain: bool = False,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The ``new`` faces that stay and the fill triangles, for a mesh of ``kept`` faces
    (never touched) and ``new`` ones (generated): first, with ``drop_self_intersecting``,
    the new faces that cut any face are dropped (two generated faces that cross are both
    wrong at least in part, and their place is a hole like any other); then the boundary
    loops that touch ``region`` are closed (`close_holes`, across ``parts``, bridged with
    ``bridge``, 4-edge holes among quads as quads with ``quads``) and cleaned
    (`clean_fills`). Editing and generation both end with it.

    ``regrow`` rounds then reopen the holes that are still open: a hole stays open when
    every fill of it cuts a face next to it (a fold or flap of generated faces lies over
    it), so the new and fill faces on its rim that its fill would cut are dropped and the
    larger hole is closed again. Only those faces go, not the whole rim: dropping every face
    around a hole (an earlier version) let the fills cut across the shape.

    With ``parts`` and ``refill_plain``, each closing ends with a second, plain fill (no
    preference across parts, no quads) of the loops that are still open: the preferred
    band or quad of a loop can cut a face where its plain triangulation cuts nothing.
    Most of the stitched dev seams' last open loops were such (docs/experiments.md, "The
    stitching rules, one at a time")."""
    if drop_self_intersecting and new:
        hit = self_intersecting_mask(PolyMesh.from_polygons(vertices, [*kept, *new]))[len(kept) :]
        new = [p for p, h in zip(new, hit, strict=True) if not h]

    def close(faces: list[np.ndarray]) -> list[np.ndarray]:
        loops = close_holes(vertices, faces, region, parts, max_hole_edges, bridge, quads)
        out = clean_fills(vertices, faces, loops, fill_unit)
        if parts is not None and refill_plain:  # what the fills across parts left open
            every = [*faces, *out]
            loops = close_holes(vertices, every, region, None, max_hole_edges, False, False)
            out += clean_fills(vertices, every, loops, fill_unit)
        return out

    def blocking(faces: list[np.ndarray]) -> np.ndarray:
        """``[len(faces)]``: the ``faces`` (never ``kept``) with a corner on an open loop that
        the loop's fill, put in place, makes self-intersecting (pymeshlab's test)."""
        every = [*kept, *faces]
        out = np.zeros(len(faces), bool)
        loops = [lp for lp in boundary_loops(every) if len(lp) <= max_hole_edges]
        loops = [lp for lp in loops if region[lp].any()]
        if not loops:
            return out
        fills = close_holes(vertices, every, region, parts, max_hole_edges, False, quads)
        tris = [t for f in fills for t in f]
        if not tris:
            return out
        hit = self_intersecting_mask(PolyMesh.from_polygons(vertices, [*every, *tris]))
        rim = np.zeros(len(vertices), bool)
        rim[np.concatenate(loops)] = True
        on_rim = np.array([bool(rim[p].any()) for p in faces], bool)
        return hit[len(kept) : len(every)] & on_rim

    fill = close([*kept, *new])
    for _ in range(regrow):
        drop = blocking([*new, *fill])
        if not drop.any():
            break
        m = len(new)
        new = [p for p, d in zip(new, drop[:m], strict=True) if not d]
        fill = [p for p, d in zip(fill, drop[m:], strict=True) if not d]
        fill += close([*kept, *new, *fill])
    return new, fill


def centre_fans(
    vertices: np.ndarray,
    faces: list[np.ndarray],
    region: np.ndarray,
    max_hole_edges: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """New vertices ``[M,3]`` and the triangles that close the holes still open after
    `repair`, one fan from a new vertex at each hole's centroid (a Steiner point).

    Why: a hole whose every triangulation needs a diagonal that is already an edge of the
    mesh (it would put that edge in a third face) cannot be closed from its own corners;
    on stitched dev seams many of the loops left open are such (docs/experiments.md,
    "Centre fans"). A fan from a new vertex adds only new edges. Loops of
    4 to ``max_hole_edges`` edges that touch ``region`` are tried (a 3-loop's fan is its own
    triangle, split); a fan is taken whole, and only when none of
    its triangles cuts a face (pymeshlab's test, with every fan in place: a fan that cuts
    another fan is refused with it) or is degenerate. Fans are wound against their loop, as
    every fill is. The new vertices are numbered from ``len(vertices)`` in loop order."""
    v = np.asarray(vertices, np.float64)
    n = len(v)
    loops = [  # simple loops (`boundary_loops`): a fan never repeats an edge
        lp for lp in boundary_loops(faces) if 4 <= len(lp) <= max_hole_edges and region[lp].any()
    ]
    if not loops:
        return np.zeros((0, 3)), []
    centres = np.array([v[lp].mean(0) for lp in loops])
    fans = [
        np.stack([np.roll(lp, -1), lp, np.full(len(lp), n + k)], 1) for k, lp in enumerate(loops)
    ]
    x = np.r_[v, centres]
    tris = np.concatenate(fans)
    area, _ = triangle_frames(x, tris)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-12)
    hit = self_intersecting_mask(PolyMesh.from_polygons(x, [*faces, *tris]))[len(faces) :]
    bad = hit | (area <= 1e-12 * scale * scale)
    ends = np.cumsum([len(f) for f in fans])
    ok = [not bad[e - len(f) : e].any() for f, e in zip(fans, ends, strict=True)]
    keep = np.flatnonzero(ok)
    out = [t for k in keep for t in fans[k]]
    # renumber the kept fans' centres densely after the input vertices
    remap = np.full(n + len(loops), -1)
    remap[:n] = np.arange(n)
    remap[n + keep] = n + np.arange(len(keep))
    return centres[keep], [remap[t] for t in out]


def attached(n: int, kept: list[np.ndarray], new: list[np.ndarray]) -> np.ndarray:
    """``[len(new)]`` bool: the ``new`` faces that are connected (through shared vertices,
    over any faces) to a ``kept`` face. A patch of regenerated faces that touches no input
    joins nothing, and at a seam it only adds boundary edges and components. With no kept
    face at all there is nothing to anchor to, and every new face counts as attached."""
    if not kept or not new:
        return np.ones(len(new), bool)
    label = face_components(n, [*kept, *new])
    anchored = np.zeros(label.max() + 1, bool)
    anchored[label[: len(kept)]] = True
    return anchored[label[len(kept) :]]


def reattach(
    vertices: np.ndarray, faces: list[np.ndarray], spare: list[np.ndarray], join_only: bool
) -> list[np.ndarray]:
    """The ``spare`` polygons (input faces the edit dropped) that go back: each puts no edge
    in a third face and cuts nothing; with ``join_only`` only those that join two
    components of the mesh (a piece of an input that the dropped faces alone held on)."""
    n = len(vertices)
    out: list[np.ndarray] = []
    spare = list(spare)
    for _ in range(16):
        every = [*faces, *out]
        keys, counts = np.unique(polygon_edge_keys(every, n), return_counts=True)
        use = dict(zip(keys.tolist(), counts.tolist(), strict=True))
        used = np.zeros(n, bool)
        if every:
            used[np.concatenate(every)] = True
        label = vertex_components(PolyMesh.from_polygons(vertices, every))
        take, rest = [], []
        for p in spare:
            ek = polygon_edge_keys([p], n).tolist()
            fits = all(use.get(k, 0) < 2 for k in ek)
            joins = len(np.unique(label[p[used[p]]])) >= 2
            if fits and (joins or not join_only):
                for k in ek:
                    use[k] = use.get(k, 0) + 1
                take.append(p)
            else:
                rest.append(p)
        if not take:
            break
        hit = self_intersecting_mask(PolyMesh.from_polygons(vertices, [*every, *take]))
        hit = hit[len(every) :]
        good = [p for p, h in zip(take, hit, strict=True) if not h]
        if not good:
            break
        out += good
        spare = rest + [p for p, h in zip(take, hit, strict=True) if h]
    return out


def reclose(
    vertices: np.ndarray,
    kept: list[np.ndarray],
    new: list[np.ndarray],
    fill: list[np.ndarray],
    region: np.ndarray,
    parts: np.ndarray | None,
    cfg: EditConfig,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """`repair` once more over faces that already went through it (``new`` and ``fill``
    may lose faces to the regrow, never to the self-intersection drop), the fills told
    apart from the T-Flow's faces as before."""
    was_fill = {tuple(p.tolist()) for p in fill}
    faces, more = repair(
        vertices, kept, [*new, *fill], region, parts, cfg.max_hole_edges, cfg.fill_unit,
        False, cfg.bridge, regrow=cfg.regrow_rounds, refill_plain=cfg.refill_plain,
    )  # fmt: skip
    new = [p for p in faces if tuple(p.tolist()) not in was_fill]
    return new, [p for p in faces if tuple(p.tolist()) in was_fill] + more


def regenerate(
    vertices: np.ndarray,
    kept: list[np.ndarray],
    junction: np.ndarray,
    models: Models,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
    key: str = "edit",
    bridge: np.ndarray | None = None,
    parts: np.ndarray | None = None,
    spare: list[np.ndarray] | None = None,
) -> Edit:
    """The mesh of ``vertices`` (any frame: normalised here for the flow) with the ``kept``
    polygons and new faces over the ``junction`` vertices (module docstring); ``parts``: the
    input of each vertex (stitching), so that hole closing bridges the inputs."""
    v = np.asarray(vertices, np.float64)
    n, junction = len(v), np.asarray(junction, bool)
    kept_mesh = PolyMesh.from_polygons(v, kept)
    known = kept_mesh.edges()
    centre, scale = bbox_transform(v, key)
    x = np.clip((v - centre) / scale, -0.5, 0.5)
    pred = connect_edges(
        x, models.tflow, models.stats, models.tvae, params, steps, seed, key=key,
        hold=(~junction, known),
    )  # fmt: skip
    e, p = pred.edges.cpu().numpy(), pred.probs.cpu().numpy()
    near = junction[e[:, 0]] | junction[e[:, 1]]
    edges = np.concatenate([known, e[near]])
    probs = np.concatenate([np.ones(len(known), np.float32), p[near]])
    edges, first = np.unique(edges, axis=0, return_index=True)
    topo = face_config(params, models.tflow)
    cand = recover_faces(x, edges, probs[first], topo.max_face_sides, topo)
    new = add_faces(n, kept, [np.asarray(c, np.int64) for c in cand], junction, bridge)
    fill: list[np.ndarray] = []
    cfg = params.edit
    if cfg.close_holes:
        new, fill = repair(
            v, kept, new, junction, parts, cfg.max_hole_edges, cfg.fill_unit,
            cfg.drop_self_intersecting, cfg.bridge, regrow=cfg.regrow_rounds,
            refill_plain=cfg.refill_plain,
        )  # fmt: skip
    changed = False
    if cfg.drop_islands:
        ok, m = attached(n, kept, [*new, *fill]), len(new)
        new = [p for p, a in zip(new, ok[:m], strict=True) if a]
        fill = [p for p, a in zip(fill, ok[m:], strict=True) if a]
        changed = not ok.all()
    if spare and cfg.reattach != "off":
        back = reattach(v, [*kept, *new, *fill], spare, cfg.reattach == "join")
        kept, changed = [*kept, *back], changed or bool(back)
    if changed and cfg.close_holes:  # both open loops of their own: close those too
        new, fill = reclose(v, kept, new, fill, junction, parts, cfg)
    if cfg.close_holes and cfg.centre_fill:
        extra, fans = centre_fans(v, [*kept, *new, *fill], junction, cfg.max_hole_edges)
        v, fill = np.r_[v, extra], [*fill, *fans]
        junction = np.r_[junction, np.ones(len(extra), bool)]
    mesh = PolyMesh.from_polygons(v, [*kept, *new, *fill])
    mark = np.r_[np.zeros(len(kept), bool), np.ones(len(new) + len(fill), bool)]
    filled = np.r_[np.zeros(len(kept) + len(new), bool), np.ones(len(fill), bool)]
    return Edit(mesh, mark, junction, filled)
