"""Run a training command on every core (or GPU) through torchrun, the engine for DDP.

``procs`` (a `TrainConfig` field) is the number of DDP processes: 0 means one per CPU core
(one per GPU on CUDA). A command that finds ``procs > 1`` and is not yet under torchrun runs
itself again as ``python -m torch.distributed.run --standalone --nproc_per_node N -m MODULE
ARGS`` and exits with its status; under torchrun, `lato2.train.fit` joins the group (gloo
on CPU, nccl on CUDA). Each process keeps the stage's own thread count.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence

import torch

from lato2.train.distributed import resolve_device


def resolve_procs(procs: int, device: str = "auto") -> int:
    """``procs``, or for 0 the number of GPUs (CUDA) or usable CPU cores."""
    if procs < 0:
        raise ValueError(f"procs must be >= 0, got {procs}")
    if procs:
        return procs
    if resolve_device(device).type == "cuda":
        return torch.cuda.device_count()
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def under_torchrun() -> bool:
    return "LOCAL_RANK" in os.environ and "WORLD_SIZE" in os.environ


def torchrun_command(procs: int, module: str, argv: Sequence[str]) -> list[str]:
    return [
        sys.executable, "-m", "torch.distributed.run", "--standalone",
        "--nproc_per_node", str(procs), "-m", module, *argv,
    ]  # fmt: skip


def relaunch(procs: int, device: str, module: str, argv: Sequence[str]) -> int | None:
    """Run ``module argv`` under torchrun with ``procs`` processes and return its exit
    status, or None when this process should do the work itself (one process, or already a
    torchrun rank)."""
    n = resolve_procs(procs, device)
    if n <= 1 or under_torchrun():
        return None
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    return subprocess.call(torchrun_command(n, module, argv), env=env)
