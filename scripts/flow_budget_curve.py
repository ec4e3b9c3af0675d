"""Train a flow at several step budgets on the built store and plot its val scores against them.

Does either flow improve with training, and does it pass its no-model references? Each
budget is a separate run (its own cosine schedule), one process, trained by the stage
function that `dvc repro` runs, so each run's ``scores.json`` holds the same scores and
references as the stage's. Reads `build/` as `dvc repro cache-latents` leaves it. Writes
``OUT/<flow>_<steps>/`` per run, ``OUT/curve.json`` and ``OUT/curve.png``:

- T-Flow: val edge and face F1 (synthetic and real apart) against steps, beside the
  kNN-4 graph and ball pivoting, and the one-step score from the true latent at t = 0.05;
- V-Flow: val decoded-vertex CD-L1 (synthetic and real apart) against steps, beside
  farthest-point thinning of the condition, the constant and the Gaussian latent, and the
  flow with another mesh's condition;
- each run's training loss (dvclive).

Usage (`--flow` tflow or vflow; a run already in OUT is scored from its files, not retrained):

    .venv/bin/python scripts/flow_budget_curve.py --flow tflow --steps 150 500 1500 \\
        --out /tmp/curve
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lato2.config import parse_params
from lato2.utils.atomic import write_bytes, write_json
from lato2.utils.figures import new_figure, png_bytes
from lato2.utils.scores_file import SCORES_FILE

# (label, dotted path in scores.json) of the lines each flow's panel draws
LINES: dict[str, list[tuple[str, str]]] = {
    "tflow": [
        ("flow synth edge F1", "synth_edge_f1"),
        ("flow synth face F1", "synth_face_f1"),
        ("flow real edge F1", "real_edge_f1"),
        ("kNN-4 synth edge F1", "references.knn4.synth_edge_f1"),
        ("kNN-4 synth face F1", "references.knn4.synth_face_f1"),
        ("BPA synth edge F1", "references.bpa.synth_edge_f1"),
        ("t=0.05 synth edge F1", "references.zt05.synth_edge_f1"),
    ],
    "vflow": [
        ("flow synth", "references.flow.synth_cd_l1"),
        ("flow real", "references.flow.real_cd_l1"),
        ("other condition synth", "references.other_condition.synth_cd_l1"),
        ("FPS synth", "references.fps.synth_cd_l1"),
        ("FPS real", "references.fps.real_cd_l1"),
        ("constant synth", "references.constant.synth_cd_l1"),
        ("Gaussian synth", "references.gaussian.synth_cd_l1"),
    ],
}
SMOOTH = 10
YLABEL = {"tflow": "val F1 (GT vertices)", "vflow": "val decoded-vertex CD-L1"}


def _get(scores: dict[str, Any], path: str) -> float | None:
    for part in path.split("."):
        if not isinstance(scores, dict) or part not in scores:
            return None
        scores = scores[part]
    return float(scores)  # type: ignore[arg-type]


def _train(flow: str, steps: int, out: Path, build: Path, overrides: list[str]) -> None:
    raw = yaml.safe_load(Path("params.yaml").read_text())
    raw[flow]["train"]["max_steps"] = steps
    raw[flow]["train"]["procs"] = 1
    for kv in overrides:
        key, value = kv.split("=", 1)
        *path, last = key.split(".")
        d = raw
        for p in path:
            d = d[p]
        d[last] = yaml.safe_load(value)
    params = parse_params(raw)
    if flow == "tflow":
        from lato2.tflow.stage import train_tflow

        train_tflow(build / "latents", build / "samples", build / "tvae", out, params)
    else:
        from lato2.vflow.stage import train_vflow

        train_vflow(build / "latents", build / "samples", build / "vvae", out, params)


def _loss(run: Path) -> tuple[list[int], list[float]]:
    path = run / "live" / "plots" / "metrics" / "train" / "loss.tsv"
    rows = list(csv.DictReader(path.open(), delimiter="\t"))
    return [int(r["step"]) for r in rows], [float(r["loss"]) for r in rows]


def _plot(flow: str, curve: dict[int, dict[str, Any]], runs: dict[int, Path]) -> bytes:
    fig = new_figure(11, 4)
    ax, lx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    steps = sorted(curve)
    for label, path in LINES[flow]:
        ys = [_get(curve[s], path) for s in steps]
        if all(y is None for y in ys):
            continue
        ref = not label.startswith("flow")
        ax.plot(steps, ys, "--" if ref else "-o", label=label, lw=1 if ref else 2)
    ax.set_xscale("log")
    ax.set_xlabel("training steps (one process, the params.yaml batch size)")
    ax.set_ylabel(YLABEL[flow])
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    for s in steps:
        x, y = _loss(runs[s])
        k = min(SMOOTH, len(y))  # a moving mean: one logged batch's loss swings by 2x
        lx.plot(x[k - 1 :], np.convolve(y, np.ones(k) / k, "valid"), lw=1, label=f"{s} steps")
    lx.set_xlabel("step")
    lx.set_ylabel(f"train loss (mean of {SMOOTH} logged batches)")
    lx.legend(fontsize=7)
    lx.grid(alpha=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return png_bytes(fig, 110, legend=f"{flow}: val scores against the training budget")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flow", choices=sorted(LINES), required=True)
    ap.add_argument("--steps", type=int, nargs="+", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--build", type=Path, default=Path("build"))
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE params override")
    a = ap.parse_args()
    runs = {s: a.out / f"{a.flow}_{s}" for s in a.steps}
    curve: dict[int, dict[str, Any]] = {}
    for steps, run in runs.items():
        if not (run / SCORES_FILE).is_file():
            _train(a.flow, steps, run, a.build, a.set)
        curve[steps] = json.loads((run / SCORES_FILE).read_text())
        print(steps, {label: _get(curve[steps], p) for label, p in LINES[a.flow]}, flush=True)
    write_json(a.out / "curve.json", {str(s): curve[s] for s in sorted(curve)})
    write_bytes(a.out / "curve.png", _plot(a.flow, curve, runs))


if __name__ == "__main__":
    main()
