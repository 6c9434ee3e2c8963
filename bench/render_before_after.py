"""The Frog's frame in two trees of Mimesys side by side (e.g. before and after a change), with
each frame's floor, in one run: one long-lived worker process per tree, asked in turn.

    python bench/render_before_after.py --before /tmp/old-tree [--after .] \\
        [--configs 1280:720:live,1280:720:off,640:360:off,1280:720:ss2] [--rounds 8] [--frames 5] [--png DIR]

A config is WIDTH:HEIGHT:AA[:LOD] with AA one of live (what a show picks: `auto_aa(live=True)`, or the
tree's Renderer default where it has none), off, ss2, msaa4, and LOD a level of detail (`runtime.lod`;
0, the full mesh, by default; `perform --lod auto` picks 1 for the Frog on llvmpipe). A frame is
render() + read-back through the renderer's reader, as a show reads it (top row first where the tree can, as a show
without a window draws); beside it, in the same worker, the floor (`runtime.render.floor`, this
tree's, also used for a tree that has none) of the triangles the renderer draws, in its order
(`Renderer.faces` where it has one, the mesh's otherwise). Rounds alternate which tree goes first. Prints a
markdown table and one JSON line. Make the old tree with e.g.
``git archive HEAD~3 | tar -x -C /tmp/old-tree``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent

WORKER = r'''
import importlib.util, inspect, json, sys, time
import numpy as np
try:
    from runtime.render.floor import Floor
except ImportError:  # an older tree: the floor of the tree running the comparison
    spec = importlib.util.spec_from_file_location("runtime.render.floor", sys.argv[1])
    mod = importlib.util.module_from_spec(spec); sys.modules[spec.name] = mod; spec.loader.exec_module(mod)
    Floor = mod.Floor
from runtime.blend import Blender
from runtime.render import HeadlessContext, Renderer
from runtime.rig import load_rig
rig = load_rig("frog")
hc = HeadlessContext((1280, 720)); ctx = hc.ctx
meshes = {}
def mesh_of(level):
    if level not in meshes:
        if level == 0:
            mesh, library = rig.mesh, rig.library
        else:
            from runtime.lod import build_lod
            lod = build_lod(rig.mesh, rig.library, level)
            mesh, library = lod.mesh, lod.library
        bl = Blender(mesh, library, ctx=ctx); bl.update(np.zeros(len(library)))
        meshes[level] = (mesh, bl)
    return meshes[level]
try:
    from runtime.render.renderer import auto_aa
    live = dict(zip(("samples", "supersample"), auto_aa(ctx, live=True)))
except ImportError:
    live = {}
top = {"top_first": True} if "top_first" in inspect.signature(Renderer).parameters else {}
made = {}
def get(cfg):
    if cfg not in made:
        w, h, aa, *level = cfg.split(":")
        mesh, bl = mesh_of(int(level[0]) if level else 0)
        kw = {"live": live, "off": {"supersample": 1.0}, "ss2": {"supersample": 2.0}, "msaa4": {"samples": 4}}[aa]
        r = Renderer(ctx, mesh, bl.vertex_buffer, size=(int(w), int(h)), **kw, **top)
        drawn = getattr(r, "faces", mesh.faces)  # the triangles in the renderer's own order
        made[cfg] = (r, r.reader(), Floor(ctx, bl.vertex_buffer, drawn, r.size, r.camera, cull=r.cull))
    return made[cfg]
print(json.dumps("ready"), flush=True)
for line in sys.stdin:
    cmd = line.split()
    r, rd, fl = get(cmd[1])
    if cmd[0] == "png":
        from PIL import Image
        rd.submit(r.render(), 0); (_, img), = rd.flush()
        Image.fromarray(img).save(cmd[2]); print(json.dumps("ok"), flush=True)
        continue
    out = {"frame": [], "floor": [], "aa": r.aa}
    for i in range(int(cmd[2])):
        t0 = time.perf_counter(); rd.submit(r.render(), i); rd.flush(); t1 = time.perf_counter()
        fl.frame(); t2 = time.perf_counter()
        out["frame"].append(t1 - t0); out["floor"].append(t2 - t1)
    print(json.dumps(out), flush=True)
'''


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, type=Path)
    ap.add_argument("--after", default=HERE, type=Path)
    ap.add_argument("--configs", default="1280:720:live,1280:720:off,640:360:off,1280:720:ss2,640:360:ss2")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--png", type=Path, help="write each tree's first config frame here (before.png, after.png)")
    args = ap.parse_args()
    floor_py = str(HERE / "runtime" / "render" / "floor.py")
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    procs = {k: subprocess.Popen([sys.executable, "-c", WORKER, floor_py], cwd=t, env={**os.environ, "PYTHONPATH": str(t)},
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for k, t in trees.items()}

    def ask(k, line):
        procs[k].stdin.write(line + "\n")
        procs[k].stdin.flush()
        return json.loads(procs[k].stdout.readline())

    for k in procs:
        assert ask_ready(procs[k]) == "ready"
    cfgs = args.configs.split(",")
    if args.png:
        args.png.mkdir(parents=True, exist_ok=True)
        for k in procs:
            ask(k, f"png {cfgs[0]} {args.png / (k + '.png')}")
    times = {(k, c): {"frame": [], "floor": []} for k in procs for c in cfgs}
    aa = {(k, c): ask(k, f"run {c} 2")["aa"] for c in cfgs for k in procs}  # warm-up, and what AA it is
    for r in range(args.rounds):
        for c in cfgs:
            for k in (list(procs) if r % 2 == 0 else list(procs)[::-1]):
                got = ask(k, f"run {c} {args.frames}")
                for m in ("frame", "floor"):
                    times[(k, c)][m] += got[m]
    for p in procs.values():
        p.stdin.close()
        p.wait()
    load = open("/proc/loadavg").read().split()[:3] if os.path.exists("/proc/loadavg") else None
    rows = []
    print(f"load average {load}; {args.rounds}x{args.frames} frames a cell; medians in ms")
    print("| config | before AA | frame | floor | ratio | after AA | frame | floor | ratio | after/before |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in cfgs:
        row = {"config": c}
        cells = []
        for k in procs:
            fr, fl = (float(np.median(times[(k, c)][m]) * 1e3) for m in ("frame", "floor"))
            row[k] = {"aa": aa[(k, c)], "frame_ms": round(fr, 2), "floor_ms": round(fl, 2), "ratio_to_floor": round(fr / fl, 3)}
            cells += [aa[(k, c)].split(" (")[0], f"{fr:.1f}", f"{fl:.1f}", f"{fr / fl:.2f}"]
        print("| " + " | ".join([c, *cells, f"{row['after']['frame_ms'] / row['before']['frame_ms']:.2f}"]) + " |")
        rows.append(row)
    print(json.dumps({"load": load, "rows": rows}))
    return 0


def ask_ready(proc) -> str:
    return json.loads(proc.stdout.readline())


if __name__ == "__main__":
    sys.exit(main())
