"""Feature-wise layers act on feats only and keep the voxels (and their cache)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from lato2.sparse import SparseActivation, SparseLayerNorm, SparseLinear
from lato2.sparse.testing import random_sparse


def test_featurewise_layers_match_dense_modules() -> None:
    x = random_sparse([12, 7], res=4, channels=6, seed=0)
    lin, norm, act = SparseLinear(6, 3), SparseLayerNorm(3), SparseActivation("gelu")
    y = act(norm(lin(x)))
    hidden = x.feats @ lin.weight.T + lin.bias
    expect = nn.functional.gelu(nn.functional.layer_norm(hidden, (3,), norm.weight, norm.bias))
    torch.testing.assert_close(y.feats, expect)
    assert y.coords is x.coords and y.cache is x.cache and y.res == x.res
    assert set(lin.state_dict()) == {"weight", "bias"}


def test_unknown_activation_raises() -> None:
    with pytest.raises(ValueError, match="unknown activation"):
        SparseActivation("swish2")
