"""End-to-end `dvc repro` of the data stages in a temporary copy of the repo."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from tests.e2e_project import dvc, make_project, run, tree_bytes

pytestmark = pytest.mark.slow

DATA_STAGES = ("ingest", "synth", "sample")


@pytest.fixture(scope="module")
def project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    proj = make_project(tmp_path_factory.mktemp("proj"))
    out = dvc("repro", *DATA_STAGES, cwd=proj)
    for stage in DATA_STAGES:
        assert f"Running stage '{stage}'" in out
    return proj


def test_repro_builds_data_stages(project: Path) -> None:
    import csv

    rows = list(csv.DictReader((project / "build/ingest/manifest.csv").open()))
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    assert (project / "build/samples/index.json").exists()
    from lato2.data import open_store

    store = open_store(project / "build/samples")
    assert len(store) == 3 + 6
    item = store[0]
    assert item["points"].shape == (512, 3) and item["vdf"].shape == (512, 9)


def test_metrics_show_fits_a_terminal(project: Path) -> None:
    """The data stages' metrics are a few headline counts; the detail is in report.json."""
    out = dvc("metrics", "show", "--md", cwd=project)
    table = [ln for ln in out.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    rows = {
        r[0]: r[1:] for r in ([c.strip() for c in ln.strip("|").split("|")] for ln in table[2:])
    }
    data = {f"build/{s}/summary.json" for s in ("ingest", "synth", "samples")}
    assert data <= set(rows), rows
    assert header[0] == "Path" and len(header) - 1 <= 20, header  # 75 columns before
    for path in data:
        assert sum(c != "-" for c in rows[path]) <= 12, (path, rows[path])
    for stage in ("ingest", "synth", "samples"):
        assert json.loads((project / "build" / stage / "report.json").read_text())


def test_second_repro_does_nothing(project: Path) -> None:
    out = dvc("repro", *DATA_STAGES, cwd=project)
    assert "Running stage" not in out, out


def test_num_points_change_reruns_sample_only(project: Path) -> None:
    params = yaml.safe_load((project / "params.yaml").read_text())
    params["sample"]["num_points"] = 256
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = dvc("repro", *DATA_STAGES, cwd=project)
    assert "Running stage 'sample'" in out
    assert "Running stage 'ingest'" not in out and "Running stage 'synth'" not in out


def test_push_clone_pull_is_byte_identical(project: Path, tmp_path: Path) -> None:
    """A teammate clones the repo, pulls from the shared remote, and reruns nothing."""
    remote = tmp_path / "remote"
    dvc("remote", "add", "-d", "shared", str(remote), cwd=project)
    dvc("push", cwd=project)
    run(["git", "add", "-A"], project)
    run(["git", "commit", "-qm", "repro"], project)
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(project), str(clone)], tmp_path)
    # git carries only DVC's .gitignore files under build/; the artifacts come from the remote
    assert {p.name for p in (clone / "build").rglob("*") if p.is_file()} == {".gitignore"}
    dvc("pull", *DATA_STAGES, cwd=clone)
    assert tree_bytes(clone / "build") == tree_bytes(project / "build")
    status = dvc("status", *DATA_STAGES, cwd=clone)
    assert "up to date" in status, status
    out = dvc("repro", *DATA_STAGES, cwd=clone)
    assert "Running stage" not in out, out
    shutil.rmtree(clone)


def test_training_stages_run_and_resume_as_noop(project: Path) -> None:
    """The whole DAG wires up: every training stage runs (a few steps), generation and the
    tables run on one mesh, then everything skips."""
    params = yaml.safe_load((project / "params.yaml").read_text())
    for model in ("vvae", "tvae", "tflow", "vflow"):
        params[model]["train"].update(max_steps=2, checkpoint_every=1, warmup_steps=0)
        if model != "vflow":
            params[model]["plot_meshes"] = 1
    # one mesh of a split that is never empty here, a shallow Poisson anchor, 2 V-Flow steps
    params["generate"].update(split="train", max_meshes=1, gallery_meshes=1, poisson_depth=5)
    params["vflow"]["steps"] = 2
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = dvc("repro", cwd=project)
    assert "Running stage 'train-vvae'" in out and "Running stage 'train-tvae'" in out
    assert "Running stage 'cache-latents'" in out and "Running stage 'train-tflow'" in out
    assert "Running stage 'train-vflow'" in out and "Running stage 'generate'" in out
    assert "Running stage 'evaluate'" in out
    tables = json.loads((project / "build/evaluate/tables.json").read_text())
    assert tables["num_meshes"] == 1 and len(tables["table5_pairs"]) == 4
    for model in ("vvae", "tvae", "tflow", "vflow"):
        scores = json.loads((project / "build" / model / "scores.json").read_text())
        assert scores["num_meshes"] >= 1
        assert (project / "build" / model / "checkpoints").is_dir()  # persisted for resume
    # every stage's headline together: one table that a terminal shows (173 columns before)
    shown = json.loads(dvc("metrics", "show", "--json", cwd=project))
    files = next(iter(shown.values()))["data"]
    columns = {k for f in files.values() for k in _flat(f["data"])}
    assert len(files) == 9 and len(columns) <= 40, sorted(columns)
    assert "Running stage" not in dvc("repro", cwd=project)
    for model in ("vvae", "tvae", "tflow", "vflow"):  # the curves `dvc plots show` draws
        assert (project / "build" / model / "live/plots/metrics/train/loss.tsv").is_file()


def test_exp_run_with_a_changed_training_param_retrains(project: Path) -> None:
    """`dvc exp run -S ...` (the ablation workflow) must retrain, not trip over the finished
    checkpoint that the persisted `checkpoints/` holds from the last run."""
    if not (project / "build/vvae/metrics.json").is_file():
        test_training_stages_run_and_resume_as_noop(project)
    out = dvc("exp", "run", "-S", "vvae.train.max_steps=3", cwd=project)
    assert "Running stage 'train-vvae'" in out and "Running stage 'train-tvae'" not in out
    state = json.loads((project / "build/vvae/checkpoints/last/state.json").read_text())
    assert state["step"] == 3


def _flat(d: dict, prefix: str = "") -> list[str]:
    """The column names `dvc metrics show` makes of one metrics file (nested keys dotted)."""
    return [
        c
        for k, v in d.items()
        for c in (_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"])
    ]
