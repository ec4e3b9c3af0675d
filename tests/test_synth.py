"""Synth stage: primitives, subdivision, warps, recipes, the folder layout and the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from lato2.config import ParamsError, parse_params
from lato2.config.synth import SynthConfig
from lato2.mesh.manifest import MANIFEST_COLUMNS, read_manifest
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.synth import checks, deform, primitives
from lato2.synth.generate import make_mesh, synth_folder
from lato2.synth.subdivide import midpoint_split, quad_split, quad_split_count, triangulate
from lato2.synth.summary import METRIC_KEYS, parse_recipe
from pipeline.cli import app

CLOSED = {
    "cube1": (primitives.cube(1), "cube", {"n": 1}),
    "cube4": (primitives.cube(4), "cube", {"n": 4}),
    "cyl": (primitives.cylinder(7, 3), "cylinder", {"segments": 7, "rings": 3}),
    "cylfan": (
        primitives.cylinder(5, 1, "fan"),
        "cylinder",
        {"segments": 5, "rings": 1, "cap": "fan"},
    ),
    "tetra": (primitives.cone(3, 1), "cone", {"segments": 3, "rings": 1}),
    "conefan": (primitives.cone(9, 4, "fan"), "cone", {"segments": 9, "rings": 4, "cap": "fan"}),
    "sphere": (primitives.uv_sphere(10, 6), "uv_sphere", {"segments": 10, "rings": 6}),
    "bipyramid": (primitives.uv_sphere(3, 2), "uv_sphere", {"segments": 3, "rings": 2}),
    "torus": (primitives.torus(9, 5, 0.4), "torus", {"major": 9, "minor": 5}),
    "ico": (primitives.icosahedron(), "icosahedron", {}),
}


def _assert_clean_closed(mesh: PolyMesh) -> None:
    assert checks.problem(mesh) is None
    assert mesh.is_watertight()
    assert checks.is_consistently_oriented(mesh)
    assert checks.signed_volume(mesh) > 0  # outward winding
    assert mesh.num_components() == 1


@pytest.mark.parametrize("name", sorted(CLOSED))
def test_primitives_are_welded_closed_and_outward(name: str) -> None:
    mesh, kind, params = CLOSED[name]
    _assert_clean_closed(mesh)
    assert mesh.num_vertices == primitives.vertex_count(kind, **params)
    # Euler characteristic V - E + F: 2 for a sphere, 0 for a torus; a duplicated seam
    # vertex or a missing face would change it.
    chi = mesh.num_vertices - len(mesh.edges()) + mesh.num_faces
    assert chi == (0 if kind == "torus" else 2)


def test_primitive_face_types() -> None:
    assert primitives.cube(3).counts() == {"num_tri": 0, "num_quad": 54, "num_ngon": 0}
    assert primitives.cylinder(6, 2).counts() == {"num_tri": 0, "num_quad": 12, "num_ngon": 2}
    assert primitives.cylinder(6, 2, "fan").counts()["num_tri"] == 12
    assert primitives.uv_sphere(8, 5).counts() == {"num_tri": 16, "num_quad": 24, "num_ngon": 0}
    assert primitives.torus(6, 4).counts()["num_quad"] == 24
    # Geometry: the unit cube spans exactly [-0.5, 0.5]^3; the sphere's vertices lie on r=0.5.
    v = primitives.cube(2).vertices
    assert np.allclose(v.min(0), -0.5) and np.allclose(v.max(0), 0.5)
    assert np.allclose(np.linalg.norm(primitives.uv_sphere(7, 4).vertices, axis=1), 0.5)


@pytest.mark.parametrize("build", [primitives.cylinder, primitives.cone])
def test_open_caps_leave_one_boundary_loop(build) -> None:
    mesh = build(8, 2, cap="none")
    use = checks.edge_use(mesh)
    assert checks.problem(mesh) is None and not mesh.is_watertight()
    assert int((use == 1).sum()) == (16 if build is primitives.cylinder else 8)
    assert use.max() == 2 and checks.is_consistently_oriented(mesh)


@pytest.mark.parametrize(
    "call",
    [
        lambda: primitives.cube(0),
        lambda: primitives.cylinder(2),
        lambda: primitives.cone(5, 0),
        lambda: primitives.uv_sphere(4, 1),
        lambda: primitives.torus(8, 8, tube_ratio=1.2),
        lambda: primitives.cylinder(5, 1, cap="hex"),
    ],
)
def test_primitives_reject_bad_parameters(call) -> None:
    with pytest.raises(ValueError):
        call()


@pytest.mark.parametrize("name", ["cube1", "cylfan", "tetra", "sphere", "torus", "ico"])
@pytest.mark.parametrize("smooth", [False, True])
def test_quad_split(name: str, smooth: bool) -> None:
    mesh = CLOSED[name][0]
    out = quad_split(mesh, smooth=smooth)
    assert out.num_vertices == quad_split_count(mesh)
    assert np.all(out.face_size == 4) and out.num_faces == int(mesh.face_size.sum())
    _assert_clean_closed(out)
    if not smooth:  # linear split keeps the original corners where they were
        assert np.array_equal(out.vertices[: mesh.num_vertices], mesh.vertices)


def test_catmull_clark_on_cube_matches_hand_computation() -> None:
    out = quad_split(primitives.cube(1), smooth=True)
    # Corner (.5,.5,.5), valence 3: Q = mean face centre = 1/6, R = mean edge midpoint = 1/3,
    # new = (Q + 2R)/3 = 5/18 per axis. Edge point of the z-edge at x=y=.5: (.375, .375, 0).
    assert np.any(np.all(np.isclose(out.vertices, 5 / 18), axis=1))
    assert np.any(np.all(np.isclose(out.vertices, [0.375, 0.375, 0.0]), axis=1))
    assert checks.signed_volume(out) < 1.0  # smoothing shrinks the cube


def test_midpoint_split_and_triangulate() -> None:
    tri = triangulate(primitives.cube(2))
    assert np.all(tri.face_size == 3) and tri.num_faces == 48
    out = midpoint_split(tri)
    assert out.num_faces == 4 * tri.num_faces
    assert out.num_vertices == tri.num_vertices + len(tri.edges())
    _assert_clean_closed(out)
    assert np.isclose(checks.signed_volume(out), 1.0)  # linear: same solid
    with pytest.raises(ValueError, match="triangle mesh"):
        midpoint_split(primitives.cube(1))


def test_warps_are_exact_and_orientation_preserving() -> None:
    base = quad_split(primitives.cylinder(16, 6))
    v = base.vertices
    tw = deform.twist(v, 0.25)
    assert np.allclose(tw[:, 2], v[:, 2])
    assert np.allclose(np.linalg.norm(tw[:, :2], axis=1), np.linalg.norm(v[:, :2], axis=1))
    top = v[:, 2] == v[:, 2].max()
    tp = deform.taper(v, 0.3)
    assert np.allclose(tp[top, :2], 0.3 * v[top, :2])
    assert np.allclose(tp[v[:, 2] == v[:, 2].min()], v[v[:, 2] == v[:, 2].min()])
    angle = 0.9 * deform.max_bend_angle(v)
    bt = deform.bend(v, angle)
    rho = 1.0 / angle  # height 1, centred on z=0: each x-slice becomes an arc about (rho, 0)
    assert np.allclose(np.hypot(bt[:, 0] - rho, bt[:, 2]), rho - v[:, 0])
    rng = np.random.default_rng(0)
    for warped in (tw, tp, bt, deform.smooth_noise(v, rng, strength=0.95)):
        _assert_clean_closed(base.with_vertices(warped))
    with pytest.raises(ValueError):
        deform.bend(v, 10 * deform.max_bend_angle(v, margin=1.0))
    with pytest.raises(ValueError):
        deform.taper(v, 0.0)
    with pytest.raises(ValueError):
        deform.smooth_noise(v, rng, strength=1.0)


def test_make_mesh_is_a_pure_function_of_seed_and_index() -> None:
    a, ra = make_mesh(7, 3)
    b, rb = make_mesh(7, 3)
    c, _ = make_mesh(7, 4)
    d, _ = make_mesh(8, 3)
    assert ra == rb and ra.startswith("synth:")
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.face_index, b.face_index)
    for other in (c, d):
        assert other.num_vertices != a.num_vertices or not np.allclose(other.vertices, a.vertices)


def test_generated_batch_is_clean_normalised_and_diverse() -> None:
    cfg = SynthConfig()
    kinds, quad_led, all_tri, counts = set(), 0, 0, []
    for i in range(60):
        mesh, recipe = make_mesh(11, i, cfg)
        v = mesh.vertices
        assert mesh.num_vertices <= cfg.max_vertices
        assert v.min() >= -0.5 and v.max() <= 0.5
        assert np.isclose((v.max(0) - v.min(0)).max(), 1.0)
        assert np.isclose(v.max(0) + v.min(0), 0.0).all()  # bbox centred
        assert checks.fan_triangle_areas(mesh).min() > 0
        assert not checks.has_duplicate_vertices(mesh)
        e = mesh.edges()
        assert len(np.unique(e, axis=0)) == len(e) and np.all(e[:, 0] < e[:, 1])
        parts, _ = parse_recipe(recipe)
        if len(parts) == 1:
            assert checks.edge_use(mesh).max() <= 2 and mesh.num_components() == 1
        kinds.update(p[0] for p in parts)
        fs = mesh.face_size
        quad_led += int((fs == 4).sum() > 0.5 * len(fs))
        all_tri += int(np.all(fs == 3))
        counts.append(mesh.num_vertices)
    assert len(kinds) >= 5
    assert quad_led >= 20 and all_tri >= 5
    assert max(counts) > 30 * min(counts)


def test_vertex_cap_is_respected_for_tiny_budgets() -> None:
    cfg = SynthConfig(max_vertices=8)
    for i in range(20):
        mesh, recipe = make_mesh(0, i, cfg)
        assert 4 <= mesh.num_vertices <= 8 and "&" not in recipe


def test_synth_folder_is_byte_identical_for_any_worker_count(tmp_path: Path) -> None:
    outs = {}
    for workers in (1, 2):
        cfg = SynthConfig(count=6, workers=workers, preview_count=3)
        out = tmp_path / f"w{workers}"
        summary = synth_folder(out, cfg, seed=5)
        assert summary["num_meshes"] == 6
        outs[workers] = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert outs[1] == outs[2]
    names = sorted(str(p) for p in outs[1])
    assert names == sorted(
        ["manifest.csv", "preview.png", "report.json", "summary.json"]
        + [f"meshes/synth-{i:06d}.obj" for i in range(6)]
    )
    assert outs[1][Path("preview.png")].startswith(b"\x89PNG")
    # summary.json (DVC metrics) holds headline numbers only; report.json the rest
    metrics = json.loads(outs[1][Path("summary.json")])
    report = json.loads(outs[1][Path("report.json")])
    assert list(metrics) == sorted(METRIC_KEYS) and len(metrics) <= 12
    assert metrics == {k: report[k] for k in METRIC_KEYS}
    assert metrics["num_meshes"] == 6 and sum(report["parts_per_mesh"].values()) == 6
    assert metrics["mean_vertices"] == report["num_vertices"]["mean"] > 0


def test_manifest_matches_the_written_meshes(tmp_path: Path) -> None:
    synth_folder(tmp_path, SynthConfig(count=5, workers=1, preview_count=0), seed=2)
    rows = read_manifest(tmp_path / "manifest.csv")  # ingest's reader: same columns
    assert tuple(rows[0]) == MANIFEST_COLUMNS
    for i, row in enumerate(rows):
        mesh = load_obj(tmp_path / "meshes" / f"{row['id']}.obj")
        ref, recipe = make_mesh(2, i)
        assert row["id"] == f"synth-{i:06d}" and row["source"] == recipe
        assert row["status"] == "ok"
        assert int(row["num_vertices"]) == mesh.num_vertices == ref.num_vertices
        assert int(row["num_faces"]) == mesh.num_faces
        c = mesh.counts()
        assert [int(row[k]) for k in ("num_tri", "num_quad", "num_ngon")] == list(c.values())
        assert int(row["num_components"]) == mesh.num_components()
        assert row["watertight"] == str(mesh.is_watertight())
        assert np.allclose(mesh.vertices, ref.vertices, atol=1e-8)
        assert int(row["file_bytes"]) == (tmp_path / "meshes" / f"{row['id']}.obj").stat().st_size
    # A rerun with fewer meshes leaves no stale files behind.
    synth_folder(tmp_path, SynthConfig(count=2, workers=1, preview_count=0), seed=2)
    assert sorted(p.name for p in (tmp_path / "meshes").iterdir()) == [
        "synth-000000.obj",
        "synth-000001.obj",
    ]


def test_synth_config_rejects_bad_values() -> None:
    with pytest.raises(ParamsError, match="synth.compose_fraction"):
        parse_params({"synth": {"compose_fraction": 1.5}})
    with pytest.raises(ParamsError, match="synth.max_vertices"):
        parse_params({"synth": {"max_vertices": 3}})
    with pytest.raises(ValueError, match="not a synth recipe"):
        parse_recipe("ingest:foo.obj")


def test_synth_command(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"seed": 1, "synth": {"count": 3, "workers": 1}}))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["synth", "--out", str(out), "--params", str(params)])
    assert res.exit_code == 0, res.output
    assert len(read_manifest(out / "manifest.csv")) == 3
    params.write_text(yaml.safe_dump({"synth": {"count": -1}}))
    res = CliRunner().invoke(app, ["synth", "--out", str(out), "--params", str(params)])
    assert res.exit_code == 2


def test_make_mesh_fails_loudly_when_no_draw_is_clean(monkeypatch: pytest.MonkeyPatch) -> None:
    import lato2.synth.generate as gen

    monkeypatch.setattr(gen, "problem", lambda mesh: "degenerate (near zero-area) face")
    with pytest.raises(gen.SynthError, match="synth-000004.*zero-area"):
        gen.make_mesh(0, 4)


def test_sheared_quad_share_flags_quads_sheared_past_half_an_edge() -> None:
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    mesh = PolyMesh.from_polygons(square, [[0, 1, 2, 3]])
    assert checks.sheared_quad_share(mesh) == 0.0
    for shift, sheared in ((0.4, False), (0.6, True)):  # the top edge slides right
        v = square + np.array([[0, 0, 0], [0, 0, 0], [shift, 0, 0], [shift, 0, 0]])
        assert checks.sheared_quad_share(mesh.with_vertices(v)) == float(sheared)
    tri = PolyMesh.from_polygons(square[:3], [[0, 1, 2]])
    assert checks.sheared_quad_share(tri) == 0.0


def test_warps_leave_the_quads_of_generated_meshes_well_shaped() -> None:
    """The gate holds on every part: no warp shears more than MAX_NEW_SHEARED of the quads
    of a mesh whose primitive had none sheared; a twisted quad cylinder stays readable."""
    from lato2.synth import recipe

    cfg = SynthConfig(count=40, triangulate_fraction=0.0, deform_fraction=1.0)
    rng = np.random.default_rng(3)
    shares = [checks.sheared_quad_share(recipe.draw_part(rng, 400, cfg)[0]) for _ in range(40)]
    cyl = primitives.cylinder(32, 12)
    assert checks.sheared_quad_share(cyl) == 0.0
    bad = cyl.with_vertices(deform.twist(cyl.vertices, 0.6))
    assert checks.sheared_quad_share(bad) > 0.5  # what the gate exists for
    state = np.random.default_rng(0)
    out = recipe._gentle(state, cyl, cyl.vertices, lambda s: deform.twist(cyl.vertices, 0.6 * s))
    assert out is not None and checks.sheared_quad_share(cyl.with_vertices(out)) <= 0.02
    assert np.mean(shares) < 0.2
