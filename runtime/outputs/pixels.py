"""Pixel helpers for writers: premultiplying straight alpha, padding to even sizes, keys."""

from __future__ import annotations

import numpy as np


def premultiplied_rgb(frame: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 straight RGBA -> (H, W, 3) uint8 colour × alpha (the fill over black).

    Exact round(c·a / 255) in uint16: t = c·a + 128; (t + (t >> 8)) >> 8.
    """
    a = frame[..., 3:4].astype(np.uint16)
    t = frame[..., :3].astype(np.uint16) * a + 128
    return ((t + (t >> 8)) >> 8).astype(np.uint8)


def premultiplied_rgba(frame: np.ndarray) -> np.ndarray:
    """(H, W, 4) straight RGBA -> (H, W, 4) premultiplied RGBA (alpha unchanged)."""
    out = np.empty_like(frame)
    out[..., :3] = premultiplied_rgb(frame)
    out[..., 3] = frame[..., 3]
    return out


def even_size(width: int, height: int, *, even_width: bool = True, even_height: bool = True) -> tuple[int, int]:
    return width + (width & 1 if even_width else 0), height + (height & 1 if even_height else 0)


def pad_to(pixels: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pad (H, W, C) on the right/bottom to (height, width, C) by repeating the edge pixels."""
    h, w = pixels.shape[:2]
    if (w, h) == (width, height):
        return pixels
    pad = ((0, height - h), (0, width - w)) + ((0, 0),) * (pixels.ndim - 2)
    return np.pad(pixels, pad, mode="edge")
