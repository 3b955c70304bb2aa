"""Scenes: loading named objects from scene descriptions and mesh files."""

from .catalog import SCENE_SUFFIXES
from .load import object_names

__all__ = ["SCENE_SUFFIXES", "object_names"]
