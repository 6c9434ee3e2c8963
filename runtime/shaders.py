"""GLSL sources, installed as package data (`shaders/`) and loaded by name."""

from __future__ import annotations

import importlib.resources
from functools import lru_cache

from .errors import RenderError


@lru_cache(maxsize=None)
def load_shader(name: str) -> str:
    """The text of ``shaders/NAME`` (e.g. ``blend.comp``)."""
    path = importlib.resources.files("shaders") / name
    if not path.is_file():
        raise RenderError(f"shader {name!r} not found in the installed 'shaders' package")
    return path.read_text(encoding="utf-8")
