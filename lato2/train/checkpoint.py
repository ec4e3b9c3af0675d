"""Training checkpoints: safetensors for every tensor, JSON for everything else; never pickle.

One checkpoint is a directory, written as a whole through `lato2.utils.atomic`, so a kill
mid-write leaves the previous checkpoint untouched::

    model.safetensors   the bare model's weights
    ema.safetensors     EMA weights (only when EMA is on)
    state.safetensors   optimizer tensors ``opt.state.<param_idx>.<name>``, RNG ``rng.<rank>.<name>``
    state.json          step, optimizer structure and scalars, RNG scalars per rank, metadata
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, load_model, save_file, save_model
from torch import nn

from lato2.nn.io import unwrap
from lato2.train.ema import EMA
from lato2.utils.atomic import atomic_path, recover, write_json

FORMAT = 1
STATE_JSON = "state.json"


class CheckpointError(ValueError):
    """A checkpoint directory that is incomplete or does not fit the model/optimizer."""


def _json_value(v: Any, where: str) -> Any:
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, (list, tuple)):
        return [_json_value(x, where) for x in v]
    raise CheckpointError(f"optimizer field {where} of type {type(v).__name__} is not JSON")


def flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Split ``opt.state_dict()`` into JSON structure and ``opt.state.<idx>.<name>`` tensors."""
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in sd["state"].items():
        for name, v in entry.items():
            if isinstance(v, torch.Tensor):
                tensors[f"opt.state.{idx}.{name}"] = v.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(idx), {})[name] = _json_value(v, f"state.{idx}.{name}")
    groups = [
        {k: _json_value(v, f"param_groups.{k}") for k, v in g.items()} for g in sd["param_groups"]
    ]
    return {"param_groups": groups, "scalars": scalars}, tensors


def unflatten_optimizer(
    opt: torch.optim.Optimizer, doc: dict[str, Any], tensors: dict[str, torch.Tensor]
) -> None:
    state: dict[int, dict[str, Any]] = {}
    for key, t in tensors.items():
        if key.startswith("opt.state."):
            idx, _, name = key[len("opt.state.") :].partition(".")
            state.setdefault(int(idx), {})[name] = t
    for idx, entry in doc["scalars"].items():
        state.setdefault(int(idx), {}).update(entry)
    groups = [
        {k: (v if k == "params" or not isinstance(v, list) else tuple(v)) for k, v in g.items()}
        for g in doc["param_groups"]
    ]
    try:
        opt.load_state_dict({"state": state, "param_groups": groups})
    except (ValueError, KeyError) as exc:
        raise CheckpointError(f"optimizer state does not fit this optimizer: {exc}") from None


def save_checkpoint(
    path: str | Path,
    *,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    ema: EMA | None,
    step: int,
    rng: list[tuple[dict[str, Any], dict[str, torch.Tensor]]],
    meta: dict[str, Any],
) -> None:
    """Write the checkpoint for ``step`` done updates; ``rng`` holds one capture per rank."""
    opt_doc, tensors = flatten_optimizer(optimizer)
    for rank, (_, rng_tensors) in enumerate(rng):
        tensors.update({f"rng.{rank}.{k}": v.cpu().contiguous() for k, v in rng_tensors.items()})
    doc = {
        "format": FORMAT,
        "step": step,
        "optimizer": opt_doc,
        "rng": [scalars for scalars, _ in rng],
        "ema": ema is not None,
        **meta,
    }
    with atomic_path(path) as tmp:
        tmp.mkdir()
        save_model(unwrap(model), str(tmp / "model.safetensors"))
        if ema is not None:
            save_file(
                {k: v.cpu().contiguous() for k, v in ema.state_dict().items()},
                str(tmp / "ema.safetensors"),
            )
        save_file(tensors, str(tmp / "state.safetensors"))
        write_json(tmp / STATE_JSON, doc)


def read_state(path: str | Path) -> dict[str, Any] | None:
    """The checkpoint's JSON state, or None when ``path`` holds no checkpoint."""
    f = recover(path) / STATE_JSON
    if not f.is_file():
        return None
    doc = json.loads(f.read_text())
    if doc.get("format") != FORMAT:
        raise CheckpointError(f"{f}: unsupported checkpoint format {doc.get('format')!r}")
    return doc


def load_checkpoint(
    path: str | Path,
    *,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    ema: EMA | None,
    device: torch.device,
) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Load weights, EMA and optimizer in place; return the JSON state and the RNG tensors."""
    path = Path(path)
    doc = read_state(path)
    if doc is None:
        raise CheckpointError(f"no checkpoint in {path}")
    if doc["ema"] != (ema is not None):
        raise CheckpointError(
            f"{path}: checkpoint ema={doc['ema']} but this run has ema "
            f"{'on' if ema is not None else 'off'}"
        )
    try:
        load_model(unwrap(model), str(path / "model.safetensors"), strict=True, device=str(device))
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit the model: {exc}") from None
    if ema is not None:
        ema.load_state_dict(load_file(str(path / "ema.safetensors"), device=str(device)))
    tensors = load_file(str(path / "state.safetensors"))
    unflatten_optimizer(optimizer, doc["optimizer"], tensors)
    rng = {k[len("rng.") :]: v for k, v in tensors.items() if k.startswith("rng.")}
    return doc, rng
