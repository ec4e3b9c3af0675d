"""The sketch parametrisation's pair head: one logit per (vertex, candidate) pair.

``logit_ik = MLP(A h_i + B h_j + G(g_ik))`` for ``j = nbr[i,k]``, where ``h`` are the flow's
token states (so the noisy latent and the context reach the decision) and ``g_ik`` the
candidate's position-only features (`pair_features`). The first layer is split as in the
T-VAE's `EdgeHead`: ``A h`` and ``B h`` are computed once per vertex. Rows are i's own
candidates, so the head is not symmetric; each row feeds only i's latent (`LatentBasis`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.tflow.pair_geometry import NUM_PAIR_FEATURES


class PairHead(nn.Module):
    def __init__(self, dim: int, hidden: int, depth: int, prior_logit: float) -> None:
        super().__init__()
        self.proj_i = nn.Linear(dim, hidden)
        self.proj_j = nn.Linear(dim, hidden, bias=False)
        self.geo = nn.Sequential(
            nn.Linear(NUM_PAIR_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, hidden, bias=False)
        )
        self.hidden = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(depth - 1))
        self.out = nn.Linear(hidden, 1)
        nn.init.constant_(self.out.bias, prior_logit)

    def forward(self, h: Tensor, nbr: Tensor, feats: Tensor) -> Tensor:
        """Logits ``[B,N,K]`` from states ``h [B,N,D]``, candidates ``nbr [B,N,K]`` and
        features ``feats [B,N,K,F]``."""
        b, n, k = nbr.shape
        q = self.proj_j(h).reshape(b * n, -1)
        rows = (nbr + (n * torch.arange(b, device=nbr.device)).reshape(b, 1, 1)).reshape(-1)
        qj = q.index_select(0, rows).reshape(b, n, k, -1)  # index_select: a fixed-order backward
        x = F.relu(self.proj_i(h)[:, :, None] + qj + self.geo(feats.to(h.dtype)))
        for layer in self.hidden:
            x = F.relu(layer(x))
        return self.out(x).squeeze(-1)
