"""Moving a collated batch to a device.

Training (`lato2.train.fit`) and inference (the families' ``encode`` / ``evaluate`` modules)
both move batches the same way; the helper lives here, below both, so that inference code
never has to import the trainer to get it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch


def to_device(batch: Any, device: torch.device) -> Any:
    """Move every tensor inside nested dicts/lists/tuples; other leaves (ids) stay as they are."""
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)):
        return type(batch)(to_device(v, device) for v in batch)
    return batch
