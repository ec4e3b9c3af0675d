"""torchrun DDP (gloo, 2 CPU processes) reaches the weights of one process on the same batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
from safetensors.torch import load_file

from lato2.config.train import TrainConfig
from lato2.train import fit
from lato2.train.toy import ToyDataset, ToyMLP, toy_loss

CFG = {
    "max_steps": 6,
    "batch_size": 8,
    "lr": 1e-2,
    "ema": 0.5,
    "checkpoint_every": 4,
    "log_every": 2,
    "seed": 1,
    "device": "cpu",
    "progress": False,
}
ITEMS = 24


def _torchrun(out, nproc: int) -> dict:
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node",
        str(nproc),
        "-m",
        "lato2.train.toy",
        "--out",
        str(out),
        "--items",
        str(ITEMS),
        "--config",
        json.dumps(CFG),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_gloo_ranks_equal_one_process(tmp_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)  # the toy CLI builds its model the same way
        init = ToyMLP()
        start = {k: v.clone() for k, v in init.state_dict().items()}
        single = fit(init, ToyDataset(ITEMS), toy_loss, TrainConfig(**CFG), tmp_path / "one")
    finally:
        torch.set_num_threads(threads)
    ddp = _torchrun(tmp_path / "two", 2)

    a, b = (
        load_file(tmp_path / "one/model.safetensors"),
        load_file(tmp_path / "two/model.safetensors"),
    )
    assert a.keys() == b.keys() == start.keys()
    for k in a:
        assert torch.allclose(a[k], b[k], rtol=0, atol=1e-6), k
        assert (a[k] - start[k]).abs().max() > 1e-3, k  # it did train
    # logged losses are means over the global batch, so they agree too
    assert ddp["train/loss"] == pytest.approx(single.train_metrics["train/loss"], rel=1e-6)
    state = json.loads((tmp_path / "two/checkpoints/last/state.json").read_text())
    assert state["world_size"] == 2 and len(state["rng"]) == 2
