"""A tiny registered MLP on a synthetic regression set: the trainer's tests and smoke run.

``python -m lato2.train.toy --out DIR`` trains it; under
``python -m torch.distributed.run --nproc_per_node 2 -m lato2.train.toy --out DIR`` it runs DDP.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

import torch
from torch import nn
from torch.utils.data import Dataset

from lato2.config.train import TrainConfig
from lato2.nn.io import register_model
from lato2.utils.seeding import rng_for


@register_model
class ToyMLP(nn.Module):
    def __init__(self, dim_in: int = 4, hidden: int = 16, dim_out: int = 2, dropout: float = 0.0):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(dim_in, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim_out)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ToyDataset(Dataset):
    """``y = sin(W x)`` for a fixed random ``W``; item ``i`` depends on (seed, i) only."""

    def __init__(self, n: int = 64, dim_in: int = 4, dim_out: int = 2, seed: int = 0) -> None:
        self.n, self.dim_in, self.seed = n, dim_in, seed
        self.w = torch.from_numpy(rng_for(seed, "toy-w").standard_normal((dim_out, dim_in)))

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, object]:
        if not 0 <= i < self.n:
            raise IndexError(i)
        x = torch.from_numpy(rng_for(self.seed, "toy-x", i).standard_normal(self.dim_in))
        return {"id": f"toy{i:04d}", "x": x.float(), "y": torch.sin(self.w @ x).float()}


def toy_loss(
    model: nn.Module, batch: dict[str, torch.Tensor]
) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean squared error over the batch (a mean, so DDP averaging is exact)."""
    err = model(batch["x"]) - batch["y"]
    mse = err.pow(2).mean()
    return mse, {"mae": err.detach().abs().mean().item()}


def main(argv: Sequence[str] | None = None) -> None:
    from lato2.train.distributed import init_distributed, shutdown
    from lato2.train.trainer import fit

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    ap.add_argument("--config", default="{}", help="TrainConfig fields as JSON")
    ap.add_argument("--items", type=int, default=64)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = TrainConfig.model_validate(
        {"device": "cpu", "progress": False, **json.loads(args.config)}
    )
    info = init_distributed(cfg.device)
    torch.manual_seed(0)  # same initial weights on every rank and in every run
    res = fit(ToyMLP(), ToyDataset(args.items), toy_loss, cfg, args.out)
    if info.is_main:
        print(json.dumps({"steps_per_s": res.steps_per_s, **res.train_metrics}, sort_keys=True))
    shutdown(info)


if __name__ == "__main__":
    main()
