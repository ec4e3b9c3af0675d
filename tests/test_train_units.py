"""Schedule, sampler, EMA, optimizer flattening and RNG capture: the resume building blocks."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from lato2.config.train import TrainConfig
from lato2.train.checkpoint import flatten_optimizer, unflatten_optimizer
from lato2.train.ema import EMA
from lato2.train.rng import capture_rng, restore_rng
from lato2.train.sampler import StepBatchSampler
from lato2.train.schedule import lr_at
from lato2.train.toy import ToyMLP


def test_cosine_with_warmup():
    cfg = TrainConfig(lr=1.0, warmup_steps=4, max_steps=14, schedule="cosine", min_lr_ratio=0.1)
    lrs = [lr_at(cfg, s) for s in range(14)]
    assert lrs[:4] == pytest.approx([0.25, 0.5, 0.75, 1.0])
    assert all(a >= b for a, b in zip(lrs[3:], lrs[4:], strict=False))
    assert lr_at(cfg, 9) == pytest.approx(0.1 + 0.9 * 0.5)  # half-way through the decay
    assert lr_at(cfg, 14) == pytest.approx(0.1)


def test_constant_schedule():
    cfg = TrainConfig(lr=0.5, warmup_steps=2, max_steps=10, schedule="constant")
    assert [lr_at(cfg, s) for s in range(5)] == pytest.approx([0.25, 0.5, 0.5, 0.5, 0.5])


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        TrainConfig(warmup_steps=20, max_steps=10)
    with pytest.raises(ValueError):
        TrainConfig(betas=(0.9, 1.0))
    with pytest.raises(ValueError):
        TrainConfig(lrr=1.0)


def test_rank_shards_union_is_the_single_process_batch():
    one = StepBatchSampler(20, 6, seed=3, start_step=0, end_step=7)
    ranks = [StepBatchSampler(20, 6, 3, 0, 7, rank=r, world_size=3) for r in range(3)]
    for single, *parts in zip(one, *ranks, strict=True):
        assert sum(parts, []) == single
        assert len(set(single)) == 6
    # an epoch (3 batches of 6 out of 20) never repeats an index; epochs reshuffle
    epoch0 = sum((one.indices(s) for s in range(3)), [])
    assert len(set(epoch0)) == 18
    assert one.indices(0) != one.indices(3)


def test_sampler_skips_to_a_step_exactly():
    full = list(StepBatchSampler(16, 4, 0, 0, 12))
    assert list(StepBatchSampler(16, 4, 0, 5, 12)) == full[5:]
    assert list(StepBatchSampler(16, 4, 1, 0, 12)) != full


def test_sampler_errors():
    with pytest.raises(ValueError, match="divisible"):
        StepBatchSampler(16, 5, 0, 0, 1, world_size=2)
    with pytest.raises(ValueError, match="fewer than one global batch"):
        StepBatchSampler(3, 4, 0, 0, 1)


def test_ema_tracks_a_moving_average():
    model = ToyMLP(hidden=3)
    ema = EMA(model, decay=0.5)
    start = [p.detach().clone() for p in model.parameters()]
    with torch.no_grad():
        for p in model.parameters():
            p.add_(1.0)
    ema.update(model, num_updates=100)  # decay = min(0.5, ...) = 0.5
    for s, p0 in zip(ema.shadow, start, strict=True):
        assert torch.allclose(s, p0 + 0.5)
    with ema.applied(model):
        assert torch.allclose(next(model.parameters()), start[0] + 0.5)
    assert torch.allclose(next(model.parameters()), start[0] + 1.0)


def test_optimizer_state_roundtrips_through_flat_tensors():
    torch.manual_seed(0)
    model = ToyMLP()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    model(torch.randn(3, 4)).sum().backward()
    opt.step()
    doc, tensors = flatten_optimizer(opt)
    assert "opt.state.0.exp_avg" in tensors and "opt.state.3.exp_avg_sq" in tensors
    opt2 = torch.optim.AdamW(model.parameters(), lr=5.0)
    unflatten_optimizer(opt2, doc, tensors)
    a, b = opt.state_dict(), opt2.state_dict()
    assert a["param_groups"] == b["param_groups"]
    for i in a["state"]:
        for k, v in a["state"][i].items():
            assert torch.equal(v, b["state"][i][k])


def test_rng_capture_restores_all_streams():
    scalars, tensors = capture_rng()
    first = (torch.rand(3), np.random.rand(3), random.random())
    restore_rng(scalars, tensors)
    again = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(first[0], again[0])
    assert np.array_equal(first[1], again[1]) and first[2] == again[2]
