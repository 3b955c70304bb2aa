"""Where Blender's Python (bpy) is, for the tests that use Blender as a client."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def bpy_python() -> str:
    """The Python with bpy: ``$PADLC_BPY_PYTHON``, else ``.venv-bpy``.  Without it the
    test is skipped -- or fails, where ``PADLC_REQUIRE_BLENDER=1`` (CI) says it must run."""
    env = os.environ.get("PADLC_BPY_PYTHON")
    cands = [Path(env)] if env else [ROOT / ".venv-bpy" / "bin" / "python"]
    for c in cands:
        if c.is_file():
            return str(c)
    msg = ("Blender's bpy is not available: make .venv-bpy with "
           "'python3 -m venv .venv-bpy && .venv-bpy/bin/pip install bpy==5.0.1 \"numpy<2\"' "
           "or set PADLC_BPY_PYTHON")
    if os.environ.get("PADLC_REQUIRE_BLENDER") == "1":
        pytest.fail(msg)
    pytest.skip(msg)
