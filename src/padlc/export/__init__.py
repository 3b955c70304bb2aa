"""Export: a rendered shot as one glTF 2.0 file (:mod:`padlc.export.gltf`) or one USD
stage (:mod:`padlc.export.usd`), the scene's meshes with every subject as a skinned,
animated character.

Each writer is imported when first asked for (``padlc.export.write_gltf``,
``padlc.export.write_usd``): USD needs usd-core, which glTF export does not, and
neither is loaded by a render to BVH that only asks :mod:`padlc.export.scaling`
whether the shot has a ``scale`` the BVH cannot show."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .gltf import GLTF_SUFFIXES, build_gltf, write_gltf
    from .usd import USD_SUFFIXES, build_usd, require_usd, write_usd

__all__ = ["GLTF_SUFFIXES", "USD_SUFFIXES", "build_gltf", "build_usd", "require_usd",
           "write_gltf", "write_usd"]

_GLTF_NAMES = ("GLTF_SUFFIXES", "build_gltf", "write_gltf")
_USD_NAMES = ("USD_SUFFIXES", "build_usd", "require_usd", "write_usd")


def __getattr__(name: str) -> Any:
    if name in _GLTF_NAMES:
        from . import gltf
        return getattr(gltf, name)
    if name in _USD_NAMES:
        from . import usd
        return getattr(usd, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
