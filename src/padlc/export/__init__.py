"""Export: a rendered shot as one glTF 2.0 file (:mod:`padlc.export.gltf`), the scene's
meshes with every subject as a skinned, animated character."""

from __future__ import annotations

from .gltf import GLTF_SUFFIXES, build_gltf, write_gltf

__all__ = ["GLTF_SUFFIXES", "build_gltf", "write_gltf"]
