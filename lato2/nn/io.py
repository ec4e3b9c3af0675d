"""Models on disk as ``name.json`` (class + constructor args) plus ``name.safetensors``.

A model class opts in with one line, ``@register_model``: the decorator records the arguments
each instance was built with, so saving needs no per-model code, and enters the class in the
registry that loading reads. Loading never executes code named by the JSON and never imports
a module: it only instantiates a class that its package registered when it was imported. This
layer (4) therefore loads the families' models (layers 6 and 7) without importing them, so
the import order the layer test reads is the real one; the caller imports the model class
(`load_checked` takes it), and a checkpoint of a class never imported is an error naming it.
"""

from __future__ import annotations

import functools
import inspect
import json
import sys
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import torch
from pydantic import BaseModel
from safetensors.torch import load_model as _st_load_model
from safetensors.torch import save_model as _st_save_model
from torch import nn

from lato2.utils.atomic import atomic_path, write_json
from lato2.utils.textfile import parse_text

FORMAT = 1
_REGISTRY: dict[str, type[nn.Module]] = {}
_ARGS_ATTR = "_lato2_model_args"
M = TypeVar("M", bound=type[nn.Module])
M_ = TypeVar("M_", bound=nn.Module)


class ModelIOError(ValueError):
    """A model file that cannot be saved or loaded safely; the message says which and why."""


def class_key(cls: type) -> str:
    """``module:qualname``; a class of a ``python -m pkg.mod`` script gets its importable name."""
    module = cls.__module__
    if module == "__main__":
        spec = getattr(sys.modules["__main__"], "__spec__", None)
        module = spec.name if spec is not None else module
    return f"{module}:{cls.__qualname__}"


def register_model(cls: M) -> M:
    """Class decorator: allow loading ``cls`` and record its constructor arguments."""
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise TypeError(f"register_model expects an nn.Module subclass, got {cls!r}")
    if "<locals>" in cls.__qualname__:
        raise TypeError(f"{cls.__qualname__} is defined in a function and cannot be reloaded")
    init = cls.__init__
    sig = inspect.signature(init)
    for p in sig.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            raise TypeError(f"{cls.__qualname__}.__init__ must not take *args/**kwargs")

    @functools.wraps(init)
    def __init__(self: nn.Module, *args: Any, **kwargs: Any) -> None:
        bound = sig.bind(self, *args, **kwargs)
        bound.apply_defaults()
        init(self, *args, **kwargs)
        if type(self) is cls:  # a registered subclass records its own arguments
            args_ = dict(bound.arguments)
            args_.pop(next(iter(sig.parameters)))  # self
            object.__setattr__(self, _ARGS_ATTR, args_)

    cls.__init__ = __init__  # type: ignore[method-assign]
    _REGISTRY[class_key(cls)] = cls
    return cls


def _to_json(value: Any, where: str) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_to_json(v, where) for v in value]
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {k: _to_json(v, f"{where}.{k}") for k, v in value.items()}
    raise ModelIOError(f"constructor argument {where} of type {type(value).__name__} is not JSON")


def model_config(model: nn.Module) -> dict[str, Any]:
    """``{"class": ..., "args": ...}`` for a registered model (unwraps DDP)."""
    model = unwrap(model)
    key = class_key(type(model))
    if key not in _REGISTRY or not hasattr(model, _ARGS_ATTR):
        raise ModelIOError(f"{key} is not decorated with @register_model")
    args = {k: _to_json(v, k) for k, v in getattr(model, _ARGS_ATTR).items()}
    return {"class": key, "args": args}


def unwrap(model: nn.Module) -> nn.Module:
    """The bare module inside DDP / torch.compile wrappers."""
    while True:
        if isinstance(model, (nn.parallel.DistributedDataParallel, nn.DataParallel)):
            model = model.module
        elif type(model).__name__ == "OptimizedModule":  # torch.compile wrapper
            model = model._orig_mod
        else:
            return model


def save_model(model: nn.Module, directory: str | Path, name: str = "model") -> Path:
    """Write ``directory/name.json`` and ``directory/name.safetensors``; returns the json path."""
    directory = Path(directory)
    model = unwrap(model)
    doc = {
        "format": FORMAT,
        **model_config(model),
        "num_parameters": sum(p.numel() for p in model.parameters()),
    }
    with atomic_path(directory / f"{name}.safetensors") as tmp:
        _st_save_model(model, str(tmp))
    write_json(directory / f"{name}.json", doc)
    return directory / f"{name}.json"


# Model modules that moved: a model.json written before the move (a teammate's DVC cache)
# still loads, as the class registered under the new name.
MOVED_MODULES = {"lato2.models.vvae": "lato2.vvae.model", "lato2.models.tvae": "lato2.tvae.model"}


def _resolve(key: str) -> type[nn.Module]:
    module, _, name = key.partition(":")
    key = f"{MOVED_MODULES.get(module, module)}:{name}"
    if key not in _REGISTRY:
        raise ModelIOError(
            f"{key} is not a registered model class: import {key.partition(':')[0]} (its "
            "@register_model fills the registry) before loading, or use load_checked(path, cls)"
        )
    return _REGISTRY[key]


def _revive(annotation: Any, value: Any) -> Any:
    """Rebuild pydantic configs and tuples that JSON flattened to dicts and lists."""
    if value is None:
        return None
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation.model_validate(value)
    origin = typing.get_origin(annotation)
    if origin is tuple and isinstance(value, list):
        return tuple(value)
    if origin in (typing.Union, types.UnionType) and isinstance(value, (dict, list)):
        error: Exception | None = None
        for member in typing.get_args(annotation):
            if member is not type(None):
                try:
                    return _revive(member, value)
                except (ValueError, TypeError) as exc:
                    error = exc
        if error is not None:  # a stale or foreign config must not reach the model as a dict
            raise error
    return value


def build_model(config: dict[str, Any]) -> nn.Module:
    """Instantiate a registered model from ``model_config`` output (random weights)."""
    if not isinstance(config, dict) or not isinstance(config.get("class"), str):
        raise ModelIOError("model config must be a mapping with a 'class' string")
    cls = _resolve(config["class"])
    args = config.get("args", {})
    if not isinstance(args, dict):
        raise ModelIOError("model config 'args' must be a mapping")
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # unresolvable annotations: pass JSON values through unchanged
        hints = {}
    try:
        return cls(**{k: _revive(hints.get(k), v) for k, v in args.items()})
    except (TypeError, ValueError) as exc:
        raise ModelIOError(f"cannot build {config['class']} from its args: {exc}") from None


def load_model(
    directory: str | Path, name: str = "model", device: str | torch.device = "cpu"
) -> nn.Module:
    """Inverse of `save_model`: rebuild the class from the json, then load the weights strictly."""
    directory = Path(directory)
    json_path, weights = directory / f"{name}.json", directory / f"{name}.safetensors"
    for p in (json_path, weights):
        if not p.is_file():
            raise ModelIOError(f"model file not found: {p}")
    doc = parse_text(json_path, json.loads, json.JSONDecodeError, ModelIOError, "JSON")
    if doc.get("format") != FORMAT:
        raise ModelIOError(f"{json_path}: unsupported format {doc.get('format')!r}")
    model = build_model(doc)
    try:
        _st_load_model(model, str(weights), strict=True, device=str(device))
    except RuntimeError as exc:
        raise ModelIOError(f"{weights} does not match {doc['class']}: {exc}") from None
    return model.to(device)


def with_args(model: M_, **updates: Any) -> M_:
    """A copy of a registered model with some constructor arguments replaced and the same
    weights, device and train/eval mode. Saved models record their constructor arguments, so
    a retuned inference knob (a threshold) must live in a new model's arguments to reach the
    checkpoint."""
    model = unwrap(model)
    config = model_config(model)
    args = {**config["args"], **{k: _to_json(v, k) for k, v in updates.items()}}
    new = build_model({"class": config["class"], "args": args})
    new.load_state_dict(model.state_dict())
    return new.to(next(model.parameters()).device).train(model.training)


def load_checked(checkpoint: str | Path, cls: type[M_], device: str | torch.device = "cpu") -> M_:
    """A ``cls`` model from a directory holding ``model.json`` + ``model.safetensors``, or from
    the path of either file; anything else (a V-VAE where a T-VAE is expected) is an error."""
    ckpt = Path(checkpoint)
    directory, name = (ckpt, "model") if ckpt.is_dir() else (ckpt.parent, ckpt.stem)
    model = load_model(directory, name, device)
    if not isinstance(model, cls):
        raise ModelIOError(f"{ckpt} holds a {type(model).__name__}, not a {cls.__name__}")
    return model
