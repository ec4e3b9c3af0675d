"""Per-channel mean and std of a latent, and the normalisation that uses them.

Flows train on latents normalised per channel (TRELLIS does the same): the rectified-flow
noise is N(0, I), so a latent whose channels have very different scales would be drowned in
noise on some channels and barely perturbed on others. The moments are accumulated one mesh
at a time (Chan et al.'s pairwise merge, in float64), so the writer never holds the whole
split in memory, and the result depends only on the meshes and their order.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from lato2.utils.atomic import write_json

STD_FLOOR = 1e-6  # a constant channel (e.g. an unused latent dim) must not divide by zero

ArrayLike = TypeVar("ArrayLike", np.ndarray, torch.Tensor)


class Moments:
    """Running count, per-channel mean and sum of squared deviations of ``[n, ch]`` rows."""

    def __init__(self, channels: int) -> None:
        self.count = 0
        self.mean = np.zeros(channels, np.float64)
        self.m2 = np.zeros(channels, np.float64)

    def add(self, rows: np.ndarray) -> None:
        n = len(rows)
        if n == 0:
            return
        x = np.asarray(rows, np.float64)
        mean_b = x.mean(axis=0)
        m2_b = np.square(x - mean_b).sum(axis=0)
        total = self.count + n
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2_b + np.square(delta) * (self.count * n / total)
        self.count = total

    def std(self) -> np.ndarray:
        """Population std, floored at ``STD_FLOOR``; 1 when no row was seen (identity)."""
        if self.count == 0:
            return np.ones_like(self.mean)
        return np.maximum(np.sqrt(self.m2 / self.count), STD_FLOOR)


def normalize(x: ArrayLike, mean: np.ndarray, std: np.ndarray) -> ArrayLike:
    """``(x - mean) / std`` over the last axis, in ``x``'s type, dtype and device."""
    m, s = _like(mean, x), _like(std, x)
    return (x - m) / s


def denormalize(x: ArrayLike, mean: np.ndarray, std: np.ndarray) -> ArrayLike:
    """The inverse of ``normalize``: a sampled latent back in the VAE's scale."""
    m, s = _like(mean, x), _like(std, x)
    return x * s + m


def _like(v: np.ndarray, x: ArrayLike) -> ArrayLike:
    if x.shape[-1:] != tuple(np.shape(v)):
        raise ValueError(f"latent has {tuple(x.shape)[-1:]} channels, the stats {np.shape(v)}")
    if isinstance(x, torch.Tensor):
        return torch.as_tensor(np.asarray(v), dtype=x.dtype, device=x.device)
    return np.asarray(v, dtype=x.dtype)


STATS_FILE = "latent_stats.json"


@dataclass(frozen=True)
class LatentStats:
    """Per-channel mean and std of the latents a flow was trained on (saved beside it, so a
    flow samples in the scale it learnt, whatever cache it came from)."""

    mean: np.ndarray
    std: np.ndarray

    def save(self, directory: str | Path) -> None:
        write_json(
            Path(directory) / STATS_FILE, {"mean": self.mean.tolist(), "std": self.std.tolist()}
        )

    @classmethod
    def load(cls, directory: str | Path) -> LatentStats:
        path = Path(directory) / STATS_FILE
        if not path.is_file():
            raise FileNotFoundError(
                f"{path} not found: is {directory} a trained flow (train-tflow, train-vflow)?"
            )
        doc = json.loads(path.read_text())
        return cls(np.asarray(doc["mean"], np.float32), np.asarray(doc["std"], np.float32))
