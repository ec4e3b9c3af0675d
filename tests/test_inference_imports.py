"""`lato2 generate` and `lato2 connect` load no training code.

Inference must not drag in the trainer (DDP, dvclive, checkpoints): it costs every command
start, and an import of training code from the inference path is how a layer cycle begins.
Each check runs in a fresh interpreter, since this test session has long imported
`lato2.train`. The commands are run for real, as far as their first error (a condition or
vertex file that does not exist), so the modules their bodies import are loaded too.
"""

from __future__ import annotations

from pathlib import Path

from imports import ROOT, loaded_modules


def _train_modules(code: str) -> list[str]:
    """The ``lato2.train*`` modules loaded after running ``code`` in a fresh interpreter."""
    return loaded_modules(code, "lato2.train")


def _command(argv: list[str], error: str) -> str:
    """Code that runs ``lato2 <argv>`` and checks that it stopped at ``error``."""
    return (
        "from typer.testing import CliRunner\n"
        "from pipeline.cli import app\n"
        f"r = CliRunner().invoke(app, {argv!r})\n"
        f"assert r.exit_code != 0 and {error!r} in r.output, r.output\n"
    )


def test_generation_entry_point_imports_no_training_code() -> None:
    assert _train_modules("import lato2.generate.files, lato2.vflow.sample") == []


def test_connect_entry_point_imports_no_training_code() -> None:
    assert _train_modules("import lato2.tflow.connect") == []


def test_generate_and_connect_commands_load_no_training_code(tmp_path: Path) -> None:
    params = str(ROOT / "params.yaml")
    gen = ["generate", "--condition", str(tmp_path / "none.ply"), "--num-vertices", "50"]
    gen += ["--out", str(tmp_path / "out.obj"), "--models", str(tmp_path), "--params", params]
    assert _train_modules(_command(gen, "no such file")) == []
    con = ["connect", "--vertices", str(tmp_path / "none.ply"), "--out", str(tmp_path / "o.obj")]
    con += ["--tflow", str(tmp_path), "--tvae", str(tmp_path), "--params", params]
    assert _train_modules(_command(con, "none.ply")) == []


def test_the_check_sees_training_code() -> None:
    """The training stage does import the trainer, so an empty list above means something."""
    assert "lato2.train.stage_fit" in _train_modules("import lato2.vflow.stage")
