"""Profiles: a partial params file laid over a full one (e.g. profiles/paper.yaml)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from lato2.config import Params, ParamsError, parse_params


def deep_merge(base: dict[str, Any], overlay: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in overlay.items():
        out[k] = (
            deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
        )
    return out


def _read(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ParamsError(f"{path}: top level must be a mapping")
    return data


def apply_profile(base: Path, profile: Path) -> tuple[dict[str, Any], Params]:
    """Merged raw dict (to write back as params.yaml) and its validated Params."""
    merged = deep_merge(_read(base), _read(profile))
    return merged, parse_params(merged, f"{base} + {profile}")


def dump_yaml(data: dict[str, Any]) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
