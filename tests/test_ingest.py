"""The ingest stage: rejections with reasons, determinism across workers and shards, CLI."""

from __future__ import annotations

import csv
import faulthandler
import json
import multiprocessing as mp
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import lato2.mesh.ingest as ingest_mod
from lato2.config.ingest import IngestConfig
from lato2.mesh.ingest import (
    METRIC_KEYS,
    IngestError,
    discover,
    ingest_folder,
    make_ids,
    merge_shards,
    shard_manifest_name,
)
from lato2.mesh.obj import load_obj
from tests.badmeshes import cut_cube_obj, write_bad_corpus, write_big_obj, write_good_corpus

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
LENIENT = IngestConfig(max_reject_fraction=1.0, workers=2)
needs_fork = pytest.mark.skipif(
    "fork" not in mp.get_all_start_methods(), reason="monkeypatching workers needs fork"
)


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "manifest.csv", newline="") as f:
        return {r["source"]: r for r in csv.DictReader(f)}


def _tree(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def _status_ok(status: str, expected: str) -> bool:
    return status == expected or status.startswith(expected + ":")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    src = tmp_path_factory.mktemp("mixed")
    expected = write_bad_corpus(src)
    expected.update(dict.fromkeys(write_good_corpus(src), "ok"))
    (src / "cube_0.mtl").write_text("newmtl x\n")  # a companion: not an input
    return src, expected


def test_bad_inputs_are_recorded_not_fatal(mixed, tmp_path: Path) -> None:
    src, expected = mixed
    summary = ingest_folder(src, tmp_path, LENIENT)
    rows = _rows(tmp_path)
    assert sorted(rows) == sorted(expected)  # one row per input, the .mtl is not one
    for source, want in expected.items():
        assert _status_ok(rows[source]["status"], want), (source, rows[source]["status"])
    assert list(rows) == sorted(rows)
    n_ok = sum(v == "ok" for v in expected.values())
    assert summary["num_ok"] == n_ok and summary["num_inputs"] == len(expected)
    assert summary["rejected"]["load_error"] == sum(v == "load_error" for v in expected.values())
    meshes = sorted(p.stem for p in (tmp_path / "meshes").iterdir())
    assert meshes == sorted(r["id"] for r in rows.values() if r["status"] == "ok")
    assert json.loads((tmp_path / "report.json").read_text()) == summary
    # the DVC metrics: headline counts only, so that `dvc metrics show` fits a terminal
    metrics = json.loads((tmp_path / "summary.json").read_text())
    assert list(metrics) == sorted(METRIC_KEYS) and len(metrics) <= 12
    assert metrics == {k: summary[k] for k in METRIC_KEYS}
    assert metrics["num_rejected"] == len(expected) - n_ok
    assert metrics["total_quads"] == sum(int(rows[s]["num_quad"] or 0) for s in rows) > 0


def test_truncated_obj_is_a_load_error_row_naming_the_line(tmp_path: Path) -> None:
    """A file cut off inside its last line (``f 2 6``) once entered the set as ok with a
    face missing; now it is a rejection row that says where, and the rest still ingest."""
    src = tmp_path / "src"
    names = write_good_corpus(src, count=4)
    (src / "cut.obj").write_text(cut_cube_obj())
    summary = ingest_folder(src, tmp_path / "out", LENIENT)
    rows = _rows(tmp_path / "out")
    assert rows["cut.obj"]["status"] == (
        "load_error: line 14: face has 2 vertex indices, a face needs at least 3 (truncated file?)"
    )
    assert rows["cut.obj"]["num_faces"] == ""  # no count claims a mesh that was not read
    assert [rows[n]["status"] for n in names] == ["ok"] * len(names)
    meshes = {p.name for p in (tmp_path / "out" / "meshes").iterdir()}
    assert meshes == {f"{rows[n]['id']}.obj" for n in names}
    assert summary["rejected"] == {"load_error": 1} and summary["num_ok"] == len(names)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["rejected"] == {"load_error": 1}


def test_oversize_file_rejected(tmp_path: Path) -> None:
    src = tmp_path / "src"
    write_good_corpus(src, count=3)
    write_big_obj(src / "big.obj", 200_000)
    ingest_folder(src, tmp_path / "out", IngestConfig(max_file_mb=0.1, max_reject_fraction=1.0))
    rows = _rows(tmp_path / "out")
    assert rows["big.obj"]["status"] == "file_too_large"
    assert rows["big.obj"]["file_bytes"] == str((src / "big.obj").stat().st_size)
    assert all(r["status"] == "ok" for s, r in rows.items() if s != "big.obj")


def test_vertex_range_filters(tmp_path: Path) -> None:
    src = tmp_path / "src"
    write_good_corpus(src, count=3)  # 8 vertices each
    cfg = IngestConfig(min_vertices=9, max_reject_fraction=1.0)
    ingest_folder(src, tmp_path / "a", cfg)
    assert {r["status"] for r in _rows(tmp_path / "a").values()} == {"too_few_vertices"}
    ingest_folder(src, tmp_path / "b", IngestConfig(max_vertices=7, max_reject_fraction=1.0))
    assert {r["status"] for r in _rows(tmp_path / "b").values()} == {"too_many_vertices"}


def test_too_many_rejections_fail_after_writing_manifest(tmp_path: Path) -> None:
    src = tmp_path / "src"
    write_bad_corpus(src)
    write_good_corpus(src, count=2)
    with pytest.raises(IngestError, match="max_reject_fraction"):
        ingest_folder(src, tmp_path / "out", IngestConfig(max_reject_fraction=0.5))
    assert len(_rows(tmp_path / "out")) == len(discover(src, IngestConfig().extensions))


def test_output_independent_of_worker_count(mixed, tmp_path: Path) -> None:
    src, _ = mixed
    ingest_folder(src, tmp_path / "w1", LENIENT.model_copy(update={"workers": 1}))
    ingest_folder(src, tmp_path / "w2", LENIENT.model_copy(update={"workers": 2}))
    assert _tree(tmp_path / "w1") == _tree(tmp_path / "w2")


def test_sharded_then_merged_equals_unsharded(mixed, tmp_path: Path) -> None:
    src, _ = mixed
    ingest_folder(src, tmp_path / "one", LENIENT)
    for i in range(3):
        ingest_folder(src, tmp_path / "sh", LENIENT, shard_index=i, shard_count=3)
    assert not (tmp_path / "sh" / "manifest.csv").exists()
    merge_shards(tmp_path / "sh", LENIENT)
    sharded = {k: v for k, v in _tree(tmp_path / "sh").items() if ".shard-" not in k}
    assert sharded == _tree(tmp_path / "one")


def test_merge_reports_missing_shard(mixed, tmp_path: Path) -> None:
    src, _ = mixed
    ingest_folder(src, tmp_path, LENIENT, shard_index=0, shard_count=2)
    assert (tmp_path / shard_manifest_name(0, 2)).exists()
    with pytest.raises(IngestError, match=r"missing shard manifests \[1\]"):
        merge_shards(tmp_path, LENIENT)


def test_rerun_drops_stale_meshes(tmp_path: Path) -> None:
    src = tmp_path / "src"
    names = write_good_corpus(src, count=3)
    ingest_folder(src, tmp_path / "out", LENIENT)
    (src / names[0]).unlink()
    ingest_folder(src, tmp_path / "out", LENIENT)
    ids = {p.stem for p in (tmp_path / "out" / "meshes").iterdir()}
    assert ids == {r["id"] for r in _rows(tmp_path / "out").values()} and len(ids) == 2


def test_ids_are_unique_stable_file_names() -> None:
    sources = ["a.obj", "a.ply", "A.off", "sub/dir/b c.glb", "sub__dir/b_c.glb", ".hidden.obj"]
    ids = make_ids(sources)
    assert len(set(i.lower() for i in ids)) == len(ids)
    assert all("/" not in i and not i.startswith(".") for i in ids)
    assert ids[:3] == ["a__obj", "a__ply", "A__off"]
    assert ids == make_ids(sources) and make_ids(["x/y.obj"]) == ["x__y"]


@needs_fork
def test_worker_crash_becomes_a_rejection(tmp_path: Path, monkeypatch) -> None:
    src = tmp_path / "src"
    names = write_good_corpus(src, count=3)
    real = ingest_mod.load_mesh

    def crashing(path):
        if Path(path).name == Path(names[1]).name:
            os.kill(os.getpid(), signal.SIGSEGV)
        return real(path)

    monkeypatch.setattr(ingest_mod, "load_mesh", crashing)
    dumping = faulthandler.is_enabled()
    faulthandler.disable()  # pytest's handler would print the child's traceback
    try:
        ingest_folder(src, tmp_path / "out", LENIENT)
    finally:
        if dumping:
            faulthandler.enable()
    rows = _rows(tmp_path / "out")
    assert rows[names[1]]["status"] == "worker_crash: SIGSEGV"
    assert [rows[n]["status"] for n in (names[0], names[2])] == ["ok", "ok"]


@needs_fork
def test_hung_worker_times_out(tmp_path: Path, monkeypatch) -> None:
    src = tmp_path / "src"
    names = write_good_corpus(src, count=2)
    monkeypatch.setattr(ingest_mod, "load_mesh", lambda p: time.sleep(60))
    cfg = LENIENT.model_copy(update={"mesh_timeout_s": 0.5})
    ingest_folder(src, tmp_path / "out", cfg)
    assert {_rows(tmp_path / "out")[n]["status"] for n in names} == {"timeout: over 0.5 s"}


def test_committed_raw_meshes_all_ingest(tmp_path: Path) -> None:
    summary = ingest_folder(RAW, tmp_path, IngestConfig(workers=2))
    rows = _rows(tmp_path)
    assert summary["num_ok"] == len(rows) == len(discover(RAW, IngestConfig().extensions)) >= 20
    assert not any(s.endswith(".mtl") for s in rows)
    assert summary["totals"]["num_quad"] > summary["totals"]["num_tri"] / 4  # quads survive
    assert summary["total_quads"] == summary["totals"]["num_quad"]
    for r in rows.values():
        m = load_obj(tmp_path / "meshes" / f"{r['id']}.obj")
        assert m.num_vertices == int(r["num_vertices"]) and m.num_faces == int(r["num_faces"])
        ext = m.vertices.max(0) - m.vertices.min(0)
        assert np.abs(m.vertices).max() <= 0.5 and ext.max() == pytest.approx(1.0, abs=1e-6)


def test_cli_ingest_and_merge(mixed, tmp_path: Path) -> None:
    from pipeline.cli import app

    src, _ = mixed
    params = tmp_path / "params.yaml"
    params.write_text("ingest:\n  max_reject_fraction: 1.0\n  workers: 1\n")
    runner = CliRunner()
    out = tmp_path / "out"
    for i in range(2):
        args = ["ingest", "--src", str(src), "--out", str(out), "--params", str(params)]
        res = runner.invoke(app, [*args, "--shard-index", str(i), "--shard-count", "2"])
        assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["ingest-merge", "--out", str(out), "--params", str(params)])
    assert res.exit_code == 0 and "rejected" in res.output
    params.write_text("ingest:\n  max_reject_fraction: 0.1\n")
    res = runner.invoke(
        app, ["ingest", "--src", str(src), "--out", str(out), "--params", str(params)]
    )
    assert res.exit_code == 1 and "max_reject_fraction" in res.output
    params.write_text("ingest:\n  workers: 0\n")
    res = runner.invoke(
        app, ["ingest", "--src", str(src), "--out", str(out), "--params", str(params)]
    )
    assert res.exit_code == 2
