"""scripts/results_table.py: docs/results.md from a (here: tiny, made-up) build folder."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MTIME = 1_700_000_000  # 2023-11-14 22:13 UTC


def _script():
    spec = importlib.util.spec_from_file_location(
        "results_table", ROOT / "scripts" / "results_table.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _write(path: Path, obj: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))
    os.utime(path, (MTIME, MTIME))


def _fake_build(build: Path) -> None:
    # the V-VAE's file lacks "hd": its cell must read n/a
    _write(
        build / "vvae" / "scores.json",
        {"vertex_f1": 0.9123, "vertex_precision": 0.9, "vertex_recall": 0.925, "cd_l1": 0.00234,
         "num_meshes": 22},
    )  # fmt: skip
    _write(
        build / "tflow" / "scores.json",
        {
            "edge_f1": 0.7321, "face_f1": 0.2841, "real_edge_f1": 0.61, "synth_edge_f1": 0.75,
            "large_edge_f1": 0.7, "cd_l1": 0.0276, "nc": 0.896, "num_meshes": 22,
            "references": {
                "zt05": {"edge_f1": 0.9871, "face_f1": 0.9512},
                "knn4": {"edge_f1": 0.6481, "face_f1": 0.2101},
            },
        },
    )  # fmt: skip
    _write(
        build / "generate" / "scores.json",
        {"cd_l1": 0.0099, "nc": 0.881, "hd": 0.067, "boundary_edge_share": 0.009,
         "gt_boundary_edge_share": 0.0001, "quad_share": 0.18, "gt_quad_share": 0.47,
         "num_polygons": 817.25, "gt_num_polygons": 1201.5, "seconds": 2.4,
         "vertex_count_rel_err": 0.019, "num_meshes": 6, "poisson_cd_l1": 0.0059,
         "poisson_nc": 0.965, "poisson_hd": 0.027, "per_mesh": []},
    )  # fmt: skip
    # the shape of build/evaluate/tables.json (lato2.generate.stage.evaluate_tables)
    surface = {"cd_l2": 0.0003, "cd_l1": 0.0111, "hd": 0.05, "nc": 0.9}
    _write(
        build / "evaluate" / "tables.json",
        {
            "split": "test",
            "num_meshes": 6,
            "table1_vvae": {"cd_l1": 0.0031, "hd": 0.0212, "vertex_f1": 0.9012},
            "table2_generation": {"ours": {**surface, "cd_l1": 0.0099}, "poisson": surface},
            "table5_pairs": {
                "gt_tvae": {**surface, "cd_l1": 0.0061},
                "gt_tflow": surface,
                "vvae_tflow": surface,
                "vflow_tflow": surface,
            },
            "vertex_count": {
                "rel_err_median_x0.5": 0.0,
                "rel_err_median_x1": 0.0193,
                "rel_err_median_x2": 0.0,
                "increasing_share": 1.0,
            },
        },
    )


def test_results_page(tmp_path: Path) -> None:
    build, out = tmp_path / "build", tmp_path / "docs" / "results.md"
    _fake_build(build)
    assert _script().main(["--build", str(build), "--out", str(out)]) == 0
    text = out.read_text()
    lines = text.splitlines()

    assert "python scripts/results_table.py" in text
    assert "CPU cores" in text and "2023-11-14 22:13 UTC" in text

    vvae = next(line for line in lines if line.startswith("| V-VAE |"))
    assert vvae.split(" | ")[1:] == ["0.9123", "0.9", "0.925", "0.00234", "n/a", "22 |"]
    assert any(line.startswith("| T-Flow | 0.7321 | 0.2841 |") for line in lines)
    zt05 = next(line for line in lines if "t = 0.05" in line)
    assert "| 0.9871 | 0.9512 |" in zt05 and zt05.endswith("n/a |")
    assert any("4-nearest-neighbour" in line and "0.6481" in line for line in lines)
    assert "Not built" in text and "vflow/scores.json" in text  # no V-Flow in this build

    ours = next(line for line in lines if line.startswith("| ours | 0.0099 | 0.881 |"))
    assert "817.2" in ours or "817.3" in ours
    truth = next(line for line in lines if line.startswith("| ground truth |"))
    assert "0.0001" in truth and "1201.5" in truth and truth.startswith("| ground truth | n/a")
    assert any(
        line.startswith("| Screened Poisson + decimation | 0.0059 | 0.965 |") for line in lines
    )

    assert "On the `test` split, 6 meshes" in text
    assert "| | CD-L1 | HD | vertex F1 |" in text and "| V-VAE | 0.0031 | 0.0212 | 0.9012 |" in text
    assert any(line.startswith("| true vertices + T-VAE | 0.0003 | 0.0061 |") for line in lines)
    assert "| | s = 0.5 | s = 1 | s = 2 | V grows with N |" in text
    assert "| V-Flow + V-VAE vertices | 0 | 0.0193 | 0 | 1 |" in text
    assert "\\|NC\\|" in text  # a pipe in a label is escaped, not a column break


def test_nothing_built(tmp_path: Path) -> None:
    out = tmp_path / "results.md"
    assert _script().main(["--build", str(tmp_path / "none"), "--out", str(out)]) == 0
    text = out.read_text()
    assert "no build files found" in text and text.count("Not built") == 6
