"""Per-frame cost of each output writer: ``python -m runtime.outputs.bench [--json]``.

For each URL it writes a moving gradient with an alpha ramp and reports, as
medians/means in milliseconds: ``write_ms`` (what the render thread pays: the
check and the copy into the queue), ``encode_ms`` (the worker's time per frame:
conversion + encoding + muxing), ``throughput_fps`` (frames per second when
frames come as fast as the encoder takes them, block=1) and, for a paced run at
``fps`` with a simulated render load on the calling thread and block=0,
``dropped`` of ``frames``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from . import open_output

URLS = [
    "video://{d}/v_ultrafast.mp4?preset=ultrafast",
    "video://{d}/v_veryfast.mp4?preset=veryfast",
    "video://{d}/v_medium.mp4?preset=medium",
    "keyfill://{d}/k_prores.mov",
    "keyfill://{d}/k_pair.mov?mode=pair",
    "keyfill://{d}/k_qtrle.mov?codec=qtrle",
    "keyfill://{d}/k_png.mov?codec=png",
    "png://{d}/png/",
    "null://",
]


def gradient_frames(width: int, height: int, n: int) -> list[np.ndarray]:
    x = np.linspace(0, 1, width, dtype=np.float32)[None, :]
    y = np.linspace(0, 1, height, dtype=np.float32)[:, None]
    frames = []
    for i in range(n):
        f = np.empty((height, width, 4), np.uint8)
        f[..., 0] = (255 * ((x + i / n) % 1)).astype(np.uint8)
        f[..., 1] = 40 + 180 * y
        f[..., 2] = 128 + 100 * np.sin(6 * x + 3 * y + i / 5)
        f[..., 3] = 255 * x
        frames.append(f)
    return frames


def _render_load(ms: float) -> None:
    """Busy the calling thread for about ``ms`` (stands in for blend + GL + readback)."""
    end = time.perf_counter() + ms / 1000
    a = np.ones(20000, np.float32)
    while time.perf_counter() < end:
        a = a * 1.0001


def measure(url: str, frames: list[np.ndarray], fps: float, load_ms: float) -> dict:
    h, w = frames[0].shape[:2]
    out = open_output(url, width=w, height=h, fps=fps, alpha=True, block=True)
    write_ms = []
    start = time.perf_counter()
    for f in frames:
        t = time.perf_counter()
        out.write(f)
        write_ms.append(1000 * (time.perf_counter() - t))
    out.close()
    wall = time.perf_counter() - start
    row = dict(url=url.split("/")[0] + "//" + url.split("/")[-1], width=w, height=h,
               write_ms=round(statistics.median(write_ms), 2), encode_ms=round(out.encode_ms, 2),
               throughput_fps=round(len(frames) / wall, 1))
    live = open_output(url.replace(".mp4", "_live.mp4").replace(".mov", "_live.mov").replace("/png/", "/png_live/"),
                       width=w, height=h, fps=fps, alpha=True, block=False)
    period = 1 / fps
    next_t = time.perf_counter()
    for f in frames:
        _render_load(load_ms)
        live.write(f)
        next_t += period
        time.sleep(max(0.0, next_t - time.perf_counter()))
    live.close()
    row.update(live_frames=len(frames), live_dropped=live.dropped, live_load_ms=load_ms)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.outputs.bench")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--fps", type=float, default=30)
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--load-ms", type=float, default=10.0, help="simulated render work per live frame")
    ap.add_argument("--only", default="", help="substring filter on the URLs")
    args = ap.parse_args(argv)
    frames = gradient_frames(args.width, args.height, args.frames)
    with tempfile.TemporaryDirectory() as d:
        rows = [measure(u.format(d=d), frames, args.fps, args.load_ms) for u in URLS if args.only in u]
    import os

    print(json.dumps(dict(cpus=os.cpu_count(), fps=args.fps, cases=rows), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
