"""Pick the edge threshold on *training* meshes, never on val.

At CPU scale the edge probabilities are not calibrated (true edges often score 0.5-0.8, far
pairs sit just under 0.5), so a fixed 0.5 is arbitrary. This scores every candidate pair of
a few train meshes once, then takes the threshold that maximises their mean edge F1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from lato2.data.store import SampleStore
from lato2.metrics.threshold import best_threshold, f1_curve
from lato2.tvae.knn import pair_keys
from lato2.tvae.model import TVAE

_FLOOR = 0.02  # pairs below this are never kept, so they need not be stored


@torch.no_grad()
def calibrate_threshold(model: TVAE, store: SampleStore, indices: Sequence[int]) -> float:
    """Best mean-F1 threshold of ``model`` (its own pair mode) over store items ``indices``."""
    low = model.with_inference(threshold=_FLOOR).eval()
    curves = []
    for i in indices:
        item = store.get(int(i), keys=("vertices", "edges"))
        v, e = np.asarray(item["vertices"]), np.asarray(item["edges"], np.int64)
        pred = low.reconstruct(v, e)
        got, n = pred.edges.cpu().numpy(), len(v)
        is_edge = np.isin(pair_keys(got[:, 0], got[:, 1], n), pair_keys(e[:, 0], e[:, 1], n))
        curves.append(f1_curve(pred.probs.cpu().numpy(), is_edge, len(e)))
    return best_threshold(curves)
