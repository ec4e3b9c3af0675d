"""Learning-rate schedules as pure functions of the step, so resuming needs no scheduler state."""

from __future__ import annotations

import math

from lato2.config.train import TrainConfig


def lr_at(cfg: TrainConfig, step: int) -> float:
    """Learning rate for the optimizer update that turns ``step`` done steps into ``step + 1``.

    Linear warmup over ``warmup_steps`` (first update at lr/warmup, never 0), then constant or
    a cosine decay that reaches ``min_lr_ratio * lr`` at ``max_steps``.
    """
    if step < 0:
        raise ValueError(f"step must be >= 0, got {step}")
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.schedule == "constant":
        return cfg.lr
    span = max(1, cfg.max_steps - cfg.warmup_steps)
    progress = min(1.0, (step - cfg.warmup_steps) / span)
    floor = cfg.min_lr_ratio
    return cfg.lr * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * progress)))
