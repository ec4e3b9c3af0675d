"""Validated params.yaml. Every knob of every stage lives in one of these sections."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError, model_validator

from lato2.config.base import Section
from lato2.config.data import DataConfig
from lato2.config.edit import EditConfig
from lato2.config.executor import ExecutorConfig
from lato2.config.generate import GenerateConfig
from lato2.config.grid import GridConfig
from lato2.config.ingest import IngestConfig
from lato2.config.latents import LatentsConfig
from lato2.config.metrics import MetricsConfig
from lato2.config.sample import SampleConfig
from lato2.config.split import SplitConfig
from lato2.config.synth import SynthConfig
from lato2.config.tflow import TFlowConfig
from lato2.config.topo import TopoConfig
from lato2.config.tvae import TVAEConfig
from lato2.config.vflow import VFlowConfig
from lato2.config.vvae import VVAEConfig
from lato2.utils.textfile import parse_text


class ParamsError(ValueError):
    """A params file that fails validation; the message names each dotted key and why."""


class Params(Section):
    seed: int = Field(0, ge=0)
    ingest: IngestConfig = IngestConfig()
    synth: SynthConfig = SynthConfig()
    sample: SampleConfig = SampleConfig()
    grid: GridConfig = GridConfig()
    split: SplitConfig = SplitConfig()
    metrics: MetricsConfig = MetricsConfig()
    topo: TopoConfig = TopoConfig()
    data: DataConfig = DataConfig()
    vvae: VVAEConfig = VVAEConfig()
    tvae: TVAEConfig = TVAEConfig()
    latents: LatentsConfig = LatentsConfig()
    tflow: TFlowConfig = TFlowConfig()
    vflow: VFlowConfig = VFlowConfig()
    generate: GenerateConfig = GenerateConfig()
    edit: EditConfig = EditConfig()
    executor: ExecutorConfig = ExecutorConfig()

    @model_validator(mode="after")
    def _grids(self) -> Params:
        if self.grid.latent_res > self.grid.fine_res:
            raise ValueError("grid.latent_res must be <= grid.fine_res")
        if self.vvae.vertex_pool and self.sample.normalize_vdf:
            raise ValueError(
                "vvae.vertex_pool reads the vertices p + d of a raw VDF: it needs "
                "sample.normalize_vdf: false (or vvae.vertex_pool: false)"
            )
        return self


def _format(exc: ValidationError, source: str) -> str:
    lines = [f"invalid params in {source}:"]
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<root>"
        got = repr(err.get("input"))
        got = got if len(got) <= 60 else got[:57] + "..."
        lines.append(f"  {key}: {err['msg']} (got {got})")
    return "\n".join(lines)


def parse_params(data: dict[str, Any] | None, source: str = "<dict>") -> Params:
    try:
        return Params.model_validate(data or {})
    except ValidationError as exc:
        raise ParamsError(_format(exc, source)) from None


def load_params(path: str | Path = "params.yaml") -> Params:
    path = Path(path)
    if not path.exists():
        raise ParamsError(f"params file not found: {path}")
    data = parse_text(path, yaml.safe_load, yaml.YAMLError, ParamsError, "YAML")
    if data is not None and not isinstance(data, dict):
        raise ParamsError(f"{path}: top level must be a mapping")
    return parse_params(data, str(path))
