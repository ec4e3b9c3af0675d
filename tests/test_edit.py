"""Editing (issue 14): stitching, part transformation, selections, held latents, junctions.

Tiny random-weight models: these tests check what holds whatever the weights (kept faces,
held latents, errors), not the quality of the regenerated faces."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny import RAW, TINY_PARAMS, TTINY
from typer.testing import CliRunner

from lato2.config import parse_params
from lato2.config.tvae import TVAEConfig
from lato2.edit.region import stitch_junction, transition_faces
from lato2.edit.selection import SelectionError, parse_rotation, select_vertices
from lato2.edit.stitch import stitch
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj, save_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import edge_components, quality_report
from lato2.nn.io import save_model
from lato2.tflow.basis import basis_args, latent_basis
from lato2.tflow.connect import TopologyModels
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats, known_latent, sample_topology
from lato2.tvae.model import TVAE
from pipeline.cli import app

FISH = RAW / "oded_fish_control_mesh.obj"
FTINY = dict(width=32, heads=2, depth=2, fourier_width=12, cg_channels=8, cg_tokens_res=4)
PARAMS = {**TINY_PARAMS, "tflow": {**FTINY, "latent_dim": 6, "cg_res": 8, "steps": 3,
                                  "parametrisation": "sketch", "pair_k": 8}}  # fmt: skip


@pytest.fixture(scope="module")
def models() -> TopologyModels:
    torch.manual_seed(0)
    tvae = TVAE(TVAEConfig(**TTINY, latent_dim=6)).eval()
    flow = TFlow(parse_params(PARAMS).tflow).eval()
    with torch.no_grad():
        for p in flow.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return TopologyModels(
        flow, LatentStats(np.full(6, 0.1, np.float32), np.full(6, 2.0, np.float32)), tvae
    )


def test_inpainted_sampling_holds_the_known_latents_exactly(models: TopologyModels) -> None:
    mesh = normalize(load_obj(FISH))
    v, e = mesh.vertices.astype(np.float32), mesh.edges()
    hold = np.arange(len(v)) % 3 != 0
    st = models.stats
    z = sample_topology(models.flow, st, v, None, 3, 1.0, 0, "k", models.vae, (hold, e)).z
    ones = torch.ones(1, len(v), dtype=torch.bool)
    args = basis_args(models.flow.config)
    basis = latent_basis(models.vae, torch.as_tensor(v)[None], ones, st.mean, st.std, **args)
    want = known_latent(models.vae, st, v, e, basis) * torch.as_tensor(st.std) + torch.as_tensor(
        st.mean
    )
    assert torch.equal(z[torch.as_tensor(hold)], want[torch.as_tensor(hold)])
    free = sample_topology(models.flow, st, v, None, 3, 1.0, 0, "k", models.vae).z
    assert not torch.equal(free[torch.as_tensor(hold)], want[torch.as_tensor(hold)])


def test_stitching_two_copies_placed_apart_keeps_each_copys_faces(models: TopologyModels) -> None:
    mesh = normalize(load_obj(FISH))
    far = mesh.with_vertices(mesh.vertices + [3.0, 0.0, 0.0])
    out = stitch([mesh, far], models, parse_params(PARAMS), align="none")
    polys = [tuple(p.tolist()) for p in out.mesh.polygons()]
    n = mesh.num_vertices
    want = [tuple(p.tolist()) for p in mesh.polygons()]
    want += [tuple((p + n).tolist()) for p in mesh.polygons()]
    assert polys == want and not out.new.any() and not out.junction.any()
    assert np.array_equal(out.mesh.vertices, np.concatenate([mesh.vertices, far.vertices]))


def _grid(nx: int, ny: int, x0: float) -> PolyMesh:
    """A flat quad grid of unit spacing starting at x = x0."""
    v = np.array([[x0 + i, j, 0.0] for i in range(nx) for j in range(ny)])
    quads = [[i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1]
             for i in range(nx - 1) for j in range(ny - 1)]  # fmt: skip
    return PolyMesh.from_polygons(v, quads)


def test_the_junction_rule_on_two_grids_side_by_side() -> None:
    a, b = _grid(4, 3, 0.0), _grid(4, 3, 3.5)  # x 0..3 and 3.5..6.5, median edge 1
    v = np.concatenate([a.vertices, b.vertices])
    part = np.repeat([0, 1], 12)
    edges = np.concatenate([a.edges(), b.edges() + 12])
    x = v[:, 0]
    # radius 2 x median edge: A's x in {2, 3} and B's x in {3.5, 4.5}; then one ring more
    j0 = stitch_junction(v, part, edges, 2.0, rings=0)
    assert np.array_equal(j0, (x >= 2) & (x <= 4.5))
    j1 = stitch_junction(v, part, edges, 2.0, rings=1)
    assert np.array_equal(j1, (x >= 1) & (x <= 5.5))
    moved = a.vertices[:, 0] >= 2  # the transition faces join x = 1 and x = 2
    cross = transition_faces(a, moved)
    assert cross.sum() == 2 and np.array_equal(
        cross, np.array([False, False, True, True, False, False])
    )


def test_selections_and_their_errors(tmp_path: Path) -> None:
    v = np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]])
    assert select_vertices("box:-0.5,-0.5,-0.5,1.5,1.5,1.5", v).tolist() == [True, True, False]
    assert select_vertices("sphere:2,2,2,0.1", v).tolist() == [False, False, True]
    (tmp_path / "ids.txt").write_text("0\n# a comment\n2\n")
    assert select_vertices(f"ids:{tmp_path / 'ids.txt'}", v).tolist() == [True, False, True]
    assert parse_rotation("Y,30") == (1, 30.0)
    (tmp_path / "bad.txt").write_text("7\n")
    bad = ["box:0,0,0", "box:1,1,1,0,0,0", "sphere:0,0,0,-1", "cube:1", "sphere:a,0,0,1",
           f"ids:{tmp_path / 'bad.txt'}", f"ids:{tmp_path / 'none.txt'}", "sphere:9,9,9,0.1",
           "box:-9,-9,-9,9,9,9"]  # fmt: skip
    for spec in bad:
        with pytest.raises(SelectionError):
            select_vertices(spec, v)
    for rot in ("w,30", "x", "x,abc"):
        with pytest.raises(SelectionError):
            parse_rotation(rot)


def _saved(models: TopologyModels, root: Path) -> list[str]:
    save_model(models.flow, root / "tflow")
    models.stats.save(root / "tflow")
    save_model(models.vae, root / "tvae")
    (root / "params.yaml").write_text(__import__("yaml").safe_dump(PARAMS))
    return ["--tflow", str(root / "tflow"), "--tvae", str(root / "tvae"),
            "--params", str(root / "params.yaml")]  # fmt: skip


def test_commands_zero_rotation_is_the_input_and_bad_inputs_write_nothing(
    models: TopologyModels, tmp_path: Path
) -> None:
    common = _saved(models, tmp_path)
    src = tmp_path / "fish.obj"
    save_obj(src, load_obj(FISH))
    run = CliRunner().invoke
    tp = ["transform-part", "--mesh", str(src), "--select", "box:-9,-9,0,9,9,9", *common]
    r = run(app, [*tp, "--rotate", "z,0", "--out", str(tmp_path / "same.obj")])
    assert r.exit_code == 0, r.output
    a, b = load_obj(src), load_obj(tmp_path / "same.obj")
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.face_index, b.face_index)
    assert np.array_equal(a.face_size, b.face_size)
    (tmp_path / "junk.obj").write_text("v 1 2\nf 1 2 9\n")
    cases = [
        [*tp[:4], "box:1,2", *common, "--rotate", "z,30"],
        [*tp, "--rotate", "q,30"],
        [*tp, "--rotate", "z,30", "--translate", "0,0,1"],
        ["transform-part", "--mesh", str(tmp_path / "junk.obj"), *tp[3:], "--rotate", "z,3"],
        ["stitch", str(src), str(tmp_path / "missing.obj"), *common],
        ["stitch", str(src), str(tmp_path / "junk.obj"), *common],
        ["stitch", str(src), str(src), "--align", "diag", *common],
    ]
    for k, args in enumerate(cases):
        out = tmp_path / f"bad{k}.obj"
        r = run(app, [*args, "--out", str(out)])
        assert r.exit_code == 1, (args, r.output)
        assert len(r.output.strip().splitlines()) == 1, r.output
        assert not out.exists()
    r = run(app, ["stitch", str(src), str(src), *common, "--out", str(tmp_path / "two.obj")])
    assert r.exit_code == 0, r.output
    assert "g kept" in (tmp_path / "two.obj").read_text()


def test_commands_weld_a_triangle_formats_split_vertices(
    models: TopologyModels, tmp_path: Path
) -> None:
    import trimesh

    from lato2.edit.stage import stitch_files, transform_file

    mesh = normalize(load_obj(FISH))
    tris, _ = mesh.triangulate()
    glb = tmp_path / "fish.glb"  # one vertex per triangle corner: every edge a free edge
    soup = trimesh.Trimesh(
        mesh.vertices[tris].reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3), process=False
    )
    soup.export(glb)
    common = dict(
        tflow_dir=tmp_path / "tflow", tvae_dir=tmp_path / "tvae", params=parse_params(PARAMS)
    )
    _saved(models, tmp_path)
    rep = transform_file(glb, "box:-9,-9,0,9,9,9", tmp_path / "t.obj", rotate="z,0", **common)
    assert rep["merged_vertices"] == 3 * len(tris) - mesh.num_vertices
    assert rep["input_boundary_edges"] == 0  # the fish is closed once welded
    far = tmp_path / "far.obj"
    save_obj(far, mesh.with_vertices(mesh.vertices + [3.0, 0.0, 0.0]))
    rep = stitch_files([glb, far], tmp_path / "s.obj", align="none", **common)
    assert rep["merged_vertices"] == 3 * len(tris) - mesh.num_vertices
    assert rep["new_faces"] == 0 and rep["junction_vertices"] == 0  # apart: nothing to join


@pytest.mark.parametrize("k", [1, 2, 4])
def test_the_partition_covers_every_cell_once_and_the_frames_invert(k: int) -> None:
    from lato2.data.cells import point_cells
    from lato2.generate.parts import PartFrame, crop_condition, partition_cells

    pts = normalize(load_obj(FISH)).vertices
    cells = point_cells(pts, 8, 1)
    label = partition_cells(cells, k)
    assert label.shape == (len(cells),) and set(label.tolist()) == set(range(k))
    assert np.array_equal(label, partition_cells(cells, k))  # deterministic
    covered = np.zeros(len(pts), int)
    for j in range(k):
        part = cells[label == j]
        frame = PartFrame.of_cells(part, 8)
        y = frame.to_part(pts)
        assert np.allclose(frame.from_part(y), pts)
        inside = crop_condition(pts, part, 8)
        assert (np.abs(y[inside]) <= 0.5 + 1e-9).all()  # the part fills the cube
        covered += inside
    assert (covered == 1).all()  # every point in exactly one part (cells are disjoint)
    with pytest.raises(ValueError):
        partition_cells(cells, len(cells) + 1)


def test_generate_rejects_a_bad_part_connect_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "g.obj"
    args = ["generate", "--condition", str(FISH), "--num-vertices", "50", "--out", str(out),
            "--models", str(tmp_path), "--parts", "2", "--part-connect", "glue"]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 1 and len(r.output.strip().splitlines()) == 1, r.output
    assert not out.exists()


def test_new_faces_are_marked_by_face_group_and_colour(tmp_path: Path) -> None:
    from lato2.edit.io import save_marked
    from lato2.mesh.io import load_mesh

    mesh = _grid(3, 3, 0.0)  # four quads; the last two "new"
    new = np.array([False, False, True, True])
    save_marked(tmp_path / "m.obj", mesh, new)
    text = (tmp_path / "m.obj").read_text()
    assert text.index("g kept") < text.index("g new") and text.count("\ng ") == 2
    back = load_obj(tmp_path / "m.obj")
    assert np.array_equal(back.face_index, mesh.face_index)
    save_marked(tmp_path / "m.ply", mesh, new)
    assert load_mesh(tmp_path / "m.ply").num_faces == 8  # fan triangles
    with pytest.raises(ValueError):
        save_marked(tmp_path / "m.obj", mesh, np.array([True, False, False, False]))


def test_an_edited_mesh_is_written_edge_manifold_with_its_marks_and_report(
    tmp_path: Path,
) -> None:
    """A new face on an edge that two kept faces already share is dropped by the repair, and
    the marks of the faces it keeps still say which are new."""
    from lato2.edit.io import save_marked
    from lato2.mesh.points import report_path

    grid = _grid(3, 3, 0.0)  # four kept quads in a 3 x 3 vertex grid
    apex = grid.num_vertices
    v = np.vstack([grid.vertices, [[0.5, 0.5, 1.0]]])
    a, b = (int(x) for x in grid.polygons()[0][:2])  # a side of the first quad
    flaps = [np.array([a, b, apex]), np.array([b, a, apex])]  # two new faces on that side
    mesh = PolyMesh.from_polygons(v, [*grid.polygons(), *flaps])
    new = np.array([False, False, False, False, True, True])
    rep = save_marked(tmp_path / "m.obj", mesh, new)
    back = load_obj(tmp_path / "m.obj")
    assert quality_report(back)["non_manifold_edges"] == 0
    assert rep["repaired"]["removed_faces"] >= 1 and rep["non_manifold_edges"] == 0
    assert rep["new_faces"] == back.num_faces - 4 >= 0  # the four kept quads stay kept
    text = (tmp_path / "m.obj").read_text()
    assert text.count("\ng ") == 2 and text.index("g kept") < text.index("g new")
    assert json.loads(report_path(tmp_path / "m.obj").read_text()) == rep


def test_regenerate_fans_a_hole_that_no_diagonal_can_close(models: TopologyModels) -> None:
    from test_close import _saddle_hole

    from lato2.edit.merge import regenerate

    v, faces, region = _saddle_hole()  # every fill of the hole needs an existing edge
    params = parse_params(PARAMS)
    out = regenerate(v, faces, region, models, params)
    assert out.mesh.num_vertices == len(v) + 1  # one centre vertex, after the inputs'
    assert np.array_equal(out.mesh.vertices[: len(v)], v)
    assert np.allclose(out.mesh.vertices[-1], v[:4].mean(0))
    assert len(out.junction) == out.mesh.num_vertices and out.junction[-1]
    assert len(out.new) == len(out.filled) == out.mesh.num_faces
    polys = [tuple(p.tolist()) for p in out.mesh.polygons()]
    assert polys[: len(faces)] == [tuple(f.tolist()) for f in faces]  # kept verbatim
    fans = [p for p, f in zip(polys, out.filled, strict=True) if f and len(v) in p]
    assert len(fans) == 4
    no_fans = params.edit.close.model_copy(update={"centre_fill": False})
    off = params.model_copy(update={"edit": params.edit.model_copy(update={"close": no_fans})})
    assert regenerate(v, faces, region, models, off).mesh.num_vertices == len(v)


def _with_edit(**update: object):
    params = parse_params(PARAMS)
    return params.model_copy(update={"edit": params.edit.model_copy(update=update)})


def test_stitching_holds_an_input_together_where_the_junction_would_cut_it(
    models: TopologyModels,
) -> None:
    from test_stitch_rules import _strip

    from lato2.edit.stitch import seam_score

    a = _strip(12)  # x 0..12, y 0..1; b: a patch just above a's middle
    b = _strip(2, y0=1.6).with_vertices(_strip(2, y0=1.6).vertices + [5.0, 0.0, 0.0])
    n = a.num_vertices
    runs = {
        hold: stitch(
            [a, b],
            models,
            _with_edit(hold_together=hold, rings=0, in_place_keep=False),
            align="none",
        )
        for hold in ("off", "always", "retry")
    }
    for hold, want in (("off", 2), ("always", 1)):  # a's own faces: cut in two unless held
        out = runs[hold]
        assert out.junction[:n].any() and not out.junction[:n].all()
        own = [p for p, new in zip(out.mesh.polygons(), out.new, strict=True) if not new]
        own_a = PolyMesh.from_polygons(out.mesh.vertices, [p for p in own if p.max() < n])
        assert own_a.num_components() == want
        have = {tuple(p.tolist()) for p in out.mesh.polygons()}
        away = [p for p in a.polygons() if not out.junction[p].any()]
        assert away and all(tuple(p.tolist()) in have for p in away)  # kept verbatim
    off, held = seam_score(runs["off"]), seam_score(runs["always"])
    pick = "off" if off[0] <= 1 or held >= off else "always"
    got = [p.tolist() for p in runs["retry"].mesh.polygons()]
    assert got == [p.tolist() for p in runs[pick].mesh.polygons()]


def test_stitching_drops_and_counts_repeated_faces(models: TopologyModels) -> None:
    from test_stitch_rules import _strip

    a = _strip(4)
    doubled = PolyMesh.from_polygons(a.vertices, [*a.polygons(), *(p[::-1] for p in a.polygons())])
    far = a.with_vertices(a.vertices + [20.0, 0.0, 0.0])  # apart: nothing regenerated
    out = stitch([doubled, far], models, parse_params(PARAMS), align="none")
    assert out.repeated == 4 and out.mesh.num_faces == 8 and not out.new.any()
    kept = stitch([doubled, far], models, _with_edit(drop_repeated_faces=False), align="none")
    assert kept.repeated == 0 and kept.mesh.num_faces == 12


def _cut(mesh: PolyMesh, axis: int) -> tuple[PolyMesh, PolyMesh, float]:
    """The faces wholly below / at or above the median height (the straddling ones dropped,
    a gap of one face), each half's vertices compacted, and the cut height."""
    h = mesh.vertices[:, axis]
    med = float(np.median(h))
    halves = []
    for below in (True, False):
        side = (h < med) if below else (h >= med)
        keep = np.minimum.reduceat(side[mesh.face_index].astype(int), mesh.face_offsets[:-1]) > 0
        polys = [p for p, k in zip(mesh.polygons(), keep, strict=True) if k]
        used = np.unique(np.concatenate(polys))
        remap = np.full(mesh.num_vertices, -1)
        remap[used] = np.arange(used.size)
        halves.append(PolyMesh.from_polygons(mesh.vertices[used], [remap[p] for p in polys]))
    return halves[0], halves[1], med


def _corner_keys(mesh: PolyMesh, faces: np.ndarray | None = None) -> list[tuple]:
    polys = mesh.polygons()
    pick = range(len(polys)) if faces is None else np.flatnonzero(faces)
    return [tuple(sorted(map(tuple, mesh.vertices[polys[k]].tolist()))) for k in pick]


@pytest.mark.parametrize("shape", ["sphere", "torus"])
def test_an_in_place_rejoin_keeps_the_far_faces_exactly(
    shape: str, models: TopologyModels, tmp_path: Path
) -> None:
    """A mesh cut at its median height, the halves stitched back with the default
    (``auto``, which finds them in place) and with ``none``: every face further than 10%
    of the diagonal from the cut comes back exactly (by corner positions, the indices
    change), wound as before; no edge of more than two faces, in memory or as written; no
    more edge-connected components than the whole mesh had."""
    from lato2.edit.io import save_marked
    from lato2.edit.stitch import resolve_align
    from lato2.synth.primitives import torus, uv_sphere

    whole = normalize(uv_sphere(16, 8) if shape == "sphere" else torus(16, 8))
    whole = whole.with_vertices(np.round(whole.vertices, 9) + 0.0)  # the equator at 0, not 1e-17
    axis = 2 if shape == "sphere" else 1  # the torus: across its ring (its tube is thin in z)
    a, b, med = _cut(whole, axis)
    params = parse_params(PARAMS)
    assert resolve_align([a, b], "auto", params) == "none"
    diag = float(np.linalg.norm(np.ptp(whole.vertices, axis=0)))
    far = []
    for h in (a, b):
        d = np.abs(h.vertices[h.face_index, axis] - med)
        d = np.minimum.reduceat(d, h.face_offsets[:-1])
        far += _corner_keys(h, d > 0.1 * diag)
    assert far
    for align in ("auto", "none"):
        out = stitch([a, b], models, params, align=align)
        have = set(_corner_keys(out.mesh))
        assert all(k in have for k in far)
        _, counts = np.unique(np.sort(out.mesh.half_edges(), axis=1), axis=0, return_counts=True)
        assert (counts <= 2).all()
        assert edge_components(out.mesh) <= edge_components(whole)
        rep = save_marked(tmp_path / "s.obj", out.mesh, out.new)
        assert not any(rep["repaired"].values())  # the writer changes nothing
        back = load_obj(tmp_path / "s.obj")
        assert set(_corner_keys(back)) >= set(far)  # the file's coordinates: exact too
        assert quality_report(back.welded())["non_manifold_edges"] == 0
        # kept faces verbatim, in their order and winding, before the new ones
        n = a.num_vertices
        want = [*a.polygons(), *(p + n for p in b.polygons())]
        got = [p for p, new in zip(out.mesh.polygons(), out.new, strict=True) if not new]
        assert [p.tolist() for p in got] == [p.tolist() for p in want]


def test_auto_lays_inputs_apart_side_by_side(models: TopologyModels) -> None:
    from lato2.edit.stitch import resolve_align

    mesh = normalize(load_obj(FISH))
    far = mesh.with_vertices(mesh.vertices + [3.0, 0.0, 0.0])
    params = parse_params(PARAMS)
    assert resolve_align([mesh, far], "auto", params) == "bbox"
    assert resolve_align([mesh, far], "none", params) == "none"
    with pytest.raises(ValueError):
        resolve_align([mesh, far], "sideways", params)
