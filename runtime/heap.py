"""Freed memory kept for the next frame: glibc's heap padded, so a frame's allocations don't fault.

A GL driver allocates and frees the memory of every frame it draws. Mesa's llvmpipe bins a
frame's triangles into a scene of 64 KiB blocks (for the Frog, megabytes of them: every
triangle's plane equations and its varyings' coefficients) and frees them once the frame is
rasterised. glibc gives the top of its heap back to the system whenever more than its trim
threshold (128 KiB, or twice the last large block) lies free there, so when the freed blocks lie
at the top, the next frame's blocks are pages the kernel must map and zero again. Where they lie
depends on what else the process allocates between frames: a frame that starts from a copy of
its background (every opaque frame without anti-aliasing: the studio gradient or a plate, drawn
once) puts them there, 500–1,800 page faults a frame of the Frog on the development machine (a
virtual machine, where a page fault is dearer still), 1,900–2,300 for an 82k-triangle sphere at
640×360; the same frames drawn on a cleared target (key+fill) faulted none, by the heap's layout,
which nothing guarantees. Drawn frame after frame as a show draws them, a 640×360 frame of the
Frog took 20–21 ms unpadded and 12 ms padded, a 1280×720 one 22–26 ms and 17–21 ms
(`bench/heap_pad.py` measures it, with and without, side by side).

`keep_freed_memory()` asks glibc (``mallopt``) to keep `pad` bytes free at the top of each heap
when it trims (M_TOP_PAD) and to serve blocks under `MMAP_THRESHOLD` from the heap rather than
from fresh mappings (M_MMAP_THRESHOLD: a mapping is given back on free, and faults again when
made anew), so the steady show's frames reuse the same pages. The cost is at most `pad` bytes
of memory kept per heap after a peak. It is called where a GL context is made (every process
that draws), once per process; elsewhere than glibc (macOS, musl's stub) it does nothing.
``MIMESYS_HEAP_PAD`` sets the pad in MiB (``0``: leave the allocator as it is); a
``GLIBC_TUNABLES`` that sets ``glibc.malloc.top_pad`` is left to rule.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["PAD_MIB", "MMAP_THRESHOLD", "keep_freed_memory", "heap_pad"]

PAD_MIB = 64                   # the Frog's scene at 2560x1440 faults nothing with it (1080p does with 16)
MMAP_THRESHOLD = 32 << 20      # glibc's own dynamic threshold stops rising here too
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

_applied: int | None = None    # the pad set in this process (bytes), 0: none


def heap_pad() -> int:
    """The pad this process's heap keeps (bytes; 0 where `keep_freed_memory` set none)."""
    return _applied or 0


def keep_freed_memory(pad_mib: int | None = None) -> int:
    """Pad glibc's heap (see the module docstring); returns the pad in bytes (0: not set).

    Once per process: later calls return what the first one set."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = 0
    if pad_mib is None:
        raw = os.environ.get("MIMESYS_HEAP_PAD", "").strip()
        try:
            pad_mib = int(raw) if raw else PAD_MIB
        except ValueError:
            pad_mib = PAD_MIB
    if pad_mib <= 0 or "glibc.malloc.top_pad" in os.environ.get("GLIBC_TUNABLES", ""):
        return 0
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols, the C library's among them (no ldconfig run)
        mallopt = libc.mallopt
        # gnu_get_libc_version exists in glibc alone: musl has a mallopt that does nothing
        libc.gnu_get_libc_version
    except (OSError, AttributeError):
        return 0
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    pad = int(pad_mib) << 20
    if mallopt(_M_TOP_PAD, pad) == 1:
        _applied = pad
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    return _applied
