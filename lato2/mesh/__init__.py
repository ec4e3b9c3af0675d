"""Meshes: the PolyMesh container, readers/writers, pymeshlab cleanup and the ingest stage.

Cleanup and ingest import pymeshlab, so they are loaded on first use: modules that only need
PolyMesh or the OBJ reader stay quick to import.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from lato2.mesh.errors import DegenerateMeshError
from lato2.mesh.io import load_mesh
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import MeshFormatError, load_obj, save_obj
from lato2.mesh.polymesh import PolyMesh

_LAZY = {
    "clean_mesh": "lato2.mesh.clean",
    "CleanupError": "lato2.mesh.clean",
    "ingest_folder": "lato2.mesh.ingest",
    "merge_shards": "lato2.mesh.ingest",
    "IngestError": "lato2.mesh.ingest",
}

__all__ = [
    "CleanupError",
    "DegenerateMeshError",
    "IngestError",
    "MeshFormatError",
    "PolyMesh",
    "clean_mesh",
    "ingest_folder",
    "load_mesh",
    "load_obj",
    "merge_shards",
    "normalize",
    "save_obj",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lato2.mesh' has no attribute {name!r}")
