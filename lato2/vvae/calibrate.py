"""Per-level prune thresholds of a trained V-VAE, picked by F1 on *training* meshes.

The asymmetric focal loss barely charges negatives below p ~ 0.5 (gamma- = 4, clip 0.05), so
its heads keep far too many children at 0.5 and the surplus compounds level by level
(docs/experiments.md). Each level's threshold is the one that
maximises the mean per-mesh F1 of that level's decisions under teacher forcing (its
candidates are then exactly the children of true parents), chosen before val is scored.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from lato2.data.dataset import as_tensors, collate
from lato2.data.store import SampleStore
from lato2.metrics.threshold import best_threshold, f1_curve
from lato2.utils.device import to_device
from lato2.vvae.batch import TRAIN_KEYS, model_inputs
from lato2.vvae.model import VVAE


@torch.no_grad()
def calibrate_thresholds(
    model: VVAE, store: SampleStore, indices: Sequence[int]
) -> tuple[float, ...]:
    """Best mean-F1 threshold per decoder level (latent grid first) over items ``indices``."""
    if not len(indices):
        raise ValueError("no meshes to calibrate the prune thresholds on")
    model.eval()
    device = next(model.parameters()).device
    curves: list[list[np.ndarray]] = [[] for _ in range(model.steps + 1)]
    for i in indices:
        batch = collate([as_tensors(store.get(int(i), keys=TRAIN_KEYS))])
        kwargs, targets = model_inputs(to_device(batch, device), model.fine_res)
        for k, lv in enumerate(model(**kwargs, targets=targets).decoded.levels):
            labels = lv.labels.cpu().numpy()
            probs = torch.sigmoid(lv.logits.float()).cpu().numpy()
            curves[k].append(f1_curve(probs, labels, int(labels.sum())))
    return tuple(best_threshold(c) for c in curves)
