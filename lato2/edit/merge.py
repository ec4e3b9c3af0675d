"""The regeneration step both edits share: held latents -> T-Flow -> edges -> faces.

The kept faces are copied verbatim; the T-Flow samples the junction vertices' latents with
every other vertex's latent held at that of its kept connectivity; the decoded edges that
touch the junction, together with the kept edges, go through `recover_faces`, and of its
polygons only those with a junction corner that leave every edge in at most two faces
(counting the kept ones first) are added, marked new. With ``edit.close.close_holes`` the
junction is then repaired (`lato2.topology.repair`, which generation shares, as
``edit.close`` says): the new faces that cut any other face are dropped, and the loops that
are still open around the junction are closed; those faces are marked ``filled`` as well as
new: the T-Flow's faces alone are too sparse at CPU scale to close a seam. With
``edit.close.centre_fill``, a hole that is still open gets a fan from a new vertex at its
centroid (`lato2.topology.fans`), the only vertices an edit adds (numbered after the
inputs'). What stays here is what only editing needs: the junction's candidate faces
(`add_faces`), islands (`attached`), reattached input faces (`reattach`), the second
closing they call for (`reclose`) and, last, the new faces made edge-manifold against the
kept ones (`seam_manifold`) and the holes its drops open filled again (`refill_manifold`),
so that the writer's repair (`lato2.mesh.manifold`, which
also removes faces, splits bow-tie vertices into copies and reverses faces) finds nothing
to change in the kept faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.config import Params
from lato2.config.close import CloseConfig
from lato2.edit.quality import face_components, vertex_components
from lato2.mesh.intersect import self_intersecting_mask
from lato2.mesh.manifold import chained_pairs, corner_fans, edge_groups
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.connect import TopologyModels, connect_edges, face_config
from lato2.topology.close import close_holes, polygon_edge_keys
from lato2.topology.faces import recover_faces
from lato2.topology.fans import centre_fans
from lato2.topology.fill import clean_fills
from lato2.topology.repair import repair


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
    cfg: CloseConfig,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """`repair` once more over faces that already went through it (``new`` and ``fill``
    may lose faces to the regrow, never to the self-intersection drop), the fills told
    apart from the T-Flow's faces as before. Only editing closes twice: its islands and
    reattached input faces leave open loops of their own."""
    was_fill = {tuple(p.tolist()) for p in fill}
    again = cfg.model_copy(update={"drop_self_intersecting": False})
    faces, more = repair(vertices, kept, [*new, *fill], region, parts, again)
    new = [p for p in faces if tuple(p.tolist()) not in was_fill]
    return new, [p for p in faces if tuple(p.tolist()) in was_fill] + more


def seam_manifold(
    n: int, kept: list[np.ndarray], new: list[np.ndarray], rounds: int = 8
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``(keep [len(new)] bool, new polygons oriented)``: the ``new`` faces that may join the
    ``kept`` ones (which never change) without breaking the manifold, each wound as its kept
    neighbours.

    1. A new face with a repeated corner, or with an edge that already has two faces
       (kept ones first, then the new ones in order), goes.
    2. A vertex whose faces form more than one fan (joined through shared edges) keeps the
       fans that hold a kept face (or, with none, its first fan); the new faces of its other
       fans go. Repeated: each drop can leave a bow-tie elsewhere.
    3. Orientation, breadth-first from the kept faces across edges of two faces: a new face
       traverses each such edge against its neighbour (reversed keeping its first corner).

    Why: the writer makes every mesh edge-manifold, and it splits a bow-tie vertex into
    copies at one position: the regenerated band then hangs on by corners only (one more
    component per fan; a reader that welds the copies sees non-manifold edges again), and
    its orientation pass reverses whichever side is smaller, kept faces included."""
    new = [np.asarray(p, np.int64) for p in new]
    keep = np.array([len(np.unique(p)) == len(p) >= 3 for p in new], bool)
    if not keep.any():
        return keep, new
    keys, counts = np.unique(polygon_edge_keys(kept, n) if kept else [], return_counts=True)
    used = dict(zip(keys.astype(np.int64).tolist(), counts.tolist(), strict=True))
    for k, p in enumerate(new):
        if not keep[k]:
            continue
        ek = polygon_edge_keys([p], n).tolist()
        if any(used.get(e, 0) >= 2 for e in ek):
            keep[k] = False
            continue
        for e in ek:
            used[e] = used.get(e, 0) + 1
    nk = len(kept)
    for _ in range(rounds):
        idx = np.flatnonzero(keep)
        mesh = PolyMesh.from_polygons(np.zeros((n, 3)), [*kept, *(new[k] for k in idx)])
        if not mesh.num_faces:
            break
        label = corner_fans(mesh, chained_pairs(*edge_groups(mesh)))
        face = np.repeat(np.arange(mesh.num_faces), mesh.face_size)
        fi = mesh.face_index
        has_kept = np.zeros(int(label.max()) + 1, bool)
        has_kept[label[face < nk]] = True
        first = np.full(len(has_kept), fi.size)
        np.minimum.at(first, label, np.arange(fi.size))
        vert = np.zeros(len(has_kept), np.int64)
        vert[label] = fi
        # per vertex: the fans it keeps: those with a kept face, else its first fan
        any_kept = np.zeros(n, bool)
        any_kept[vert[has_kept]] = True
        lead = np.full(n, fi.size)
        np.minimum.at(lead, vert, first)
        stay = has_kept | (~any_kept[vert] & (first == lead[vert]))
        bad = np.unique(face[~stay[label]])
        bad = bad[bad >= nk] - nk
        if not len(bad):
            break
        keep[idx[bad]] = False
    return keep, _orient_new(n, kept, new, keep)


def _orient_new(
    n: int, kept: list[np.ndarray], new: list[np.ndarray], keep: np.ndarray
) -> list[np.ndarray]:
    """`seam_manifold`'s rule 3 (the dropped faces as they are)."""
    faces = [*kept, *new]
    alive = np.r_[np.ones(len(kept), bool), keep]
    by_edge: dict[int, list[int]] = {}
    for f, p in enumerate(faces):
        if alive[f]:
            for e in polygon_edge_keys([p], n).tolist():
                by_edge.setdefault(e, []).append(f)
    out = list(faces)

    def directed(p: np.ndarray) -> set[tuple[int, int]]:
        return set(zip(p.tolist(), np.roll(p, -1).tolist(), strict=True))

    done = np.zeros(len(faces), bool)
    done[: len(kept)] = True
    frontier = list(range(len(kept)))
    while frontier:
        nxt = []
        for f in frontier:
            mine = directed(out[f])
            for e in polygon_edge_keys([out[f]], n).tolist():
                pair = by_edge.get(e, [])
                if len(pair) != 2:
                    continue
                g = pair[0] if pair[1] == f else pair[1]
                if done[g]:
                    continue
                done[g] = True
                if directed(out[g]) & mine:  # both traverse the edge one way: reverse g
                    out[g] = np.concatenate([out[g][:1], out[g][:0:-1]])
                nxt.append(g)
        frontier = nxt
    return out[len(kept) :]


def refill_manifold(
    vertices: np.ndarray, faces: list[np.ndarray], region: np.ndarray, close: CloseConfig,
    rounds: int = 2,
) -> list[np.ndarray]:  # fmt: skip
    """Plain fills of the holes that `seam_manifold`'s drops opened (loops touching
    ``region``), each made edge-manifold against ``faces`` (which stay) in turn; up to
    ``rounds`` times. Why: the closing ran before the drops, so a seam that it had closed
    comes out with the small holes (mostly single triangles) where a bow-tie or a third
    face on an edge was taken out; a fill of such a hole joins the fans it touches and
    makes no new one."""
    out: list[np.ndarray] = []
    for _ in range(rounds):
        every = [*faces, *out]
        loops = close_holes(vertices, every, region, None, close.max_hole_edges, False)
        more = clean_fills(vertices, every, loops, close.fill_unit)
        if not more:
            break
        ok, more = seam_manifold(len(vertices), every, more)
        more = [p for p, a in zip(more, ok, strict=True) if a]
        if not more:
            break
        out += more
    return out


def regenerate(
    vertices: np.ndarray,
    kept: list[np.ndarray],
    junction: np.ndarray,
    models: TopologyModels,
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
    pred = connect_edges(x, models, params, steps, seed, key=key, hold=(~junction, known))
    e, p = pred.edges.cpu().numpy(), pred.probs.cpu().numpy()
    near = junction[e[:, 0]] | junction[e[:, 1]]
    edges = np.concatenate([known, e[near]])
    probs = np.concatenate([np.ones(len(known), np.float32), p[near]])
    edges, first = np.unique(edges, axis=0, return_index=True)
    topo = face_config(params, models.flow)
    cand = recover_faces(x, edges, probs[first], topo.max_face_sides, topo)
    new = add_faces(n, kept, [np.asarray(c, np.int64) for c in cand], junction, bridge)
    fill: list[np.ndarray] = []
    cfg, close = params.edit, params.edit.close
    if close.close_holes:
        new, fill = repair(v, kept, new, junction, parts, close)
    changed = False
    if cfg.drop_islands:
        ok, m = attached(n, kept, [*new, *fill]), len(new)
        new = [p for p, a in zip(new, ok[:m], strict=True) if a]
        fill = [p for p, a in zip(fill, ok[m:], strict=True) if a]
        changed = not ok.all()
    if spare and cfg.reattach != "off":
        back = reattach(v, [*kept, *new, *fill], spare, cfg.reattach == "join")
        kept, changed = [*kept, *back], changed or bool(back)
    if changed and close.close_holes:  # both open loops of their own: close those too
        new, fill = reclose(v, kept, new, fill, junction, parts, close)
    if close.close_holes and close.centre_fill:
        extra, fans = centre_fans(v, [*kept, *new, *fill], junction, close.max_hole_edges)
        v, fill = np.r_[v, extra], [*fill, *fans]
        junction = np.r_[junction, np.ones(len(extra), bool)]
    ok, both = seam_manifold(len(v), kept, [*new, *fill])
    m = len(new)
    new = [p for p, a in zip(both[:m], ok[:m], strict=True) if a]
    fill = [p for p, a in zip(both[m:], ok[m:], strict=True) if a]
    if close.close_holes:
        fill += refill_manifold(v, [*kept, *new, *fill], junction, close)
    mesh = PolyMesh.from_polygons(v, [*kept, *new, *fill])
    mark = np.r_[np.zeros(len(kept), bool), np.ones(len(new) + len(fill), bool)]
    filled = np.r_[np.zeros(len(kept) + len(new), bool), np.ones(len(fill), bool)]
    return Edit(mesh, mark, junction, filled)
