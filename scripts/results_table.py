"""Write docs/results.md: the headline scores of a default `dvc repro`, read from build/.

    python scripts/results_table.py [--build build] [--out docs/results.md]

One compact table per stage from ``BUILD/<stage>/scores.json`` (the model's main scores and,
where the file has a ``references`` dict, each no-model or classical reference beside it),
the generation scores with the Screened Poisson anchor and the ground truth
(``BUILD/generate/scores.json``), and the paper's tables (``BUILD/evaluate/tables.json``).
A key a file lacks prints as "n/a"; a stage that was not built is named as such. The header
states the machine this runs on (normally the one that ran `dvc repro`) and when the build
files were written (their mtimes), so the page says where its numbers come from. The output
depends only on the build files and the machine, never on the time it is run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from lato2.utils.atomic import write_text

COMMAND = "python scripts/results_table.py"
NA = "n/a"

LABELS = {
    "vertex_f1": "vertex F1",
    "vertex_precision": "vertex P",
    "vertex_recall": "vertex R",
    "vertex_iou": "vertex IoU",
    "edge_f1": "edge F1",
    "edge_precision": "edge P",
    "edge_recall": "edge R",
    "face_f1": "face F1",
    "real_edge_f1": "real edge F1",
    "real_face_f1": "real face F1",
    "synth_edge_f1": "synth edge F1",
    "large_edge_f1": "large edge F1",
    "cd_l1": "CD-L1",
    "cd_l2": "CD-L2",
    "hd": "HD",
    "nc": "|NC|",
    "surface_dist": "surface dist",
    "count_rel_err_median": "count err (median)",
    "vertex_count_rel_err": "count err (median)",
    "boundary_edge_share": "boundary edges",
    "quad_share": "quad share",
    "num_polygons": "polygons",
    "seconds": "s / mesh",
    "num_meshes": "meshes",
    "increasing_share": "V grows with N",
}


@dataclass(frozen=True)
class Stage:
    """How one ``BUILD/<folder>/scores.json`` becomes a table."""

    folder: str
    title: str
    caption: str
    columns: tuple[str, ...]
    # row label -> key prefix: each row reads "<prefix><column>" from the top level
    rows: tuple[tuple[str, str], ...] = (("model", ""),)
    references: dict[str, str] = field(default_factory=dict)  # key -> label, in this order


STAGES = (
    Stage(
        "vvae",
        "V-VAE (`train-vvae`)",
        "Reconstruction of the val meshes: fine-cell vertex scores, positions' CD-L1 / HD.",
        ("vertex_f1", "vertex_precision", "vertex_recall", "cd_l1", "hd", "num_meshes"),
        (("V-VAE", ""),),
    ),
    Stage(
        "tvae",
        "T-VAE (`train-tvae`)",
        "Reconstruction of the val meshes from their true vertices (paper Table 2, row 1).",
        ("edge_f1", "face_f1", "cd_l1", "nc", "hd", "num_meshes"),
        (("T-VAE", ""),),
    ),
    Stage(
        "tflow",
        "T-Flow (`train-tflow`)",
        "Sampled connectivity of the val meshes from their true vertices, beside the references "
        "the stage scores on the same meshes.",
        ("edge_f1", "face_f1", "real_edge_f1", "synth_edge_f1", "large_edge_f1", "cd_l1", "nc"),
        (("T-Flow", ""),),
        {
            "zt05": "reference: one step from the true latent noised to t = 0.05",
            "knn4": "reference: 4-nearest-neighbour graph (no model)",
            "bpa": "reference: ball pivoting (no model)",
        },
    ),
    Stage(
        "vflow",
        "V-Flow (`train-vflow`)",
        "Generated vertices of the val meshes against the true ones, beside the references the "
        "stage scores on the same meshes.",
        ("vertex_f1", "cd_l1", "surface_dist", "hd", "count_rel_err_median", "num_meshes"),
        (("V-Flow", ""),),
        {
            "flow": "V-Flow (the references' scorer)",
            "posterior": "ceiling: the mesh's cached posterior mean, decoded",
            "other_condition": "reference: the flow given another mesh's condition",
            "constant": "reference: the train-mean latent, decoded",
            "gaussian": "reference: a draw of the train latent statistics, decoded",
            "regressor": "reference: a per-cell ridge map from the condition, decoded",
            "fps": "reference: condition points thinned to N (no model)",
            "random": "reference: N random condition points (no model)",
        },
    ),
    Stage(
        "generate",
        "Generation (`generate` stage, `lato2 eval-generate`)",
        "Each mesh of `generate.split` generated from its own stored points, beside the "
        "Screened Poisson anchor and the ground truth.",
        (
            "cd_l1",
            "nc",
            "hd",
            "boundary_edge_share",
            "quad_share",
            "num_polygons",
            "vertex_count_rel_err",
            "seconds",
        ),
        (("ours", ""), ("Screened Poisson + decimation", "poisson_"), ("ground truth", "gt_")),
    ),
)

# key -> (title, row labels); a table of scalars is one row, labelled by its "" entry
TABLES = {
    "table1_vvae": ("Table 1: V-VAE reconstruction", {"": "V-VAE"}),
    "table2_generation": (
        "Table 2: generation",
        {"ours": "ours", "poisson": "Screened Poisson + decimation"},
    ),
    "table5_pairs": (
        "Table 5: vertex source + connectivity",
        {
            "gt_tvae": "true vertices + T-VAE",
            "gt_tflow": "true vertices + T-Flow",
            "vvae_tflow": "V-VAE vertices + T-Flow",
            "vflow_tflow": "V-Flow + T-Flow (generation)",
        },
    ),
    "vertex_count": (
        "Vertex-count control: median \\|V - N\\| / N at N = s x the true count",
        {"": "V-Flow + V-VAE vertices"},
    ),
}


def fmt(value: Any) -> str:
    """A table cell: ints as they are, floats to 4 significant digits, anything missing n/a."""
    if value is None:
        return NA
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.1f}" if abs(value) >= 100 else f"{value:.4g}"
    return cell(str(value))


def cell(text: str) -> str:
    return text.replace("|", "\\|")


def label(key: str) -> str:
    if key in LABELS:
        return cell(LABELS[key])
    if key.startswith("rel_err_median_x"):
        return f"s = {key.removeprefix('rel_err_median_x')}"
    return cell(key)


def table(columns: Sequence[str], rows: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """A markdown table: one row per (label, values), one column per key."""
    lines = [
        "| | " + " | ".join(label(c) for c in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for name, values in rows:
        lines.append(f"| {cell(name)} | " + " | ".join(fmt(values.get(c)) for c in columns) + " |")
    return lines


def read_json(path: Path, used: list[Path]) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    used.append(path)
    data = json.loads(path.read_text())
    return data if isinstance(data, dict) else {}


def stage_section(stage: Stage, metrics: dict[str, Any] | None, path: str) -> list[str]:
    out = [f"## {stage.title}", ""]
    if metrics is None:
        return [*out, f"Not built: `{path}` is missing.", ""]
    rows = [
        (name, {c: metrics.get(prefix + c) for c in stage.columns}) for name, prefix in stage.rows
    ]
    refs = metrics.get("references")
    if isinstance(refs, dict):
        names = [k for k in stage.references if k in refs]
        names += sorted(k for k in refs if k not in stage.references)
        for k in names:
            if isinstance(refs[k], dict):
                rows.append((stage.references.get(k, f"reference: {k}"), refs[k]))
    count = metrics.get("num_meshes")
    meshes = "" if "num_meshes" in stage.columns or count is None else f" {fmt(count)} meshes."
    return [*out, f"{stage.caption}{meshes} From `{path}`.", "", *table(stage.columns, rows), ""]


def other_stage_section(folder: str, metrics: dict[str, Any], path: str) -> list[str]:
    """A stage this script has no layout for: its first numeric top-level keys."""
    keys = sorted(k for k, v in metrics.items() if isinstance(v, int | float))[:8]
    refs = metrics.get("references")
    rows = [(folder, metrics)]
    if isinstance(refs, dict):
        rows += [(f"reference: {k}", v) for k, v in sorted(refs.items()) if isinstance(v, dict)]
    return [f"## {folder}", "", f"From `{path}`.", "", *table(keys, rows), ""]


def paper_tables(tables: dict[str, Any] | None, path: str) -> list[str]:
    out = ["## The paper's tables (`evaluate` stage)", ""]
    if tables is None:
        return [*out, f"Not built: `{path}` is missing.", ""]
    split, count = fmt(tables.get("split")), fmt(tables.get("num_meshes"))
    out += [
        f"On the `{split}` split, {count} meshes (`generate.*` selects them). From `{path}`.",
        "",
    ]
    names = [k for k in TABLES if k in tables]
    names += sorted(k for k, v in tables.items() if k not in TABLES and isinstance(v, dict))
    for name in names:
        title, row_labels = TABLES.get(name, (name, {}))
        entry = tables[name]
        if not isinstance(entry, dict):
            continue
        if entry and all(isinstance(v, dict) for v in entry.values()):
            rows = [(row_labels.get(k, k), v) for k, v in entry.items()]
        else:
            rows = [(row_labels.get("", name), entry)]  # one row of scalars
        columns: list[str] = []
        for _, values in rows:
            columns += [k for k in values if k not in columns]
        out += [f"### {title}", "", *table(columns, rows), ""]
    return out


def machine() -> str:
    """The OS, processor (where Python knows it) and core count of this machine."""
    cpu = platform.processor()
    parts = [f"{platform.system()} {platform.release()} {platform.machine()}"]
    if cpu:
        parts.append(cpu)
    parts.append(f"{os.cpu_count()} CPU cores")
    parts.append(f"Python {platform.python_version()}")
    return ", ".join(parts)


def written(paths: Sequence[Path]) -> str:
    """The span of the files' modification times, in UTC."""
    if not paths:
        return "no build files found"
    times = sorted(p.stat().st_mtime for p in paths)

    def utc(t: float) -> str:
        return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%d %H:%M UTC")

    first, last = utc(times[0]), utc(times[-1])
    return first if first == last else f"{first} to {last}"


def render(build: Path, out: Path = Path("docs/results.md")) -> str:
    """The page for ``build``, its links relative to ``out``."""
    docs = Path(os.path.relpath("docs", out.parent if out.parent.parts else ".")).as_posix()
    used: list[Path] = []
    body: list[str] = []
    known = {s.folder for s in STAGES}
    for stage in STAGES:
        path = build / stage.folder / "scores.json"
        body += stage_section(stage, read_json(path, used), path.as_posix())
    for path in sorted(build.glob("*/scores.json")):
        if path.parent.name not in known:
            body += other_stage_section(
                path.parent.name, read_json(path, used) or {}, path.as_posix()
            )
    path = build / "evaluate" / "tables.json"
    body += paper_tables(read_json(path, used), path.as_posix())
    header = [
        "# Results of the default pipeline",
        "",
        f"Generated by `{COMMAND}` from `{build.as_posix()}/`; do not edit by hand. To "
        f"regenerate: `dvc repro && {COMMAND}`.",
        "",
        f"- **Machine** (where this page was written): {machine()}.",
        f"- **Build files written** (their mtimes): {written(used)}.",
        "- Scores are means over the meshes named in each caption (val split unless it says "
        "otherwise); the keys are those of `lato2 eval-*` "
        f"([docs/cli.md]({docs}/cli.md)). History and dev-set figures: "
        f"[docs/experiments.md]({docs}/experiments.md).",
        "",
    ]
    return "\n".join(header + body).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, default=Path("build"), help="default: build")
    ap.add_argument(
        "--out", type=Path, default=Path("docs/results.md"), help="default: %(default)s"
    )
    args = ap.parse_args(argv)
    write_text(args.out, render(args.build, args.out))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
