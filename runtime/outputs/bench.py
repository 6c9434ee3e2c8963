"""Per-frame cost of each output writer: ``python -m runtime.outputs.bench [--json]``.

For each URL it writes a moving gradient with an alpha ramp, twice:

1. as fast as the encoder takes frames (block=1): ``encode_ms``, the worker's
   mean time per frame in ``_encode`` (conversion + encode call + mux; frame-
   threaded encoders do part of their work outside it), and ``throughput_fps``
   (frames / wall time including the final flush) — offline render speed —
   and ``cpu_ms``, the CPU time of all threads per frame (the cost that does
   not depend on what else the machine runs; ≤ 2 × 33 ms fits 30 fps on 2 cores
   only if the renderer leaves room);
2. paced at ``fps`` with a simulated render load on the calling thread and
   block=0, as in a live show: ``write_ms`` (median time the render thread
   spends in write(): the check and the copy into the queue) and
   ``live_dropped`` of ``live_frames``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import numpy as np

from . import open_output

# (url, alpha): alpha=True makes video composite over black (premultiply) and png keep RGBA
URLS = [
    ("video://{d}/v_ultrafast.mp4?preset=ultrafast", False),
    ("video://{d}/v_veryfast.mp4?preset=veryfast", False),
    ("video://{d}/v_veryfast_a.mp4?preset=veryfast", True),
    ("video://{d}/v_medium.mp4?preset=medium", False),
    ("keyfill://{d}/k_prores.mov", True),
    ("keyfill://{d}/k_pair.mov?mode=pair", True),
    ("keyfill://{d}/k_qtrle.mov?codec=qtrle", True),
    ("keyfill://{d}/k_png.mov?codec=png", True),
    ("png://{d}/png/", True),
    ("null://", False),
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


def measure(url: str, alpha: bool, frames: list[np.ndarray], fps: float, load_ms: float) -> dict:
    h, w = frames[0].shape[:2]
    out = open_output(url, width=w, height=h, fps=fps, alpha=alpha, block=True)
    start, cpu = time.perf_counter(), time.process_time()
    for f in frames:
        out.write(f)
    out.close()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    row = dict(url=url.split("/")[0] + "//" + url.split("/")[-1], alpha=alpha, width=w, height=h,
               encode_ms=round(out.encode_ms, 2), cpu_ms=round(1000 * cpu / len(frames), 2),
               throughput_fps=round(len(frames) / wall, 1))
    live = open_output(url.replace(".mp4", "_live.mp4").replace(".mov", "_live.mov").replace("/png/", "/png_live/"),
                       width=w, height=h, fps=fps, alpha=alpha, block=False)
    period = 1 / fps
    next_t = time.perf_counter()
    write_ms = []
    for f in frames:
        _render_load(load_ms)
        t = time.perf_counter()
        live.write(f)
        write_ms.append(1000 * (time.perf_counter() - t))
        next_t += period
        time.sleep(max(0.0, next_t - time.perf_counter()))
    live.close()
    row.update(write_ms=round(statistics.median(write_ms), 2), live_frames=len(frames), live_dropped=live.dropped,
               live_load_ms=load_ms)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.outputs.bench")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--fps", type=float, default=30)
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--load-ms", type=float, default=10.0, help="simulated render work per live frame")
    ap.add_argument("--only", default="", help="substring filter on the URLs")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    frames = gradient_frames(args.width, args.height, args.frames)
    with tempfile.TemporaryDirectory() as d:
        rows = [measure(u.format(d=d), a, frames, args.fps, args.load_ms) for u, a in URLS if args.only in u]
    import os

    if args.json:
        print(json.dumps(dict(cpus=os.cpu_count(), fps=args.fps, cases=rows), indent=1))
    else:
        keys = ["url", "alpha", "write_ms", "encode_ms", "cpu_ms", "throughput_fps", "live_dropped"]
        print(f"{args.width}x{args.height} @ {args.fps} fps, {os.cpu_count()} CPUs, live load {args.load_ms} ms")
        for r in rows:
            print("  ".join(f"{k}={r[k]}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
