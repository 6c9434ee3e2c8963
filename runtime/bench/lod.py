"""`mimesys bench lod`: a rig's frame (blend + render + finish) with each level of detail, side by side.

For each of ``--lod 0`` (the full mesh: the obvious alternative), 1 and 2 in one run, on one headless
context at `size` (default 1280×720, the renderer's default anti-aliasing): the drawn mesh's vertices
and triangles, ``frame_ms`` (median of the blend with the auto backend, the render and ``finish``, the
levels interleaved frame by frame so a noisy machine's drift hits them alike), ``fps`` = 1000 /
``frame_ms`` and ``speedup`` against level 0, plus what building the level cost (``build_s``). The
weights are the rig's demo timeline's, one frame per 1/30 s.
"""

from __future__ import annotations

import json
import statistics
import time


def run(rig_name: str = "frog", size=(1280, 720), frames: int = 60, levels=(0, 1, 2)) -> dict:
    from ..blend import Blender
    from ..lod import build_lod
    from ..render import HeadlessContext, Renderer
    from ..rig import load_rig
    from ..timeline import read_timeline

    rig = load_rig(rig_name)
    mesh, library = rig.mesh, rig.library
    tl = read_timeline(rig.file("timeline") or rig.directory / "demo.csv")
    weights = [tl.weight_vector(min(i / 30.0, tl.duration), library) for i in range(frames)]
    hc = HeadlessContext(size)
    sides = {}
    try:
        for level in levels:
            t0 = time.perf_counter()
            drawn, lib = mesh, library
            if level:
                lod = build_lod(mesh, library, level)
                drawn, lib = lod.mesh, lod.library
            build = time.perf_counter() - t0
            blender = Blender(drawn, lib, ctx=hc.ctx)
            renderer = Renderer(hc.ctx, drawn, blender.vertex_buffer, size=size)
            sides[level] = {"blender": blender, "renderer": renderer, "times": [],
                            "row": {"vertices": drawn.n_vertices, "triangles": drawn.n_faces,
                                    "build_s": round(build, 2), "blend": blender.describe(),
                                    "aa": renderer.aa}}
        for i in range(-3, frames):  # 3 warm-up frames each
            for level, s in sides.items():
                w = weights[max(i, 0)]
                t0 = time.perf_counter()
                s["blender"].update(w)
                s["renderer"].render()
                hc.ctx.finish()
                if i >= 0:
                    s["times"].append((time.perf_counter() - t0) * 1e3)
        out = {"benchmark": "level of detail: blend + render + finish per frame", "rig": rig.name,
               "size": f"{size[0]}x{size[1]}", "frames": frames, "renderer": str(hc.ctx.info.get("GL_RENDERER")),
               "levels": {}}
        base = None
        for level, s in sides.items():
            ms = statistics.median(s["times"])
            base = ms if level == 0 else base
            out["levels"][str(level)] = {**s["row"], "frame_ms": round(ms, 2), "fps": round(1000.0 / ms, 1),
                                         "speedup": round(base / ms, 2) if base else None}
        return out
    finally:
        for s in sides.values():
            s["renderer"].release()
            s["blender"].release()
        hc.release()


def register(bench_sub) -> None:
    p = bench_sub.add_parser("lod", help="a rig's frame time with each level of detail (--lod 0, 1, 2)")
    p.add_argument("--rig", default="frog")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from ..commands import _size

    res = run(args.rig, size=_size(args.size), frames=args.frames)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for level, row in res["levels"].items():
            print(f"--lod {level}: {row['vertices']} vertices, {row['triangles']} triangles, "
                  f"{row['frame_ms']} ms a frame = {row['fps']} fps (x{row['speedup']}), blend {row['blend']}")
    return 0


__all__ = ["run", "register"]
