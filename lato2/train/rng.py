"""Capture and restore every global RNG a training step may draw from, without pickle.

States split into JSON-able scalars and tensors (the checkpoint stores those in safetensors).
Only the current CUDA device is captured: under torchrun each rank owns one device, and
touching the others would create a CUDA context on every GPU.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch

from lato2.utils.seeding import stable_hash


def seed_all(seed: int, *keys: object) -> None:
    """Seed torch (CPU + CUDA), numpy's and python's global RNGs from ``(seed, *keys)``."""
    s = stable_hash(seed, *keys)
    random.seed(s)
    np.random.seed(s % 2**32)
    torch.manual_seed(s % 2**63)


def capture_rng() -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    version, py_state, gauss_next = random.getstate()
    cuda = torch.cuda.is_available() and torch.cuda.is_initialized()
    scalars: dict[str, Any] = {
        "numpy": {"kind": kind, "pos": int(pos), "has_gauss": int(has_gauss), "cached": cached},
        "python": {"version": version, "state": list(py_state), "gauss_next": gauss_next},
        "cuda": cuda,
    }
    tensors = {
        "torch": torch.get_rng_state(),
        "numpy": torch.from_numpy(keys.astype(np.int64)),
    }
    if cuda:
        tensors["cuda"] = torch.cuda.get_rng_state()
    return scalars, tensors


def restore_rng(scalars: dict[str, Any], tensors: dict[str, torch.Tensor]) -> None:
    npy, py = scalars["numpy"], scalars["python"]
    keys = tensors["numpy"].numpy().astype(np.uint32)
    np.random.set_state((npy["kind"], keys, npy["pos"], npy["has_gauss"], npy["cached"]))
    random.setstate((py["version"], tuple(py["state"]), py["gauss_next"]))
    torch.set_rng_state(tensors["torch"])
    if scalars.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["cuda"])
