"""GL helpers shared by blending and rendering (below both: imports neither).

Which renderer a context is, whether it is a software one, the memory barriers
the GL spec asks for after shader writes, and the framebuffer dance moderngl
needs before releasing ours.
"""

from __future__ import annotations

__all__ = ["SOFTWARE_RENDERERS", "renderer_name", "is_software", "unbind_framebuffer",
           "barrier_after_compute_write", "VERTEX_ATTRIB_ARRAY_BARRIER_BIT", "BUFFER_UPDATE_BARRIER_BIT",
           "SHADER_STORAGE_BARRIER_BIT"]

SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer")

# glMemoryBarrier bits (OpenGL 4.6 core, table 7.4); the same values moderngl exports.
VERTEX_ATTRIB_ARRAY_BARRIER_BIT = 0x00000001
SHADER_STORAGE_BARRIER_BIT = 0x00002000
BUFFER_UPDATE_BARRIER_BIT = 0x00000200


def renderer_name(ctx) -> str:
    """GL_RENDERER of a moderngl context, or 'none' without one."""
    return "none" if ctx is None else str(ctx.info.get("GL_RENDERER", "unknown"))


def is_software(ctx) -> bool:
    """True for llvmpipe, softpipe and the other rasterisers that run on the CPU."""
    name = renderer_name(ctx).lower()
    return any(s in name for s in SOFTWARE_RENDERERS)


def barrier_after_compute_write(ctx) -> None:
    """Make a compute shader's buffer writes visible to what reads the buffer next.

    Shader storage writes are *incoherent* (GL 4.6 §7.13.2): without a barrier a
    later draw may fetch stale vertex attributes and glGetBufferSubData may copy
    stale bytes. The bits name the consumers: vertex attribute fetch (the draw) and
    buffer reads/updates (``--positions`` reading the buffer back).
    """
    ctx.memory_barrier(VERTEX_ATTRIB_ARRAY_BARRIER_BIT | BUFFER_UPDATE_BARRIER_BIT)


def unbind_framebuffer(ctx) -> None:
    """Bind framebuffer 0 before releasing ours: moderngl re-binds the current framebuffer
    after creating the next one, and a deleted one then raises GL_INVALID_OPERATION."""
    (ctx.screen or ctx.detect_framebuffer(0)).use()
