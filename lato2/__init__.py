"""lato2: factorized mesh generation (vertex flow, then topology flow). See ARCHITECTURE.md."""

__version__ = "0.1.0"
