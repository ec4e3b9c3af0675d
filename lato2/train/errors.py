"""Errors the trainer raises instead of silently continuing."""

from __future__ import annotations

from collections.abc import Sequence


class NonFiniteLossError(FloatingPointError):
    """Loss or gradient norm became NaN/inf; names the step (1-based update number) and batch."""

    def __init__(
        self,
        step: int,
        what: str,
        indices: Sequence[int],
        ids: Sequence[object] | None = None,
        rank: int = 0,
        local: bool = True,
    ) -> None:
        self.step, self.what, self.rank = step, what, rank
        self.indices, self.ids = list(indices), None if ids is None else list(ids)
        where = "this rank's batch" if local else "another rank's batch (this rank was finite)"
        ids_txt = f", sample ids {self.ids}" if self.ids is not None else ""
        super().__init__(
            f"non-finite {what} at step {step} (rank {rank}, {where}); "
            f"dataset indices {self.indices}{ids_txt}. Training stopped before the update; "
            "the last checkpoint is intact."
        )


class ResumeMismatchError(ValueError):
    """The output dir holds a checkpoint from a run with a different configuration."""
