"""Shared trainer: `fit` (AdamW, schedule, EMA, DDP, dvclive, checkpoints with exact resume)."""

from lato2.train.errors import NonFiniteLossError, ResumeMismatchError
from lato2.train.trainer import EvalFn, LossFn, TrainResult, fit

__all__ = [
    "EvalFn",
    "LossFn",
    "NonFiniteLossError",
    "ResumeMismatchError",
    "TrainResult",
    "fit",
]
