"""The one training loop every lato2 model uses (V-VAE, T-VAE, V-Flow, T-Flow).

A stage supplies a model, a dataset, a collate function and ``loss_fn(model, batch) -> (loss,
metrics)``; `fit` owns everything else: AdamW, schedule, clipping, EMA, bf16 autocast on CUDA,
torchrun DDP, dvclive curves, a progress bar, checkpoints and exact resume.

Step ``s`` means ``s`` optimizer updates are done. After update ``s`` the loop logs, validates
and checkpoints, in that order, so a run resumed from checkpoint ``s`` continues bit-for-bit
like an uninterrupted one (same batches, same RNG draws, same weights).
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from lato2.config.train import TrainConfig
from lato2.nn.io import ModelIOError, class_key, model_config, save_model, unwrap
from lato2.train import distributed as D
from lato2.train.checkpoint import load_checkpoint, read_state, save_checkpoint
from lato2.train.ema import EMA
from lato2.train.errors import NonFiniteLossError, ResumeMismatchError
from lato2.train.live import LiveLogger
from lato2.train.rng import capture_rng, restore_rng, seed_all
from lato2.train.sampler import StepBatchSampler
from lato2.train.schedule import lr_at
from lato2.utils.device import to_device
from lato2.utils.seeding import stable_hash

LossFn = Callable[[nn.Module, Any], tuple[torch.Tensor, Mapping[str, float]]]
EvalFn = Callable[[nn.Module], Mapping[str, float]]
_RESERVED = frozenset({"loss", "grad_norm", "lr"})  # logged by the trainer itself


@dataclass
class TrainResult:
    """What `fit` hands back; ``model`` is the bare module holding the final (EMA) weights."""

    model: nn.Module
    step: int
    resumed_from: int | None
    train_metrics: dict[str, float] = field(default_factory=dict)
    val_metrics: dict[str, float] = field(default_factory=dict)
    steps_per_s: float = 0.0


def _batch_ids(batch: Any) -> list[object] | None:
    if isinstance(batch, Mapping) and "id" in batch:
        ids = batch["id"]
        return ids.tolist() if isinstance(ids, torch.Tensor) else list(ids)
    return None


def _model_args(model: nn.Module) -> dict[str, Any] | None:
    """JSON constructor args of a registered model (None for unregistered ones)."""
    try:
        return json.loads(json.dumps(model_config(model)["args"]))
    except ModelIOError:
        return None


def _changed_keys(was: dict[str, Any], now: dict[str, Any]) -> list[str]:
    return sorted(k for k in set(was) | set(now) if was.get(k) != now.get(k))


def _check_resume(state: dict[str, Any], cfg: TrainConfig, model: nn.Module, ckpt: Path) -> None:
    now = json.loads(json.dumps(cfg.trajectory()))
    was = state.get("config", {})
    diff = [f"{k}: {was.get(k)!r} -> {now.get(k)!r}" for k in _changed_keys(was, now)]
    if state.get("model_class") != class_key(type(model)):
        diff.append(f"model: {state.get('model_class')} -> {class_key(type(model))}")
    args = _model_args(model)
    if "model_args" in state and state["model_args"] != args:
        changed = _changed_keys(state["model_args"] or {}, args or {})
        diff.append(f"model args changed: {', '.join(changed) or 'registration'}")
    if state["step"] > cfg.max_steps:
        diff.append(f"max_steps {cfg.max_steps} < checkpoint step {state['step']}")
    if diff:
        raise ResumeMismatchError(
            f"{ckpt} holds a checkpoint of a run with other settings ({'; '.join(diff)}); "
            "restore them, or delete the checkpoint to start over"
        )


class _Window:
    """Running sums of the per-step metrics between two log points."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.count = 0

    def add(self, metrics: Mapping[str, float]) -> None:
        if self.count and set(metrics) != set(self.sums):
            raise ValueError(
                f"loss_fn metrics changed keys: {sorted(self.sums)} -> {sorted(metrics)}"
            )
        for k, v in metrics.items():
            self.sums[k] = self.sums.get(k, 0.0) + float(v)
        self.count += 1

    def reduce(self, info: D.DistInfo) -> dict[str, float]:
        """Means over the window and over all ranks; every rank must call it."""
        keys = sorted(self.sums)
        if info.distributed and len({tuple(k) for k in D.all_gather(keys, info)}) != 1:
            raise ValueError("ranks report different loss_fn metric keys")
        t = torch.tensor([self.sums[k] for k in keys], dtype=torch.float64, device=info.device)
        D.all_reduce_sum(t, info)
        out = {k: v / (self.count * info.world_size) for k, v in zip(keys, t.tolist(), strict=True)}
        self.sums, self.count = {}, 0
        return out


def fit(
    model: nn.Module,
    dataset: Dataset,
    loss_fn: LossFn,
    cfg: TrainConfig,
    out_dir: str | Path,
    *,
    collate_fn: Callable[[list[Any]], Any] | None = None,
    eval_fn: EvalFn | None = None,
    restart_on_mismatch: bool = False,
    restart_finished: bool = False,
) -> TrainResult:
    """Train ``model`` for ``cfg.max_steps`` updates, resuming from ``out_dir`` if it holds a
    checkpoint. Writes ``checkpoints/last/``, ``live/`` and the final ``model.json`` +
    ``model.safetensors`` (EMA weights when EMA is on). Run it under torchrun for DDP.

    ``loss_fn`` must return the loss as a mean over its (per-rank) batch, so that DDP's gradient
    average equals the gradient of the mean over the global batch. ``eval_fn`` runs on rank 0
    only, with the EMA weights swapped in, in eval mode and without autograd. A checkpoint
    left by a run with other weight-relevant settings raises `ResumeMismatchError`, or, with
    ``restart_on_mismatch``, is deleted and training starts over. With ``restart_finished`` a
    checkpoint that already reached ``max_steps`` starts over too: the pipeline stages set it,
    because DVC reruns a finished stage only when a dependency (code, data) changed, and old
    weights must not pass for a model built by new code.
    """
    run = _Run(
        model,
        dataset,
        loss_fn,
        cfg,
        Path(out_dir),
        collate_fn,
        eval_fn,
        restart_on_mismatch,
        restart_finished,
    )
    try:
        return run.train()
    finally:
        run.close()


class _Run:
    """The state of one `fit` call, shared by setup, the update and the bookkeeping after it."""

    def __init__(
        self,
        model: nn.Module,
        dataset: Dataset,
        loss_fn: LossFn,
        cfg: TrainConfig,
        out: Path,
        collate_fn: Callable[[list[Any]], Any] | None,
        eval_fn: EvalFn | None,
        restart_on_mismatch: bool,
        restart_finished: bool = False,
    ) -> None:
        self.cfg, self.out, self.loss_fn, self.eval_fn = cfg, out, loss_fn, eval_fn
        self.restart_on_mismatch, self.restart_finished = restart_on_mismatch, restart_finished
        self.ckpt_dir = out / "checkpoints" / "last"
        self.info = info = D.init_distributed(cfg.device)
        self.model = model = unwrap(model).to(info.device)
        self.params = [p for p in model.parameters() if p.requires_grad]
        if not self.params:
            raise ValueError("model has no trainable parameters")
        self.opt = torch.optim.AdamW(
            self.params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay
        )
        self.ema = EMA(model, cfg.ema) if cfg.ema > 0 else None
        resumed = self._restore()
        self.start = resumed or 0

        self.net: nn.Module = model
        if info.distributed:
            ids = [info.device.index] if info.device.type == "cuda" else None
            self.net = DistributedDataParallel(
                model, device_ids=ids, find_unused_parameters=cfg.ddp_find_unused
            )
        self.sampler = StepBatchSampler(
            len(dataset),
            cfg.batch_size,
            cfg.seed,
            self.start,
            cfg.max_steps,
            info.rank,
            info.world_size,
        )
        # A private generator: DataLoader would otherwise draw worker seeds from the global RNG.
        loader_rng = torch.Generator().manual_seed(
            stable_hash(cfg.seed, "loader", info.rank, self.start) % 2**63
        )
        self.loader = DataLoader(
            dataset,
            batch_sampler=self.sampler,
            collate_fn=collate_fn,
            num_workers=cfg.num_workers,
            pin_memory=info.device.type == "cuda",
            generator=loader_rng,
        )
        self.amp = cfg.amp == "bf16" and info.device.type == "cuda"
        self.logger = LiveLogger(out / "live", resumed) if info.is_main else None
        self.bar = tqdm(
            total=cfg.max_steps,
            initial=self.start,
            unit="step",
            dynamic_ncols=True,
            mininterval=1.0,
            disable=not (info.is_main and cfg.progress),
        )
        self.window = _Window()
        self.result = TrainResult(model, self.start, resumed)

    def _restore(self) -> int | None:
        """Load the checkpoint if there is one and return its step; else seed fresh streams."""
        cfg, info = self.cfg, self.info
        state = read_state(self.ckpt_dir)
        why = None
        if state is not None and self.restart_finished and int(state["step"]) >= cfg.max_steps:
            why = f"{self.ckpt_dir} holds a finished run"
        elif state is not None and self.restart_on_mismatch:
            try:
                _check_resume(state, cfg, self.model, self.ckpt_dir)
            except ResumeMismatchError as exc:
                why = str(exc)
        if why is not None:
            warnings.warn(f"{why}; starting over", stacklevel=3)
            D.barrier(info)  # every rank has read the state before rank 0 deletes it
            if info.is_main:
                shutil.rmtree(self.ckpt_dir)
            state = None
        if state is None:
            seed_all(cfg.seed, "train", info.rank)
            return None
        _check_resume(state, cfg, self.model, self.ckpt_dir)
        state, rng = load_checkpoint(
            self.ckpt_dir, model=self.model, optimizer=self.opt, ema=self.ema, device=info.device
        )
        step = int(state["step"])
        if state["world_size"] == info.world_size:
            prefix = f"{info.rank}."
            mine = {k[len(prefix) :]: v for k, v in rng.items() if k.startswith(prefix)}
            restore_rng(state["rng"][info.rank], mine)
        else:
            warnings.warn(
                f"resuming on {info.world_size} ranks a run saved on {state['world_size']}: "
                "RNG streams are reseeded, so the run will not repeat bit for bit",
                stacklevel=3,
            )
            seed_all(cfg.seed, "train", info.rank, "resumed", step)
        return step

    def train(self) -> TrainResult:
        cfg, info = self.cfg, self.info
        self.model.train()
        t0, batches = time.perf_counter(), iter(self.loader)
        for step in range(self.start, cfg.max_steps):
            self.window.add(self._update(step, to_device(next(batches), info.device)))
            self.bar.update(1)
            self._after_update(step + 1)
        done = cfg.max_steps - self.start
        self.result.steps_per_s = done / (time.perf_counter() - t0) if done else 0.0
        if done == 0 and self.eval_fn is not None and info.is_main:  # rerun of a finished run
            self.result.val_metrics = _evaluate(self.model, self.ema, self.eval_fn)
        if self.ema is not None:
            self.ema.copy_to(self.model)
        if info.is_main:
            save_model(self.model, self.out, "model")
        D.barrier(info)
        self.result.step = cfg.max_steps
        return self.result

    def _update(self, step: int, batch: Any) -> dict[str, float]:
        """One optimizer update (``step`` done before it); returns its metrics."""
        info = self.info
        for g in self.opt.param_groups:
            g["lr"] = lr_at(self.cfg, step)
        with torch.autocast("cuda", dtype=torch.bfloat16, enabled=self.amp):
            loss, metrics = self.loss_fn(self.net, batch)
        if loss.ndim != 0:
            raise ValueError(f"loss_fn must return a scalar loss, got shape {tuple(loss.shape)}")
        if _RESERVED & set(metrics):
            raise ValueError(f"loss_fn metrics must not use the names {sorted(_RESERVED)}")
        loss.backward()
        grads = [p.grad for p in self.params if p.grad is not None]
        if not grads:
            raise ValueError("the loss does not depend on any trainable parameter")
        gnorm = torch.nn.utils.get_total_norm(grads)
        # One small all-reduce: the global mean loss, and a NaN on any rank stops every rank.
        vals = D.all_reduce_sum(torch.stack([loss.detach().float(), gnorm.float()]), info)
        loss_sum, gnorm_sum = vals.tolist()
        if not (math.isfinite(loss_sum) and math.isfinite(gnorm_sum)):
            raise NonFiniteLossError(
                step + 1,
                "loss" if not math.isfinite(loss_sum) else "gradient norm",
                self.sampler.indices(step),
                _batch_ids(batch),
                info.rank,
                local=not (math.isfinite(loss.item()) and math.isfinite(gnorm.item())),
            )
        if self.cfg.grad_clip > 0:
            torch.nn.utils.clip_grads_with_norm_(self.params, self.cfg.grad_clip, gnorm)
        self.opt.step()
        self.opt.zero_grad(set_to_none=True)
        if self.ema is not None:
            self.ema.update(self.model, step)
        return {
            "loss": loss_sum / info.world_size,
            "grad_norm": gnorm_sum / info.world_size,
            "lr": self.opt.param_groups[0]["lr"],
            **metrics,
        }

    def _after_update(self, step: int) -> None:
        """Log, validate, checkpoint, in that order (checkpoint steps always flush the log)."""
        cfg, info = self.cfg, self.info
        final = step == cfg.max_steps
        ckpt = final or step % cfg.checkpoint_every == 0
        if self.window.count and (ckpt or step % cfg.log_every == 0):
            metrics = {f"train/{k}": v for k, v in self.window.reduce(info).items()}
            self.result.train_metrics = metrics
            self.bar.set_postfix(loss=f"{metrics['train/loss']:.4g}", refresh=False)
            self._log(step, metrics)
        if self.eval_fn is not None and (final or (cfg.eval_every and step % cfg.eval_every == 0)):
            if info.is_main:
                self.result.val_metrics = _evaluate(self.model, self.ema, self.eval_fn)
                self._log(step, self.result.val_metrics)
            D.barrier(info)
        if ckpt:
            self._checkpoint(step)

    def _log(self, step: int, metrics: Mapping[str, float]) -> None:
        if self.logger is not None:
            self.logger.log(step, metrics)

    def _checkpoint(self, step: int) -> None:
        rng = D.all_gather(capture_rng(), self.info)  # every rank's streams, in rank order
        if self.info.is_main:
            epoch, k = self.sampler.position(step)
            meta = {
                "config": self.cfg.trajectory(),
                "world_size": self.info.world_size,
                "model_class": class_key(type(self.model)),
                "model_args": _model_args(self.model),
                "epoch": epoch,
                "batch_in_epoch": k,
                "lr": lr_at(self.cfg, step - 1),
            }
            save_checkpoint(
                self.ckpt_dir,
                model=self.model,
                optimizer=self.opt,
                ema=self.ema,
                step=step,
                rng=rng,
                meta=meta,
            )
        D.barrier(self.info)

    def close(self) -> None:
        self.bar.close()
        if self.logger is not None:
            self.logger.close()


def _evaluate(model: nn.Module, ema: EMA | None, eval_fn: EvalFn) -> dict[str, float]:
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad(), ema.applied(model) if ema is not None else contextlib.nullcontext():
            return {f"val/{k}": float(v) for k, v in eval_fn(model).items()}
    finally:
        model.train(was_training)
