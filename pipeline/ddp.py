"""Training commands relaunch themselves under torchrun (logic in lato2.train.launch).

Kept apart from `pipeline.common` so that only the training commands load the trainer."""

from __future__ import annotations

import typer

from lato2.config.train import TrainConfig


def relaunch_ddp(train: TrainConfig, argv: list[str]) -> None:
    """With ``train.procs`` > 1 (0: every core), run this command again under torchrun and
    exit with its status; return when this process should train itself."""
    from lato2.train.launch import relaunch

    code = relaunch(train.procs, train.device, "pipeline.cli", argv)
    if code is not None:
        raise typer.Exit(code)
