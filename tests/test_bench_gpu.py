"""bench/bench_gpu.py: its --tiny CPU run writes every entry the GPU run reports (timings are
only checked to be positive), a spent budget skips items with a note, and the dense conv's
region is the bounding box or a crop of it."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("vvae", "tvae", "vflow", "tflow")


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_gpu", ROOT / "bench" / "bench_gpu.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _positive(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_tiny_cpu_run_reports_every_model_the_conv_and_the_vdf(
    bench: ModuleType, tmp_path: Path
) -> None:
    out = tmp_path / "x.json"
    threads = torch.get_num_threads()
    r = bench.main(["--tiny", "--device", "cpu", "--out", str(out)])
    assert torch.get_num_threads() == threads  # restored after the one-thread tiny run
    data = json.loads(out.read_text())
    assert data == r
    assert data["device_type"] == "cpu" and data["device_name"] and data["tiny"]
    assert data["torch_version"] == torch.__version__ and "cuda_version" in data
    assert data["matmul"]["ok"] and _positive(data["matmul"]["tflops"])
    for name in MODELS:
        e = data[name]
        assert e["ok"], e.get("error")
        assert _positive(e["tokens_per_s"]) and _positive(e["step_s"])
        assert e["params"] > 0 and e["tokens_per_step"] > 0 and e["flops_per_step"] > 0
        assert _positive(e["mfu_vs_matmul"]) and e["loss_finite"]
        assert e["peak_memory_mib"] is None  # CUDA only
        att = e["attention"]  # the recorded SDPA calls, not probed on CPU
        assert att["sdpa_backend"] == "cpu" and att["ok"] and att["calls"]
        assert all(c["sdpa_backend"] == "cpu" and len(c["q"]) == 4 for c in att["calls"])
        tc = data["token_counts"][name]
        assert tc["tokens_per_step"] == e["tokens_per_step"]
        assert isinstance(tc["why"], str) and len(tc["why"]) > 40
    conv = data["sparse_conv"]
    assert conv["ok"], conv.get("error")
    assert conv["sparse_full"]["voxels"] > 0 and conv["sparse_full"]["pairs"] > 0
    for part in (conv["sparse_full"], conv["sparse_region"]):
        assert _positive(part["im2col"]["seconds"]) and _positive(part["gather_scatter"]["seconds"])
    dense = conv["dense"]
    assert dense["region"] in ("bbox", "crop") and dense["why"] and _positive(dense["seconds"])
    assert dense["max_rel_err_vs_sparse"] < 0.05  # bf16: the two convs agree
    assert _positive(conv["speedup_vs_dense"])
    vdf = data["vdf"]
    assert vdf["ok"] and vdf["num_points"] > 0 and _positive(vdf["seconds"])
    assert _positive(vdf["points_per_s"]) and vdf["mesh"].endswith(".obj")


def test_a_spent_budget_skips_items_with_a_note(bench: ModuleType, tmp_path: Path) -> None:
    out = tmp_path / "y.json"
    r = bench.main(["--tiny", "--device", "cpu", "--budget-s", "0", "--out", str(out)])
    assert json.loads(out.read_text()) == r
    for name in ("matmul", "vdf", *MODELS, "sparse_conv"):
        assert not r[name]["ok"] and "budget" in r[name]["skipped"]
    assert "token_counts" not in r


def test_dense_region_is_the_bbox_or_a_crop_holding_surface(bench: ModuleType) -> None:
    g = np.random.default_rng(0)
    cells = g.integers(10, 60, size=(500, 3))
    region, start, size, _ = bench.dense_region(cells, 10**6)
    assert region == "bbox" and (start == cells.min(0)).all()
    assert (size == cells.max(0) - cells.min(0) + 1).all()
    region, start, size, why = bench.dense_region(cells, 20**3)
    assert region == "crop" and "crop" in why and (size <= 20).all()
    assert (start >= cells.min(0)).all() and (start + size <= cells.max(0) + 1).all()
    inside = np.all((cells >= start) & (cells < start + size), 1)
    assert inside.any()


def test_slug_and_cpu_probe(bench: ModuleType) -> None:
    assert bench.slug("NVIDIA H100 80GB HBM3") == "nvidia_h100_80gb_hbm3"
    q = torch.randn(1, 2, 5, 8)
    rec = bench.SdpaRecorder()
    with rec:
        torch.nn.functional.scaled_dot_product_attention(q, q, q)
        torch.nn.functional.scaled_dot_product_attention(q, q, q)  # same signature: once
    assert rec.count == 2 and len(rec.calls) == 1
    info = bench.probe_sdpa(rec.calls[0], torch.device("cpu"))
    assert info["sdpa_backend"] == "cpu" and info["ok"] and info["q"] == [1, 2, 5, 8]
    # the CUDA branch, run on CPU's kernels: flash exists there, efficient attention does not
    probed = bench.probe_sdpa(rec.calls[0], torch.device("cpu"), probe_cpu=True)
    assert probed["flash"] == "ok" and probed["sdpa_backend"] == "flash" and probed["ok"]
    assert probed["efficient"] != "ok" and "Error" in probed["efficient"]
    assert probed["dtype_run"] == "torch.bfloat16"
    mask = torch.ones(1, 1, 5, 5, dtype=torch.bool)
    with rec:
        torch.nn.functional.scaled_dot_product_attention(q, q, q[..., :4], attn_mask=mask)
    assert rec.count == 3 and len(rec.calls) == 2  # a masked call is another kind
    assert torch.equal(rec.calls[1].kwargs["attn_mask"], mask)
    masked = bench.probe_sdpa(rec.calls[1], torch.device("cpu"), probe_cpu=True)
    assert masked["mask"] == {"shape": [1, 1, 5, 5], "dtype": "torch.bool"} and masked["v"][-1] == 4
