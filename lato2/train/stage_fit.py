"""`fit` as every training stage runs it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset

from lato2.config.train import TrainConfig
from lato2.train.trainer import EvalFn, LossFn, TrainResult, fit


def fit_stage(
    model: nn.Module,
    dataset: Dataset,
    loss_fn: LossFn,
    cfg: TrainConfig,
    out: str | Path,
    collate_fn: Callable[[list[Any]], Any] | None = None,
    eval_fn: EvalFn | None = None,
) -> TrainResult | None:
    """`fit` with the stage rules: a mismatched checkpoint (``dvc exp run -S ...``) or a
    finished one (DVC reran the stage because code or data changed) starts over instead of
    failing or passing old weights off as new; ``eval_fn`` runs only with
    ``cfg.eval_every``. Returns None on DDP ranks other than 0: rank 0 alone calibrates,
    evaluates and writes the stage's files, and since the other ranks then exit, it takes
    their cores: its torch thread count is multiplied by the world size (the stage's
    `torch_threads` block restores it on exit)."""
    result = fit(
        model,
        dataset,
        loss_fn,
        cfg,
        out,
        collate_fn=collate_fn,
        eval_fn=eval_fn if cfg.eval_every else None,
        restart_on_mismatch=True,
        restart_finished=True,
    )
    if dist.is_initialized():
        if dist.get_rank() != 0:
            return None
        torch.set_num_threads(torch.get_num_threads() * dist.get_world_size())
    return result
