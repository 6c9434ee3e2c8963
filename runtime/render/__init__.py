"""Rendering: headless and window contexts, an orbit camera, a toon renderer, async readback."""

from .camera import Camera
from .context import HeadlessContext, WindowContext, create_context, display_available
from .renderer import FrameReader, Renderer

__all__ = ["Camera", "HeadlessContext", "WindowContext", "create_context", "display_available",
           "FrameReader", "Renderer"]
