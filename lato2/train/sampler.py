"""Seeded, resumable, rank-sharded batch order.

Global batch ``k`` of epoch ``e`` is ``perm_e[k*B:(k+1)*B]`` with ``perm_e`` drawn from
``rng_for(seed, "train-order", e)``; rank ``r`` of ``W`` takes the ``r``-th contiguous slice of
``B/W`` indices. The order is a pure function of (seed, step), so a resumed run sees exactly the
batches an uninterrupted one would, and the union over ranks is the single-process batch.
Incomplete final batches are dropped so every rank always has the same batch size.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from torch.utils.data import Sampler

from lato2.utils.seeding import rng_for


class StepBatchSampler(Sampler[list[int]]):
    """Yields this rank's index list for steps ``start_step .. end_step - 1``."""

    def __init__(
        self,
        num_items: int,
        global_batch: int,
        seed: int,
        start_step: int,
        end_step: int,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if global_batch % world_size:
            raise ValueError(
                f"batch_size {global_batch} is not divisible by the {world_size} DDP ranks"
            )
        if num_items < global_batch:
            raise ValueError(
                f"dataset has {num_items} items, fewer than one global batch of {global_batch}"
            )
        if not 0 <= start_step <= end_step:
            raise ValueError(f"bad step range [{start_step}, {end_step})")
        self.num_items, self.global_batch, self.seed = num_items, global_batch, seed
        self.start_step, self.end_step = start_step, end_step
        self.rank, self.local_batch = rank, global_batch // world_size
        self.steps_per_epoch = num_items // global_batch
        self._perm: tuple[int, np.ndarray] | None = None

    def position(self, step: int) -> tuple[int, int]:
        """(epoch, batch index within the epoch) of the batch used by update ``step + 1``."""
        return divmod(step, self.steps_per_epoch)

    def _permutation(self, epoch: int) -> np.ndarray:
        if self._perm is None or self._perm[0] != epoch:
            self._perm = (
                epoch,
                rng_for(self.seed, "train-order", epoch).permutation(self.num_items),
            )
        return self._perm[1]

    def indices(self, step: int) -> list[int]:
        """This rank's dataset indices for the batch of update ``step + 1``."""
        epoch, k = self.position(step)
        lo = k * self.global_batch + self.rank * self.local_batch
        return self._permutation(epoch)[lo : lo + self.local_batch].tolist()

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start_step, self.end_step):
            yield self.indices(step)

    def __len__(self) -> int:
        return self.end_step - self.start_step
