"""Generation's closing loads nothing of editing.

The hole closing is geometry (`lato2.topology.repair`, `fans`, `flips`), below both of its
users. When it lived in `lato2.edit.merge`, `lato2.generate.refine` dragged in the editing
application and, through it, `lato2.tflow.connect`: about a hundred modules for a mesh
repair. The runtime check runs in a fresh interpreter (this test session has long imported
`lato2.edit`); the static one also sees imports inside functions.
"""

from __future__ import annotations

from imports import closure, loaded_modules


def _edit(modules: list[str] | set[str]) -> list[str]:
    return sorted(m for m in modules if m == "lato2.edit" or m.startswith("lato2.edit."))


def test_refine_loads_no_editing_module() -> None:
    assert _edit(loaded_modules("import lato2.generate.refine")) == []
    assert _edit(closure("lato2.generate.refine")) == []


def test_the_closing_loads_no_model_code() -> None:
    """The topology layer's repair needs neither a flow nor a VAE."""
    for name in ("lato2.topology.repair", "lato2.topology.fans", "lato2.topology.flips"):
        mods = closure(name)
        assert not [m for m in mods if m.split(".")[1:2] in (["tflow"], ["tvae"], ["edit"])], name


def test_the_check_sees_editing_modules() -> None:
    """Editing does load itself, so an empty list above means something."""
    assert "lato2.edit.merge" in _edit(loaded_modules("import lato2.edit.merge"))
