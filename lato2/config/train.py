"""Optimisation knobs shared by every trained model.

`TrainConfig` is not a top-level params.yaml section: each model section embeds one (for
example ``vvae.train``), so the V-VAE, T-VAE and both flows tune the same knobs the same way.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section

# Fields that only change how a run is executed or observed, never its weights; they may differ
# between a run and its resume.
RUNTIME_FIELDS = frozenset(
    {"checkpoint_every", "log_every", "eval_every", "num_workers", "device", "progress"}
)


class TrainConfig(Section):
    """AdamW + schedule + EMA + checkpointing for `lato2.train.fit`."""

    lr: float = Field(1e-4, gt=0, description="peak learning rate (paper: 1e-4)")
    weight_decay: float = Field(0.0, ge=0)
    betas: tuple[float, float] = (0.9, 0.999)
    batch_size: int = Field(8, ge=1, description="global batch, split evenly over DDP ranks")
    grad_clip: float = Field(1.0, ge=0, description="max global grad L2 norm; 0 = no clipping")
    ema: float = Field(0.0, ge=0, lt=1, description="EMA decay of the weights; 0 = off")
    schedule: Literal["cosine", "constant"] = "cosine"
    warmup_steps: int = Field(0, ge=0, description="linear warmup from 0 to lr")
    min_lr_ratio: float = Field(0.0, ge=0, le=1, description="cosine floor as a fraction of lr")
    max_steps: int = Field(1000, ge=1)
    checkpoint_every: int = Field(500, ge=1)
    log_every: int = Field(10, ge=1)
    eval_every: int = Field(0, ge=0, description="validation hook period; 0 = only at the end")
    num_workers: int = Field(0, ge=0, description="DataLoader worker processes per rank")
    seed: int = Field(0, ge=0, description="data order and RNG streams")
    amp: Literal["bf16", "none"] = Field("bf16", description="bf16 autocast, CUDA only")
    device: Literal["auto", "cpu", "cuda"] = "auto"
    procs: int = Field(
        1, ge=0, description="DDP processes through torchrun; 0 = one per CPU core or GPU"
    )
    ddp_find_unused: bool = Field(False, description="DDP find_unused_parameters")
    progress: bool = Field(True, description="tqdm progress bar on rank 0")

    @model_validator(mode="after")
    def _check(self) -> TrainConfig:
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError("betas must lie in [0, 1)")
        if self.warmup_steps > self.max_steps:
            raise ValueError("warmup_steps must be <= max_steps")
        return self

    def trajectory(self) -> dict[str, object]:
        """The fields that determine the weights; a resume must match them exactly."""
        skip = set(RUNTIME_FIELDS)
        if self.schedule == "constant":
            skip.add("max_steps")  # extending a constant-lr run changes nothing before it
        return self.model_dump(mode="json", exclude=skip)
