"""Model save/load as name.json + name.safetensors, and the loading allow-list."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from pydantic import BaseModel
from torch import nn

from lato2.nn.io import (
    ModelIOError,
    build_model,
    load_model,
    model_config,
    register_model,
    save_model,
)
from lato2.train.toy import ToyMLP

ROOT = Path(__file__).resolve().parents[1]


class _Cfg(BaseModel):
    width: int = 3
    scale: tuple[float, float] = (1.0, 2.0)


@register_model
class _Configured(nn.Module):
    """A model built from a pydantic config plus a tuple, like the V-VAE will be."""

    def __init__(self, cfg: _Cfg, shape: tuple[int, int] = (2, 2), tied: bool = True) -> None:
        super().__init__()
        self.cfg, self.shape = cfg, shape
        self.a = nn.Linear(cfg.width, cfg.width)
        self.b = nn.Linear(cfg.width, cfg.width)
        if tied:
            self.b.weight = self.a.weight


def test_roundtrip_restores_class_args_and_weights(tmp_path):
    torch.manual_seed(1)
    model = ToyMLP(dim_in=3, hidden=5, dim_out=2)
    save_model(model, tmp_path, "net")
    doc = json.loads((tmp_path / "net.json").read_text())
    assert doc["class"] == "lato2.train.toy:ToyMLP"
    assert doc["args"] == {"dim_in": 3, "hidden": 5, "dim_out": 2, "dropout": 0.0}
    loaded = load_model(tmp_path, "net")
    assert type(loaded) is ToyMLP
    for (k, v), (k2, v2) in zip(
        model.state_dict().items(), loaded.state_dict().items(), strict=True
    ):
        assert k == k2 and torch.equal(v, v2)
    x = torch.randn(4, 3)
    assert torch.equal(model(x), loaded(x))


def test_pydantic_and_tuple_args_and_tied_weights_revive(tmp_path):
    model = _Configured(_Cfg(width=4, scale=(0.5, 3.0)), shape=(3, 1))
    save_model(model, tmp_path)
    loaded = load_model(tmp_path)
    assert isinstance(loaded.cfg, _Cfg) and loaded.cfg == model.cfg
    assert loaded.shape == (3, 1)
    assert loaded.b.weight is loaded.a.weight
    assert torch.equal(loaded.a.weight, model.a.weight)


def test_builds_only_registered_classes():
    for key in ("os:system", "lato2.utils.atomic:write_text", "lato2.no_such_module:X"):
        with pytest.raises(ModelIOError, match=f"{key} is not a registered model class"):
            build_model({"class": key, "args": {"command": "true"}})


def test_loading_imports_no_module(tmp_path):
    """The json names a class; loading does not import its module (layer 4 would then load
    layers 6 and 7 behind the layer test's back): a class whose package was never imported
    is an error naming it, and `load_checked` with the class imported loads it."""
    with torch.random.fork_rng():  # later tests' random inits stay as they were
        save_model(ToyMLP(hidden=5), tmp_path)
    code = (
        "import sys\n"
        "from lato2.nn.io import ModelIOError, load_checked, load_model\n"
        "try:\n"
        f"    load_model({str(tmp_path)!r})\n"
        "except ModelIOError as e:\n"
        "    print(e)\n"
        "print('lato2.train.toy' in sys.modules)\n"
        "from lato2.train.toy import ToyMLP\n"
        f"print(type(load_checked({str(tmp_path)!r}, ToyMLP)).__name__)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.splitlines()
    assert "lato2.train.toy:ToyMLP is not a registered model class" in out[0]
    assert out[1:] == ["False", "ToyMLP"]


def test_unregistered_model_cannot_be_saved(tmp_path):
    with pytest.raises(ModelIOError, match="register_model"):
        save_model(nn.Linear(2, 2), tmp_path)


def test_register_rejects_unloadable_classes():
    with pytest.raises(TypeError, match="defined in a function"):

        @register_model
        class _Local(nn.Module):
            pass

    def init(self: nn.Module, *sizes: int) -> None:
        nn.Module.__init__(self)

    varargs = type("_VarArgs", (nn.Module,), {"__init__": init})  # module-level qualname
    with pytest.raises(TypeError, match=r"\*args"):
        register_model(varargs)
    with pytest.raises(TypeError, match="nn.Module"):
        register_model(dict)


def test_weights_that_do_not_fit_are_an_error(tmp_path):
    save_model(ToyMLP(hidden=5), tmp_path)
    doc = json.loads((tmp_path / "model.json").read_text())
    doc["args"]["hidden"] = 6
    (tmp_path / "model.json").write_text(json.dumps(doc))
    with pytest.raises(ModelIOError, match="does not match"):
        load_model(tmp_path)


def test_non_json_args_fail_at_save(tmp_path):
    model = ToyMLP()
    model._lato2_model_args = {"fn": print}  # what a non-JSON constructor argument looks like
    with pytest.raises(ModelIOError, match="not JSON"):
        model_config(model)


def test_stale_optional_config_is_an_error_naming_the_key(tmp_path):
    """A checkpoint saved by an older code version (an option since removed) must fail with
    the key, not reach the model as a raw dict."""
    from lato2.config.vvae import VVAEConfig
    from lato2.vvae.model import VVAE

    save_model(VVAE(VVAEConfig(width=16, heads=2), 16, 8), tmp_path)
    doc = json.loads((tmp_path / "model.json").read_text())
    doc["args"]["config"]["retired_option"] = True
    with pytest.raises(ModelIOError, match="retired_option"):
        build_model(doc)
