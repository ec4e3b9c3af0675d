"""Kill + resume gives bit-identical weights, EMA and dvclive curves to an uninterrupted run."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file

from lato2.config.train import TrainConfig
from lato2.nn.io import load_model
from lato2.train import ResumeMismatchError, fit
from lato2.train.toy import ToyDataset, ToyMLP, toy_loss

# dropout + EMA + warmup/cosine exercise RNG restore, EMA state and the step-based schedule
CFG = dict(
    max_steps=10,
    batch_size=8,
    lr=1e-2,
    ema=0.9,
    warmup_steps=2,
    checkpoint_every=3,
    log_every=2,
    eval_every=4,
    device="cpu",
    progress=False,
    seed=5,
)


class _Killed(RuntimeError):
    pass


def _killing_loss(at_call: int):
    calls = {"n": 0}

    def loss(model, batch):
        calls["n"] += 1
        if calls["n"] == at_call:
            raise _Killed
        return toy_loss(model, batch)

    return loss


def _eval(model):
    x = torch.linspace(-1, 1, 8).reshape(2, 4)
    return {"out_mean": model(x).mean().item()}


def _run(
    out, loss=toy_loss, restart_on_mismatch=False, restart_finished=False, hidden=None, **over
):
    torch.manual_seed(0)
    model = ToyMLP(dropout=0.2) if hidden is None else ToyMLP(hidden=hidden, dropout=0.2)
    cfg = TrainConfig(**{**CFG, **over})
    return fit(
        model,
        ToyDataset(24),
        loss,
        cfg,
        out,
        eval_fn=_eval,
        restart_on_mismatch=restart_on_mismatch,
        restart_finished=restart_finished,
    )


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_resume_after_kill_is_bitwise_identical(tmp_path):
    ref = _run(tmp_path / "ref")
    with pytest.raises(_Killed):
        # dies in update 9: step 8 was logged and validated after the last checkpoint (6)
        _run(tmp_path / "cut", loss=_killing_loss(9))
    state = json.loads((tmp_path / "cut/checkpoints/last/state.json").read_text())
    assert state["step"] == 6 and not (tmp_path / "cut/model.json").exists()
    res = _run(tmp_path / "cut")
    assert res.resumed_from == 6 and res.step == 10

    for name in (
        "model.safetensors",
        "checkpoints/last/model.safetensors",
        "checkpoints/last/ema.safetensors",
        "checkpoints/last/state.safetensors",
    ):
        a, b = load_file(tmp_path / "ref" / name), load_file(tmp_path / "cut" / name)
        assert a.keys() == b.keys()
        assert all(torch.equal(a[k], b[k]) for k in a), name
    for tsv in ("train/loss.tsv", "train/lr.tsv", "val/out_mean.tsv"):
        ref_rows = (tmp_path / "ref/live/plots/metrics" / tsv).read_text()
        assert ref_rows == (tmp_path / "cut/live/plots/metrics" / tsv).read_text(), tsv
    assert ref.val_metrics == res.val_metrics
    # the final model is the EMA, and differs from the raw weights
    final = load_model(tmp_path / "ref")
    raw = load_file(tmp_path / "ref/checkpoints/last/model.safetensors")
    ema = load_file(tmp_path / "ref/checkpoints/last/ema.safetensors")
    for k, v in final.state_dict().items():
        assert torch.equal(v, ema[k]) and not torch.equal(v, raw[k])


def test_without_restored_state_the_run_differs(tmp_path):
    """Guards the test above: a resume that restarted from scratch would not match."""
    ref = _run(tmp_path / "a")
    other = _run(tmp_path / "b", seed=6)
    assert not torch.equal(next(ref.model.parameters()), next(other.model.parameters()))


def test_resume_with_other_settings_is_refused(tmp_path):
    with pytest.raises(_Killed):
        _run(tmp_path, loss=_killing_loss(5))
    with pytest.raises(ResumeMismatchError, match=r"lr: 0.01 -> 0.02"):
        _run(tmp_path, lr=2e-2)
    # runtime-only knobs may change
    assert _run(tmp_path, log_every=5, checkpoint_every=4).resumed_from == 3
    # or the stale checkpoint is dropped on request, and the run equals a fresh one
    with pytest.warns(UserWarning, match="starting over"):
        restarted = _run(tmp_path, lr=2e-2, restart_on_mismatch=True)
    fresh = _run(tmp_path / "fresh", lr=2e-2)
    assert restarted.resumed_from is None
    assert torch.equal(next(restarted.model.parameters()), next(fresh.model.parameters()))


def test_rerun_of_a_finished_run_keeps_its_weights(tmp_path):
    first = _run(tmp_path)
    w = {k: v.clone() for k, v in first.model.state_dict().items()}
    again = _run(tmp_path)
    assert again.resumed_from == 10
    assert all(torch.equal(w[k], v) for k, v in again.model.state_dict().items())


def test_stage_mode_retrains_a_finished_run_and_refuses_other_model_args(tmp_path):
    first = _run(tmp_path)
    with pytest.warns(UserWarning, match="finished run"):
        again = _run(tmp_path, restart_finished=True)
    assert again.resumed_from is None  # retrained, and with the same seed to the same weights
    assert all(
        torch.equal(a, b)
        for a, b in zip(first.model.parameters(), again.model.parameters(), strict=True)
    )
    with pytest.raises(_Killed):
        _run(tmp_path / "k", loss=_killing_loss(5))
    with pytest.raises(ResumeMismatchError, match="model args changed: hidden"):
        _run(tmp_path / "k", hidden=7)


def test_dataloader_workers_do_not_change_the_run(tmp_path):
    inline = _run(tmp_path / "w0", num_workers=0, max_steps=4)
    forked = _run(tmp_path / "w2", num_workers=2, max_steps=4)
    for a, b in zip(inline.model.parameters(), forked.model.parameters(), strict=True):
        assert torch.equal(a, b)
