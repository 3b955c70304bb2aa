"""Export: a rendered shot as one glTF 2.0 file (:mod:`padlc.export.gltf`) or one USD
stage (:mod:`padlc.export.usd`), the scene's meshes with every subject as a skinned,
animated character.

The USD writer is imported when first asked for (``padlc.export.write_usd``): it needs
usd-core, which glTF export does not."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .gltf import GLTF_SUFFIXES, build_gltf, write_gltf

if TYPE_CHECKING:
    from .usd import USD_SUFFIXES, build_usd, require_usd, write_usd

__all__ = ["GLTF_SUFFIXES", "USD_SUFFIXES", "build_gltf", "build_usd", "require_usd",
           "write_gltf", "write_usd"]

_USD_NAMES = ("USD_SUFFIXES", "build_usd", "require_usd", "write_usd")


def __getattr__(name: str) -> Any:
    if name in _USD_NAMES:
        from . import usd
        return getattr(usd, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
