"""``mimesys bench studio``: how fast a generation is ready, and how fast the window draws.

``generation_ms`` is what a click on random / mutate / mate costs until the grid shows
the new descendants: the operator, the session commit, the material function for each
descendant, their shapes (positions and recomputed normals) and one rendered thumbnail
each (at weight 1, the frame the grid shows first: a draft, one pass at tile size without
anti-aliasing, which the anti-aliased still replaces in the UI frames that follow; on a
renderer without anti-aliasing the still itself), up to ``ctx.finish()``, offscreen
(EGL) with the studio's own classes. Beside it, side by side on the same genomes:

- ``material_ms``: the material function alone (``Material.motions`` of the descendants);
- ``blender_generation_ms``: the obvious alternative for the thumbnails — one runtime
  ``Blender`` per descendant (its pack, rings and per-frame normals) and an uncull draw;
- ``generation_cpu_ms``: the CPU time the process spent on it (all its threads, llvmpipe's
  included): on a busy machine the wall time waits for the cores, this does not;
- ``flipbook_fill_ms``: rendering the rest of the thumbnails' flipbooks, the anti-aliased
  stills first (done a few per UI frame after the generation, so it does not delay it);
- ``thumbnails_full_draw_ms``: the same grids' thumbnails drawn the old way, every visible
  face of each tile (``Thumbnails(static=False)``), where the studio draws a line's static
  part once per camera and only each tile's moving region over it;
- ``floor_ms``: the bare floor — nine draws of a minimal shader (position only, one colour,
  no anti-aliasing) of the same triangles each tile shows, at tile size, each uploaded and
  read back; ``ratio_to_floor`` is ``generation_ms`` over it (p50s).

``ui_frame_ms`` is measured in the real window (imgui-bundle's runner, under $DISPLAY or
a private Xvfb): the studio plays a script (random, wait until every flipbook is
rendered, then ``--ui-seconds`` of thumbnails and the 3D view playing) and reports the
frame intervals of that last part; ``ui_frame_ms_filling`` are the frames while the
flipbooks were still being rendered. ``bare_imgui_frame_ms`` is what the UI toolkit alone
costs here: a bare imgui frame (one empty window over the whole framebuffer) in the same
window, blocks of `BARE_BLOCK` frames of it in turn with blocks of the studio's, so that both
are timed under the same load (this machine is shared: a bare window timed in its own
process before or after the studio met another load, and the ratio swung 0.8–1.8 on the same
code); ``ui_ratio_to_bare`` is the one p50 over the other (target ≤ 1.2).
``bare_imgui_window_frame_ms`` is the old floor, an empty imgui-bundle window in its own process
at the same size on the same display (and the studio's multisampling, `app.ui_samples`), timed just
before and just after the studio, and
``ui_ratio_to_bare_window`` the ratio to it. ``ui_gui_ms`` is the part of the studio's playing
frames spent in its own code (panels, thumbnails, the 3D view's GL calls), the rest being
imgui's drawing and the swap.

Any rig: a rig (or a bare mesh) whose rig.toml has no line that traces is measured on a
line across the front of its largest piece, traced in a temporary copy of the rig (the
rig's own files are not touched); the result has the same keys on every rig (`KEYS`).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["register_bench", "bench_studio", "KEYS"]

KEYS = ("rig", "vertices", "faces", "line", "support", "cells", "thumbnail_px", "thumbnail_aa", "renderer",
        "generations", "generation_ms", "target_generation_ms", "generation_cpu_ms", "generation_breakdown_ms_p50",
        "floor_ms", "ratio_to_floor", "thumbnails_full_draw_ms", "material_ms", "blender_generation_ms",
        "flipbook_fill_ms", "flipbook_frames", "faces_drawn_mean", "pieces", "bench_line", "ui_frame_ms",
        "ui_fps_p50", "ui_gui_ms", "ui_frame_ms_filling", "bare_imgui_frame_ms", "ui_ratio_to_bare",
        "bare_imgui_window_frame_ms", "ui_ratio_to_bare_window", "window_px",
        "target_ui_fps", "ui_skipped", "load_avg_1min", "cpus")


def register_bench(bench_subparsers) -> None:
    p = bench_subparsers.add_parser("studio", help="studio: generation (material + normals + thumbnails) and UI frame times")
    p.add_argument("rig", nargs="?", default="frog", help="rig (default: the Frog)")
    p.add_argument("--line", metavar="NAME", help="the line (default: the rig's first line that traces)")
    p.add_argument("--generations", type=int, default=24, help="generations to time (default 24)")
    p.add_argument("--ui-seconds", type=float, default=4.0, help="seconds of UI frames to time (0: skip the window)")
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.set_defaults(func=_main)


def _stats(values) -> dict:
    v = np.asarray(values, np.float64)
    if v.size == 0:
        return {"p50": None, "p99": None, "n": 0}
    return {"p50": round(float(np.percentile(v, 50)), 2), "p99": round(float(np.percentile(v, 99)), 2), "n": int(v.size)}


def _main(args) -> int:
    result = bench_studio(args.rig, args.line, generations=args.generations, ui_seconds=args.ui_seconds)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>28}: {value}")
    return 0


def _front_line(rig) -> list[int]:
    """Three anchors across the front (+z) of the rig's largest piece, left to right."""
    from .pick import pieces

    mesh = rig.mesh
    v = mesh.vertices.astype(np.float64)
    ids = np.flatnonzero(pieces(mesh) == 0)
    lo, hi = v[ids].min(0), v[ids].max(0)
    c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    out = []
    for fx in (-0.3, 0.0, 0.3):
        p = np.array([c[0] + fx * half[0], c[1], hi[2]])
        out.append(int(ids[np.argmin(np.linalg.norm(v[ids] - p, axis=1))]))
    return out


def bench_rig(rig_spec: str, line: str | None, tmp: Path) -> tuple[str, str, bool]:
    """(rig to measure, line, whether the line was made for the bench): the rig itself with its line
    (or its first line that traces); a rig without one: a copy in `tmp` with a line across its front."""
    from ..errors import EvolutionError
    from ..lines import line_from_rig
    from . import open_rig
    from .rigedit import save_line

    rig = open_rig(rig_spec)
    names = [line] if line else list(rig.lines)
    for name in names:
        try:
            line_from_rig(rig, name)
            return rig_spec, name, False
        except EvolutionError:
            if line:
                raise
    copy = tmp / "rig"
    copy.mkdir()
    (copy / "rig.toml").write_text(f'name = "{rig.name}"\nmesh = "{rig.mesh_path.name}"\n', encoding="utf-8")
    shutil.copy2(rig.mesh_path, copy / rig.mesh_path.name)
    from runtime.rig import load_rig

    made = load_rig(copy)
    save_line(made, "bench_line", _front_line(made), False)
    return str(copy), "bench_line", True


def _generations(rig_spec: str, line: str, n: int) -> dict:
    from runtime.blend import Blender
    from runtime.motion import Library
    from runtime.render import HeadlessContext, Renderer

    from ..material import single_threaded_blas
    from ..session import Session
    from . import open_rig
    from .model import Studio, session_meta
    from .pick import pieces
    from .views import Thumbnails

    rig = open_rig(rig_spec)
    tmp = tempfile.mkdtemp(prefix="mimesys-bench-studio-")
    session = Session(tmp, meta=session_meta(rig))
    try:
        studio = Studio(rig, session)
        studio.set_line(line)
        work = studio.work()

        def entries():
            grid = studio.grid()
            return [(i, m, studio.shapes_of(m), work.lines) for i, m in zip(grid, studio.motions(grid))]

        def material_alone(genomes):
            return studio.spaces.motions(work, genomes, ["m"] * len(genomes), [None] * len(genomes))

        hc = HeadlessContext((64, 64))
        ctx = hc.ctx
        thumbs = Thumbnails(ctx, rig.mesh)
        # warm-up: compiled kernels, the grid's camera and culler, the GL pipeline
        studio.random()
        thumbs.set_grid(entries())
        thumbs.prime()
        ctx.finish()
        total, parts, material, genomes_of = [], {"operator_ms": [], "commit_ms": [], "material_ms": [],
                                                   "thumbnails_ms": []}, [], []
        fills, cpu, grids = [], [], []
        for g in range(n):
            op = ("random", "mutate", "mate")[g % 3]
            grid = studio.grid()
            if op == "mutate":
                studio.select(grid[g % len(grid)])
            elif op == "mate":
                studio.select(grid[0])
                studio.select(grid[1 + g % (len(grid) - 1)], add=True)
            c0 = time.process_time()
            t0 = time.perf_counter()
            ids = getattr(studio, op)()
            t1 = time.perf_counter()
            thumbs.set_grid(entries())
            thumbs.prime()
            ctx.finish()
            t2 = time.perf_counter()
            cpu.append(1e3 * (time.process_time() - c0))
            total.append(1e3 * (t2 - t0))
            for k in ("operator_ms", "commit_ms", "material_ms"):
                parts[k].append(studio.timings[k])
            parts["thumbnails_ms"].append(1e3 * (t2 - t1))
            genomes = [studio.individual(i).genome for i in ids]
            genomes_of.append(genomes)
            if g < 6:
                grids.append(entries())
            with single_threaded_blas():
                t3 = time.perf_counter()
                material_alone(genomes)
                material.append(1e3 * (time.perf_counter() - t3))
            if g < 3:  # the rest of the flipbooks, as the UI renders them after the generation
                t4 = time.perf_counter()
                while not thumbs.complete():
                    thumbs.step(1.0, 1.0)
                ctx.finish()
                fills.append(1e3 * (time.perf_counter() - t4))
        # the alternative: the runtime's Blender per descendant, whole mesh drawn
        blender_ms = []
        vbo_r = Renderer(ctx, rig.mesh, thumbs.vbo, size=thumbs.size)
        cam = thumbs.cam
        for genomes in genomes_of[:3]:
            t0 = time.perf_counter()
            with single_threaded_blas():
                motions = material_alone(genomes)
            for m in motions:
                b = Blender(rig.mesh, Library(rig.mesh.n_vertices, [m]), backend="cpu")
                b.update(np.ones(1))
                thumbs.vbo.write(b.vertices())
                vbo_r.render(cam)
            ctx.finish()
            blender_ms.append(1e3 * (time.perf_counter() - t0))
        full_ms = _full_draws(ctx, rig.mesh, grids)
        floor = _floor(ctx, rig.mesh, grids, thumbs.size)
        gen_p50 = float(np.median(total))
        info = {
            "rig": rig.name, "vertices": rig.mesh.n_vertices, "faces": rig.mesh.n_faces, "line": studio.line,
            "support": work.space.n_support, "cells": studio.cells, "thumbnail_px": list(thumbs.size),
            "thumbnail_aa": thumbs.renderer.aa, "renderer": ctx.info.get("GL_RENDERER"),
            "generations": n, "generation_ms": _stats(total), "target_generation_ms": 100,
            "generation_cpu_ms": _stats(cpu),
            "generation_breakdown_ms_p50": {k: round(float(np.median(v)), 2) for k, v in parts.items()},
            "floor_ms": _stats(floor), "ratio_to_floor": round(gen_p50 / max(float(np.median(floor)), 1e-9), 2),
            "thumbnails_full_draw_ms": _stats(full_ms),
            "material_ms": _stats(material), "blender_generation_ms": _stats(blender_ms),
            "flipbook_fill_ms": _stats(fills), "flipbook_frames": thumbs.frames,
            "faces_drawn_mean": round(float(np.mean(thumbs.faces_drawn)), 3),
            "pieces": int(pieces(rig.mesh).max()) + 1,
        }
        vbo_r.release()
        thumbs.release()
        hc.release()
        return info
    finally:
        session.close()
        shutil.rmtree(tmp, ignore_errors=True)


def _full_draws(ctx, mesh, grids) -> list[float]:
    """ms per grid of its thumbnails' stills drawn the old way (every visible face of every tile)."""
    from .views import Thumbnails

    full = Thumbnails(ctx, mesh, static=False)
    try:
        full.set_grid(grids[0])  # warm-up: the camera, its culler, the pipeline
        full.prime()
        ctx.finish()
        out = []
        for entries in grids:
            fresh = [(10_000 + len(out) * 100 + k, m, shapes, lines) for k, (_, m, shapes, lines) in enumerate(entries)]
            t0 = time.perf_counter()
            full.set_grid(fresh)
            full.prime()
            ctx.finish()
            out.append(1e3 * (time.perf_counter() - t0))
        return out
    finally:
        full.release()


def _floor(ctx, mesh, grids, size) -> list[float]:
    """ms per grid of the bare floor: each tile's visible triangles (culled as the thumbnails cull them) drawn
    with a minimal shader at tile size, its positions uploaded and its pixels read back."""
    from runtime.render.floor import FLOOR_FRAG, FLOOR_VERT

    from .pick import FaceCuller
    from .views import grid_camera, reach

    prog = ctx.program(vertex_shader=FLOOR_VERT, fragment_shader=FLOOR_FRAG)
    fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)], depth_attachment=ctx.depth_renderbuffer(size))
    vbo = ctx.buffer(reserve=mesh.n_vertices * 24, dynamic=True)
    objects = [prog, fbo, vbo]
    try:
        out = []
        for entries in grids:
            cam = grid_camera(mesh, [(m, lines) for _, m, _, lines in entries], size[0] / size[1])
            culler = FaceCuller(mesh.vertices, mesh.faces, cam, size[0] / size[1])
            mvp = (cam.projection(size[0] / size[1]) @ cam.view()).astype(np.float32)
            tiles = []
            for _, m, shapes, _ in entries:
                faces = culler.visible(reach(m, mesh.n_vertices))
                ibo = ctx.buffer(mesh.faces[faces].astype(np.uint32).tobytes())
                vao = ctx.vertex_array(prog, [(vbo, "3f 12x", "in_pos")], index_buffer=ibo, index_element_size=4)
                tiles.append((shapes.vertices([m], [1.0])[0], vao))
                objects += [ibo, vao]
            prog["u_mvp"].write(mvp.T.tobytes())
            ctx.finish()
            t0 = time.perf_counter()
            for shape, vao in tiles:
                vbo.write(shape)
                fbo.use()
                ctx.viewport = (0, 0, *size)
                fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                ctx.enable(ctx.DEPTH_TEST)
                vao.render(ctx.TRIANGLES)
                ctx.disable(ctx.DEPTH_TEST)
                fbo.read(components=4)
            out.append(1e3 * (time.perf_counter() - t0))
        return out
    finally:
        for obj in reversed(objects):
            obj.release()


class _Display:
    """$DISPLAY, or a private Xvfb for the measurement."""

    def __init__(self):
        self.proc = None
        self.name = os.environ.get("DISPLAY")

    def __enter__(self):
        if self.name:
            return self.name
        if not shutil.which("Xvfb"):
            return None
        from runtime.render.xvfb import start_xvfb

        try:  # a display number Xvfb picks (no guess from the pid that another server may hold), up
            self.proc, self.name = start_xvfb("2400x1400x24")
        except RuntimeError:
            return None
        return self.name

    def __exit__(self, *exc):
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(timeout=10)


_BARE = """
import sys, time, numpy as np
from imgui_bundle import hello_imgui, imgui
w, h, n, samples = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
t = []
def gui():
    t.append(time.perf_counter())
    imgui.text("an empty imgui-bundle window")
    if len(t) > n + 10:
        hello_imgui.get_runner_params().app_shall_exit = True
rp = hello_imgui.RunnerParams()
rp.callbacks.show_gui = gui
rp.fps_idling.enable_idling = False
rp.ini_disable = True
rp.app_window_params.window_geometry.size = (w, h)
rp.renderer_backend_options.open_gl_options.anti_aliasing_samples = samples  # the studio's (`app.ui_samples`)
hello_imgui.run(rp)
print(" ".join(f"{1e3 * d:.3f}" for d in np.diff(t[10:])))
"""


BARE_BLOCK = 8  # frames of the studio, then of the bare window, in turn (`StudioApp.bare_blocks`)

_CHILD = """
import argparse, sys
from evolution.studio import studio_main
rig, line, session, script, shots, blocks = sys.argv[1:]
args = argparse.Namespace(rig=rig, line=line, session=session, script=script, screenshot_dir=shots, export=None,
                          seed=0, distances=None, bare_blocks=int(blocks))
sys.exit(studio_main(args))
"""


def _bare(env, n: int) -> list[float]:
    """Frame intervals (ms) of `n` frames of the bare imgui-bundle window (`_BARE`) at the studio's size."""
    from .app import ui_samples

    b = subprocess.run([sys.executable, "-c", _BARE, "1600", "900", str(n), str(ui_samples())],
                       env=env, capture_output=True, text=True, timeout=300)
    return [float(x) for x in b.stdout.split()] if b.returncode == 0 else []


def _ui(rig_spec: str, line: str, seconds: float) -> dict:
    with _Display() as display:
        if display is None:
            return {"ui_frame_ms": None, "ui_skipped": "no display and no Xvfb"}
        env = dict(os.environ, DISPLAY=display)
        tmp = Path(tempfile.mkdtemp(prefix="mimesys-bench-ui-"))
        try:
            # `seconds` of playing, then two more blocks of each kind: a loaded machine that draws few frames in
            # those seconds still times both the studio and the bare window
            events = [{"click": "op.random"}, {"settle": 60}, {"note": "measure"}, {"wait": seconds},
                      {"frames": 4 * BARE_BLOCK}]
            script = tmp / "bench.jsonl"
            script.write_text("".join(json.dumps(e) + "\n" for e in events))
            cmd = [sys.executable, "-c", _CHILD, rig_spec, line, str(tmp / "session"), str(script), str(tmp / "shots"),
                   str(BARE_BLOCK)]
            n_bare = max(30, int(seconds * 15))
            bare = _bare(env, n_bare)  # before and after the studio: a load that changes meanwhile weighs on both
            r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
            if r.returncode != 0:
                return {"ui_frame_ms": None, "ui_skipped": f"studio exited {r.returncode}: {r.stderr.strip()[-300:]}"}
            stats = json.loads((tmp / "shots" / "stats.json").read_text())
            frames = np.asarray(stats["frame_ms"])
            kinds = np.asarray(stats["frame_kind"][:frames.size])
            gui_all = np.asarray(stats["gui_ms"][:frames.size])
            mark = stats["marks"]["measure"]
            # after every flipbook was rendered: playing, studio and bare blocks in turn (the first two frames
            # of a block, and the last frame, which writes final.png, left out)
            k = np.arange(frames.size)
            run = np.zeros(frames.size, np.int64)  # frames since the kind last changed
            for i in range(1, frames.size):
                run[i] = 0 if kinds[i] != kinds[i - 1] else run[i - 1] + 1
            steady = (k > mark + 1) & (run >= 2) & (k < frames.size - 1)
            played = frames[steady & (kinds == "studio")]
            interleaved = frames[steady & (kinds == "bare")]
            gui = gui_all[steady & (kinds == "studio")]  # the studio's own part of those frames
            filling = frames[3:mark]  # after the generation's frame, flipbooks being rendered
            filling = filling[filling < np.percentile(filling, 99.9)] if filling.size else filling
            bare += _bare(env, n_bare)
            p50 = float(np.median(played)) if played.size else None
            ratio = round(p50 / float(np.median(interleaved)), 2) if p50 and interleaved.size else None
            window = round(p50 / float(np.median(bare)), 2) if p50 and bare else None
            return {"ui_frame_ms": _stats(played), "ui_fps_p50": None if not p50 else round(1e3 / p50, 1),
                    "ui_frame_ms_filling": _stats(filling), "bare_imgui_frame_ms": _stats(interleaved),
                    "ui_ratio_to_bare": ratio, "bare_imgui_window_frame_ms": _stats(bare),
                    "ui_ratio_to_bare_window": window, "ui_gui_ms": _stats(gui),
                    "window_px": [1600, 900], "target_ui_fps": 30}
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def bench_studio(rig_spec: str = "frog", line: str | None = None, *, generations: int = 24,
                 ui_seconds: float = 4.0) -> dict:
    """Run the benchmark; returns the JSON-able result (see the module docstring): every key of `KEYS`,
    None where a part was not measured."""
    tmp = Path(tempfile.mkdtemp(prefix="mimesys-bench-rig-"))
    try:
        spec, line, made = bench_rig(rig_spec, line, tmp)
        result = _generations(spec, line, generations)
        result["bench_line"] = made
        if ui_seconds > 0:
            result.update(_ui(spec, line, ui_seconds))
        else:
            result.update(ui_frame_ms=None, ui_skipped="--ui-seconds 0")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result["load_avg_1min"] = round(os.getloadavg()[0], 2)
    result["cpus"] = os.cpu_count()
    return {k: result.get(k) for k in KEYS}
