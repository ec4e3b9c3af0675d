"""Topology: T-VAE training pairs and decoding (``candidates``, ``pairs``, ``knn``) and face
recovery, edges -> consistently wound polygon faces (``recover_faces``)."""

from lato2.topology.faces import recover_faces, recover_mesh, write_recovered

__all__ = ["recover_faces", "recover_mesh", "write_recovered"]
