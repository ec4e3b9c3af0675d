"""A NaN loss stops training with a NonFiniteLossError naming the step and the batch."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import load_file

from lato2.config.train import TrainConfig
from lato2.train import NonFiniteLossError, fit
from lato2.train.toy import ToyDataset, ToyMLP, toy_loss


def _poisoned(bad_id: str, where: str):
    def loss(model, batch):
        mse, metrics = toy_loss(model, batch)
        if bad_id in batch["id"]:
            if where == "loss":
                return mse * float("nan"), metrics
            # finite value, NaN gradient: d sqrt(u)/du is infinite at u = 0
            return mse + (0.0 * model(batch["x"])).sum().sqrt(), metrics
        return mse, metrics

    return loss


@pytest.mark.parametrize("where", ["loss", "gradient norm"])
def test_non_finite_stops_with_step_and_ids(tmp_path, where):
    cfg = TrainConfig(max_steps=20, batch_size=4, checkpoint_every=2, device="cpu", progress=False)
    ds = ToyDataset(16)
    with pytest.raises(NonFiniteLossError) as info:
        fit(ToyMLP(), ds, _poisoned("toy0007", where if where == "loss" else "grad"), cfg, tmp_path)
    err = info.value
    assert "toy0007" in err.ids and 7 in err.indices and err.what == where
    assert f"step {err.step}" in str(err) and "toy0007" in str(err)
    assert 1 <= err.step <= 4  # 16 items / batch 4: item 7 is seen in the first epoch
    # nothing non-finite reached a checkpoint, and no final model was written
    ckpt = tmp_path / "checkpoints/last/model.safetensors"
    if ckpt.exists():
        assert all(torch.isfinite(v).all() for v in load_file(ckpt).values())
    assert not (tmp_path / "model.safetensors").exists()
