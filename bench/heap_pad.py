"""What a padded heap (`runtime.heap`) saves a show's frames: with and without it, side by side.

    python bench/heap_pad.py [--sizes 640x360 1280x720] [--rounds 4] [--frames 60] [--json]

Each measurement is a fresh process (the allocator's settings are the process's), alternately
with ``MIMESYS_HEAP_PAD=0`` (glibc as it is) and with the default pad, `--rounds` times per size.
A process draws the Frog as a show does, frame after frame on one context:

* ``frame_ms``: the blend (the show's default backend) + render + read back through the
  renderer's reader, with new weights every frame;
* ``render_ms``: render + read back alone (the same weights);
* ``floor_ms``: the floor (`runtime.render.floor`), the same triangles drawn bare and read back;
* ``faults_per_frame``: minor page faults a frame (`getrusage`), for each of the three.

Printed: the medians over rounds of each process's medians, each figure's ratio with/without
the pad, and the frame's ratio to its floor in each. Time figures are wall-clock on whatever
else the machine runs (quote the ratios); the fault counts are the machine-independent part.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(size: tuple[int, int], frames: int) -> dict:
    import resource
    import time

    import numpy as np

    sys.path.insert(0, str(ROOT))
    from runtime.blend import Blender
    from runtime.heap import heap_pad
    from runtime.render import HeadlessContext, Renderer
    from runtime.render.floor import Floor
    from runtime.rig import load_rig

    rig = load_rig("frog")
    hc = HeadlessContext(size)
    ctx = hc.ctx
    blender = Blender(rig.mesh, rig.library, ctx=ctx)
    weights = np.random.default_rng(0).uniform(0, 0.6, (64, len(rig.library.names))).astype(np.float32)
    renderer = Renderer(ctx, rig.mesh, blender.vertex_buffer, size=size, top_first=True, samples=0, supersample=1)
    reader = renderer.reader()
    floor = Floor(ctx, blender.vertex_buffer, renderer.index_buffer, renderer.size, renderer.camera,
                  cull=renderer.cull)

    def frame(i):
        blender.update(weights[i % len(weights)])
        reader.submit(renderer.render(), i)
        reader.flush()

    def render(i):
        reader.submit(renderer.render(), i)
        reader.flush()

    def faults():
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

    for i in range(8):  # warm: kernels compiled, the pool's pictures and the driver's memory made
        frame(i)
        floor.frame()
    out = {"heap_pad_bytes": heap_pad(), "blend_backend": blender.backend}
    for name, fn in (("frame", frame), ("render", render), ("floor", lambda i: floor.frame())):
        times = []
        f0 = faults()
        for i in range(frames):
            t0 = time.perf_counter()
            fn(i)
            times.append(time.perf_counter() - t0)
        out[f"{name}_ms"] = round(float(np.median(times)) * 1e3, 3)
        out[f"{name}_faults_per_frame"] = round((faults() - f0) / frames, 2)
    reader.release()
    floor.release()
    renderer.release()
    blender.release()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["640x360", "1280x720"])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        w, h = (int(v) for v in args.child.split("x"))
        print(json.dumps(child((w, h), args.frames)))
        return 0
    import numpy as np

    result = {"frames": args.frames, "rounds": args.rounds, "sizes": {}}
    keys = [f"{k}_{m}" for k in ("frame", "render", "floor") for m in ("ms", "faults_per_frame")]
    for size in args.sizes:
        runs = {"off": [], "on": []}
        for _ in range(args.rounds):
            for mode in ("off", "on"):
                env = dict(os.environ)
                env.pop("MIMESYS_HEAP_PAD", None)
                if mode == "off":
                    env["MIMESYS_HEAP_PAD"] = "0"
                got = subprocess.run([sys.executable, __file__, "--child", size, "--frames", str(args.frames)],
                                     env=env, capture_output=True, text=True, check=True)
                runs[mode].append(json.loads(got.stdout.strip().splitlines()[-1]))
        row = {}
        for mode, rs in runs.items():
            row[mode] = {k: round(float(np.median([r[k] for r in rs])), 3) for k in keys}
            row[mode]["heap_pad_bytes"] = rs[0]["heap_pad_bytes"]
            row[mode]["frame_ratio_to_floor"] = round(row[mode]["render_ms"] / row[mode]["floor_ms"], 3)
        row["on_over_off"] = {k: round(row["on"][k] / row["off"][k], 3) for k in ("frame_ms", "render_ms", "floor_ms")}
        result["sizes"][size] = row
        if not args.json:
            for mode in ("off", "on"):
                r = row[mode]
                print(f"{size:>9} pad {mode:>3}: frame {r['frame_ms']:6.2f} ms ({r['frame_faults_per_frame']:7.1f} faults)"
                      f"  render {r['render_ms']:6.2f} ms ({r['render_faults_per_frame']:7.1f})"
                      f"  floor {r['floor_ms']:6.2f} ms ({r['floor_faults_per_frame']:6.1f})"
                      f"  render/floor {r['frame_ratio_to_floor']:.3f}")
            print(f"{'':>9} on/off: " + ", ".join(f"{k} {v:.3f}" for k, v in row["on_over_off"].items()))
    if args.json:
        print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
