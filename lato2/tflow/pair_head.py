"""The sketch parametrisation's pair head: one logit per (vertex, candidate) pair.

``logit_ik = MLP(A h_i + B h_j + G(g_ik))`` for ``j = nbr[i,k]``, where ``h`` are the flow's
token states (so the noisy latent and the context reach the decision) and ``g_ik`` the
candidate's position-only features (`pair_features`). The first layer is split as in the
T-VAE's `EdgeHead`: ``A h`` and ``B h`` are computed once per vertex. Rows are i's own
candidates, so the head is not symmetric; each row feeds only i's latent (`LatentBasis`).

The per-pair layers run on the real pairs only (``ok``): a token-budget pack pads each mesh
to the longest of its pack, and about half of a pack's pair slots are padding or missing
candidates of small meshes. The head is most of a training step's FLOPs, so this is the
saving that pays; padded slots get logit 0, which nothing reads (the basis atoms and the
pair loss are zero there).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.tflow.pair_geometry import NUM_PAIR_FEATURES


class PairHead(nn.Module):
    def __init__(
        self,
        dim: int,
        hidden: int,
        depth: int,
        prior_logit: float,
        num_features: int = NUM_PAIR_FEATURES,
    ) -> None:
        super().__init__()
        self.proj_i = nn.Linear(dim, hidden)
        self.proj_j = nn.Linear(dim, hidden, bias=False)
        self.geo = nn.Sequential(
            nn.Linear(num_features, hidden), nn.ReLU(), nn.Linear(hidden, hidden, bias=False)
        )
        self.hidden = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(depth - 1))
        self.out = nn.Linear(hidden, 1)
        nn.init.constant_(self.out.bias, prior_logit)

    def forward(self, h: Tensor, nbr: Tensor, feats: Tensor, ok: Tensor) -> Tensor:
        """Logits ``[B,N,K]`` from states ``h [B,N,D]``, candidates ``nbr [B,N,K]`` and
        features ``feats [B,N,K,F]``; only pairs with ``ok [B,N,K]`` are computed."""
        b, n, k = nbr.shape
        real = ok.reshape(-1).nonzero().squeeze(1)  # flat (vertex, slot) indices
        cols = (nbr + (n * torch.arange(b, device=nbr.device)).reshape(b, 1, 1)).reshape(-1)
        # index_select everywhere: its backward accumulates in a fixed order (determinism)
        hi = self.proj_i(h).reshape(b * n, -1).index_select(0, real // k)
        hj = self.proj_j(h).reshape(b * n, -1).index_select(0, cols.index_select(0, real))
        g = feats.reshape(b * n * k, -1).index_select(0, real).to(h.dtype)
        x = F.relu(hi + hj + self.geo(g))
        for layer in self.hidden:
            x = F.relu(layer(x))
        out = self.out(x).squeeze(-1)
        return out.new_zeros(b * n * k).index_copy(0, real, out).reshape(b, n, k)


class PairPool(nn.Module):
    """A token's summary of its candidate pairs: ``mean_k MLP(f_ik)`` over the real ones.

    With the z_t readout among the features, a token then carries which of its candidates
    the sample currently connects to, and self-attention passes that to its neighbours: what
    lets a flow choose one diagonal of a quad where its neighbours chose the other side,
    instead of hedging on both as an independent per-pair score must."""

    def __init__(self, num_features: int, dim: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(num_features, dim), nn.SiLU(), nn.Linear(dim, dim))

    def forward(self, feats: Tensor, ok: Tensor) -> Tensor:
        """``[B,N,D]`` from ``feats [B,N,K,F]`` with ``ok [B,N,K]``."""
        w = ok.to(feats.dtype)[..., None]
        return (self.mlp(feats) * w).sum(2) / w.sum(2).clamp_min(1.0)
