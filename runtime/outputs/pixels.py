"""Pixel helpers for writers: premultiplying straight alpha, padding to even sizes, keys."""

from __future__ import annotations

import sys

import numpy as np


def premultiplied_rgba(frame: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 straight RGBA -> (H, W, 4) premultiplied: colour × alpha, alpha unchanged.

    Exact round(c·a / 255), computed two channels at a time in uint32 lanes
    (t = c·a + 128; (t + (t >> 8)) >> 8): ~7 ms at 1280×720 here, against
    ~11 ms for the same formula on (H, W, 3) uint16 views.
    """
    if sys.byteorder != "little" or not frame.flags.c_contiguous:
        return _premultiplied_slow(frame)
    p = frame.view(np.uint32).reshape(frame.shape[:2])  # R | G << 8 | B << 16 | A << 24
    a = p >> 24
    rb = p & 0x00FF00FF
    rb *= a
    rb += 0x00800080
    t = rb >> 8
    t &= 0x00FF00FF
    rb += t
    rb >>= 8
    rb &= 0x00FF00FF
    g = p >> 8
    g &= 0xFF
    g *= a
    g += 0x80
    np.right_shift(g, 8, out=t)
    g += t
    g >>= 8
    g &= 0xFF
    g <<= 8
    rb |= g
    a <<= 24
    rb |= a
    return rb.view(np.uint8).reshape(frame.shape)


def _premultiplied_slow(frame: np.ndarray) -> np.ndarray:
    out = np.empty_like(frame)
    a = frame[..., 3:4].astype(np.uint16)
    t = frame[..., :3].astype(np.uint16) * a + 128
    out[..., :3] = (t + (t >> 8)) >> 8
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
