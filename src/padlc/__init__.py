"""padlc: compile a story's path description (PADL) into planned paths (PCAL) and animation.

The public API is the pipeline (:mod:`padlc.pipeline`) and the types it passes
between stages; everything else is internal and may change between versions.
The names are loaded on first use (PEP 562), so ``padlc --version`` and a
command that never renders do not pay for importing the render stage.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import DEFAULT, Config
    from .errors import Diagnostic, PadlcError
    from .pcal import Document
    from .pipeline import (
        Planned,
        Rendering,
        StoryScene,
        compile_story,
        measure_rendering,
        read_plan,
        read_story,
        render_document,
        story_scene,
        write_plan,
    )
    from .plan import Plan

_WHERE = {"DEFAULT": "config", "Config": "config", "Diagnostic": "errors",
          "PadlcError": "errors", "Document": "pcal", "Plan": "plan",
          **{n: "pipeline" for n in ("Planned", "Rendering", "StoryScene", "compile_story",
                                     "measure_rendering", "read_plan", "read_story",
                                     "render_document", "story_scene", "write_plan")}}

__all__ = ["DEFAULT", "Config", "Diagnostic", "Document", "PadlcError", "Plan", "Planned",
           "Rendering", "StoryScene", "compile_story", "measure_rendering", "read_plan",
           "read_story", "render_document", "story_scene", "write_plan"]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'padlc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
