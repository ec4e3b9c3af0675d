"""params.yaml validation: bad values fail at once with the dotted key and the reason."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from lato2.config import Params, ParamsError, load_params, parse_params
from lato2.config.profile import apply_profile, deep_merge
from pipeline.cli import app

ROOT = Path(__file__).resolve().parents[1]


def test_repo_params_are_valid() -> None:
    load_params(ROOT / "params.yaml")


def _leaf_keys(model: type, prefix: str = "") -> set[str]:
    keys = set()
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and hasattr(ann, "model_fields"):
            keys |= _leaf_keys(ann, f"{prefix}{name}.")
        else:
            keys.add(prefix + name)
    return keys


def _yaml_keys(d: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in d.items():
        out |= _yaml_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
    return out


def test_params_yaml_holds_every_knob() -> None:
    data = yaml.safe_load((ROOT / "params.yaml").read_text())
    missing = _leaf_keys(Params) - _yaml_keys(data)
    assert not missing, f"params.yaml lacks: {sorted(missing)}"


@pytest.mark.parametrize(
    "bad, key, reason",
    [
        ({"sample": {"num_points": 10}}, "sample.num_points", "multiple of 4"),
        ({"sample": {"num_points": -4}}, "sample.num_points", "greater than 0"),
        ({"grid": {"fine_res": 100}}, "grid.fine_res", "power of two"),
        ({"grid": {"fine_res": 8, "latent_res": 16}}, "latent_res", "<= grid.fine_res"),
        ({"ingest": {"workers": 0}}, "ingest.workers", "greater than or equal to 1"),
        ({"ingest": {"merge_threshold": "x"}}, "ingest.merge_threshold", "valid number"),
        ({"sampel": {}}, "sampel", "Extra inputs"),
        ({"sample": {"nmu_points": 4}}, "sample.nmu_points", "Extra inputs"),
        ({"split": {"val_fraction": 0.6, "test_fraction": 0.5}}, "split", "< 1"),
    ],
)
def test_bad_value_names_key_and_reason(bad: dict, key: str, reason: str) -> None:
    with pytest.raises(ParamsError) as exc:
        parse_params(bad)
    msg = str(exc.value)
    assert key in msg and reason in msg, msg


def test_cli_rejects_bad_params_before_work(tmp_path: Path) -> None:
    bad = tmp_path / "p.yaml"
    bad.write_text("sample:\n  num_points: 6\n")
    res = CliRunner().invoke(app, ["params", "check", "--params", str(bad)])
    assert res.exit_code == 2
    assert "sample.num_points" in res.output


def test_unreadable_params(tmp_path: Path) -> None:
    with pytest.raises(ParamsError, match="not found"):
        load_params(tmp_path / "nope.yaml")
    p = tmp_path / "p.yaml"
    p.write_text("a: [1,\n")
    with pytest.raises(ParamsError, match="not valid YAML"):
        load_params(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ParamsError, match="mapping"):
        load_params(p)


def test_deep_merge_keeps_unmentioned_keys() -> None:
    assert deep_merge({"a": {"x": 1, "y": 2}, "b": 3}, {"a": {"y": 5}}) == {
        "a": {"x": 1, "y": 5},
        "b": 3,
    }


def test_paper_profile_is_valid_and_paper_sized() -> None:
    _, p = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / "paper.yaml")
    assert p.sample.num_points == 819_200
    assert p.grid.fine_res == 1024 and p.grid.latent_res == 64


def test_paper_profile_gives_the_papers_parameter_counts() -> None:
    """Built from profiles/paper.yaml itself: V-VAE ~320M, T-VAE ~180M (within 20%)."""
    import torch

    from lato2.tvae.model import TVAE
    from lato2.vvae.model import VVAE

    _, p = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / "paper.yaml")
    with torch.device("meta"):
        vvae = VVAE(p.vvae, p.grid.fine_res, p.grid.latent_res)
        tvae = TVAE(p.tvae)
    for model, paper in ((vvae, 320e6), (tvae, 180e6)):
        n = sum(q.numel() for q in model.parameters() if q.requires_grad)
        assert abs(n - paper) <= 0.2 * paper, (type(model).__name__, n)


def test_paper_profile_and_the_config_paper_sizes_agree() -> None:
    """`VVAEConfig.paper()` / `TVAEConfig.paper()` and profiles/paper.yaml give one model."""
    from lato2.config import tflow, tvae, vflow, vvae

    profile = yaml.safe_load((ROOT / "profiles" / "paper.yaml").read_text())
    sections = (
        ("vvae", vvae.PAPER_SIZES),
        ("tvae", tvae.PAPER_SIZES),
        ("tflow", tflow.PAPER_SIZES),
        ("vflow", vflow.PAPER_SIZES),
    )
    for section, sizes in sections:
        assert {k: v for k, v in profile[section].items() if k != "train"} == sizes, section
    _, p = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / "paper.yaml")
    for section, sizes in sections:
        merged = getattr(p, section)  # nothing of the CPU scale leaks through the overlay
        assert {k: getattr(merged, k) for k in sizes} == sizes, section


def test_paper_profile_flows_fit_its_vaes() -> None:
    """The overlay once left params.yaml's CPU sketch T-Flow on a T-VAE without the offset
    sketch, which `train-tflow` refuses; and the paper's generation path has no refinement."""
    _, p = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / "paper.yaml")
    assert p.tflow.parametrisation == "velocity" and p.tflow.face_weak_prob is None
    assert p.tflow.parametrisation != "sketch" or p.tvae.offset_sketch
    g = p.generate
    assert (g.count_control, g.vertex_oversample, g.snap, g.close.close_holes) == (
        "flow",
        1,
        False,
        False,
    )


def test_retired_settings_load_at_their_fixed_value_and_fail_by_name_otherwise() -> None:
    """Old params files and checkpoints name settings that are now constants: they load
    while they hold the constant, and any other value is an error that names the setting."""
    old = parse_params({"tvae": {"sketch_k": 4, "sketch_ridge": 0.05},
                        "generate": {"spread_step": 0.5, "spread_neighbours": 6}})  # fmt: skip
    assert old == parse_params({})
    assert "sketch_k" not in old.tvae.model_dump()
    with pytest.raises(ParamsError, match="sketch_k is no longer a setting.*fixes it at 4, got 8"):
        parse_params({"tvae": {"sketch_k": 8}})
    with pytest.raises(ParamsError, match="spread_neighbours is no longer a setting"):
        parse_params({"generate": {"spread_neighbours": 12}})
    with pytest.raises(ParamsError, match="tvae.sketch_sigmaa"):
        parse_params({"tvae": {"sketch_sigmaa": 4.0}})  # a typo is still no retired setting
