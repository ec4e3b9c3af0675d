"""A trained flow as inference uses it: the flow, the train-split latent statistics it
samples in, and the VAE that decodes its latents. The vertex half (V-Flow + V-VAE) and the
topology half (T-Flow + T-VAE) of generation each load one."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

from torch import nn

from lato2.data.latent_stats import LatentStats
from lato2.nn.io import load_checked

F = TypeVar("F", bound=nn.Module)
V = TypeVar("V", bound=nn.Module)


@dataclass(frozen=True)
class TrainedFlow(Generic[F, V]):
    flow: F
    stats: LatentStats
    vae: V


def load_flow(flow_cls: type[F], flow_dir: str | Path) -> tuple[F, LatentStats]:
    """A flow stage's folder: the ``flow_cls`` model and the train-split latent stats it
    samples in, which the stage wrote beside it."""
    return load_checked(flow_dir, flow_cls), LatentStats.load(flow_dir)


def load_trained(
    flow_cls: type[F], flow_dir: str | Path, vae_cls: type[V], vae_dir: str | Path
) -> TrainedFlow[F, V]:
    """`load_flow`, and the VAE in ``vae_dir``, checked to be a ``vae_cls``."""
    return TrainedFlow(*load_flow(flow_cls, flow_dir), load_checked(vae_dir, vae_cls))
