"""`mimesys bench blend`: sparse blending against the obvious dense alternative, side by side.

Synthetic cases: a sphere of V vertices, K motions of S segments, each supported on
a ball holding ~20 % of the vertices (what the material function's R produces),
with all motions active or 15 % active. For each case, in one run:

* ``cpu_ms``          — our cpu kernel (positions, and the normals of the blended surface
                        recomputed on the active motions' supports + one-rings; host side)
* ``numpy_dense_ms``  — dense ``w @ D`` over all K·S increment targets of positions
                        (3·V floats each), BLAS-threaded: what one writes first
* ``numpy_normals_ms``— what that dense path needs besides: vertex normals of the whole
                        blended mesh in numpy (``mesh.vertex_normals``)
* ``gpu_ms``          — the gpu backend's blend, finished (on this GL, whatever it is)
* ``frame_ms``        — blend with the chosen backend + upload + render 1280×720 with a show's
                        default anti-aliasing (``aa`` says which) + read back as a show reads
                        it (top row first, through the renderer's reader)
* ``render_only_ms``  — the same render and read-back with no blend
* ``floor_ms``        — the floor (`runtime.render.floor`): the same triangles drawn bare at the
                        same size by a minimal shader, read back; ``ratio_to_floor`` gives
                        frame_ms and render_only_ms as multiples of it
* ``frames`` (rigs)   — the rig's frame (render + read-back) at each size and anti-aliasing
                        beside its floor (`frame_vs_floor`): ``render_ms``, ``floor_ms``,
                        ``ratio_to_floor`` (and, supersampled, the floor at the render size),
                        ``render_faults_per_frame`` and ``floor_faults_per_frame`` (page faults)

* ``cpu_baked_ms``, ``gpu_baked_ms`` (a library with bound pieces, `runtime.bound`) — the same
                        blends without placing the bound and rigid pieces per frame (their
                        samples blended linearly, as the morph targets say), beside cpu_ms and
                        gpu_ms; ``bound_vertices`` and ``rigid_vertices`` count what is placed

All figures are medians; machines are noisy, so compare ratios within one run (each figure
and its floor are timed alternately, so drift hits both alike).
"""

from __future__ import annotations

import gc
import json
import time

import numpy as np

from ..motion import BasicMotion, Library, segment_weights

CASES_FULL = [(v, k, s) for v in (20_000, 100_000) for k in (80, 500) for s in (1, 4)]
CASES_QUICK = [(20_000, 80, 1), (20_000, 80, 4)]
FRAME_SIZES = [(640, 360), (1280, 720)]
FRAME_AA = {"off": {"supersample": 1.0}, "ss2": {"supersample": 2.0}, "msaa4": {"samples": 4}}


def sphere_mesh(n_vertices: int):
    """A UV sphere with about n_vertices vertices (a stand-in head)."""
    import trimesh

    from ..mesh import Mesh

    side = max(8, int(round(np.sqrt(n_vertices / 2))))  # trimesh makes ~2·rows·cols vertices
    tm = trimesh.creation.uv_sphere(radius=1.0, count=[side, side])
    return Mesh(tm.vertices, tm.faces, name=f"sphere{len(tm.vertices)}")


def synthetic_library(mesh, n_motions: int, segments: int, support: float = 0.2, seed: int = 0) -> Library:
    """K motions, each on the ball around a random vertex holding `support` of the vertices."""
    rng = np.random.default_rng(seed)
    v = mesh.vertices.astype(np.float64)
    m = max(1, int(support * mesh.n_vertices))
    lib = Library(mesh.n_vertices)
    for k in range(n_motions):
        c = v[rng.integers(mesh.n_vertices)]
        d = np.einsum("ij,ij->i", v - c, v - c)
        idx = np.sort(np.argpartition(d, m - 1)[:m]).astype(np.int32)
        falloff = (1.0 - d[idx] / d[idx].max())[None, :, None]
        steps = rng.normal(0.0, 0.02, (segments, 1, 3)) + rng.normal(0.0, 0.002, (segments, m, 3))
        offsets = np.cumsum(steps, axis=0) * falloff
        lib.add(BasicMotion(f"m{k}", idx, offsets))
    return lib


def dense_targets(pack) -> np.ndarray:
    """(K·S, 3·V) float32 increment targets of positions, from the same pack."""
    n_targets = int(pack.segments.sum())
    dense = np.zeros((n_targets, pack.n_vertices, 3), np.float32)
    t = 0
    for k in range(pack.n_motions):
        m, s = int(pack.counts[k]), int(pack.segments[k])
        idx = pack.indices[pack.idx_start[k] : pack.idx_start[k] + m]
        block = pack.levels[pack.level_start[k] : pack.level_start[k] + m * s].reshape(s, m, 3)
        inc = np.diff(block, axis=0, prepend=np.zeros_like(block[:1]))
        for j in range(s):
            dense[t + j, idx] = inc[j]
        t += s
    return dense.reshape(n_targets, -1)


def _median_ms(fn, reps: int, prepare=None) -> float:
    times = []
    for i in range(reps):
        arg = prepare(i) if prepare else None
        t0 = time.perf_counter()
        fn(arg)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def _weights(rng, k: int, active_fraction: float) -> np.ndarray:
    w = np.zeros(k)
    n = max(1, int(round(active_fraction * k)))
    on = rng.choice(k, n, replace=False)
    w[on] = rng.uniform(0.05, 1.0, n)
    return w


def bench_case(name, mesh, library, active_fraction, hc, reps=40, with_dense=True, frames=False):
    from ..blend import Blender
    from ..blend.cpu import CpuBlend

    rng = np.random.default_rng(1)
    k = len(library)
    weights = [_weights(rng, k, active_fraction) for _ in range(reps)]
    cpu_blender = Blender(mesh, library, backend="cpu", ctx=hc.ctx)
    pack = cpu_blender.pack
    cpu = cpu_blender.impl
    assert isinstance(cpu, CpuBlend)
    cpu.blend(weights[0])  # compile / warm
    result = {
        "name": name,
        "vertices": mesh.n_vertices,
        "motions": k,
        "segments": int(pack.segments.max()),
        "support": round(float(pack.counts.mean()) / mesh.n_vertices, 3),
        "active": active_fraction,
        "cpu_ms": _median_ms(lambda w: cpu.blend(w), reps, lambda i: weights[i]),
        "cpu_kernel": cpu.kernel,
    }
    if with_dense:
        dense = dense_targets(pack)
        seg = [np.concatenate([segment_weights(m.clamp_weight(x), m.segments) for m, x in zip(library, w)]).astype(np.float32)
               for w in weights]
        _ = seg[0] @ dense
        result["numpy_dense_ms"] = _median_ms(lambda s: s @ dense, reps, lambda i: seg[i])
        del dense
        gc.collect()
    else:
        result["numpy_dense_ms"] = None
    from ..mesh import vertex_normals

    blended = [mesh.vertices + library.displacement(w).astype(np.float32) for w in weights[: min(reps, 10)]]
    result["numpy_normals_ms"] = _median_ms(lambda p: vertex_normals(p, mesh.faces), len(blended),
                                            lambda i: blended[i])
    result["cpu_vs_dense"] = (round(result["cpu_ms"] / result["numpy_dense_ms"], 3)
                              if result["numpy_dense_ms"] else None)
    try:
        gpu = Blender(mesh, library, backend="gpu", ctx=hc.ctx)
        gpu.update(weights[0])
        hc.ctx.finish()
        result["gpu_ms"] = _median_ms(lambda w: (gpu.update(w), hc.ctx.finish()), min(reps, 20), lambda i: weights[i])
        result["gpu_kernel"] = gpu.kernel
        gpu.release()
    except Exception as exc:  # e.g. exceeds this GL's storage limits
        result["gpu_ms"] = None
        result["gpu_note"] = str(exc)
    if getattr(library, "bound", None) is not None:
        result.update(_baked_timings(mesh, library, weights, hc, reps))
    result.update(frame_timings(mesh, library, weights, hc, reps=min(30, reps)))  # --reps bounds every timing
    if frames:
        result["frames"] = frames_vs_floor(mesh, library, weights[0], hc, reps=min(20, reps))
    cpu_blender.release()
    return result


def _baked_timings(mesh, library, weights, hc, reps: int) -> dict:
    """A library with bound pieces (runtime.bound): the same blends without placing them (the baked
    linear blend of their samples, what the library played before), beside cpu_ms and gpu_ms."""
    from ..blend import Blender

    bound = library.bound
    rigid = bound.rigid.vertices.size if bound.rigid is not None else 0
    out = {"bound_vertices": bound.count, "rigid_vertices": int(rigid)}
    library.bound = None
    try:
        plain = Blender(mesh, library, backend="cpu", ctx=hc.ctx)
        plain.impl.blend(weights[0])
        out["cpu_baked_ms"] = _median_ms(lambda w: plain.impl.blend(w), reps, lambda i: weights[i])
        plain.release()
        try:
            gpu = Blender(mesh, library, backend="gpu", ctx=hc.ctx)
            gpu.update(weights[0])
            hc.ctx.finish()
            out["gpu_baked_ms"] = _median_ms(lambda w: (gpu.update(w), hc.ctx.finish()), min(reps, 20),
                                             lambda i: weights[i])
            gpu.release()
        except Exception:  # the placed gpu_ms has its note
            out["gpu_baked_ms"] = None
    finally:
        library.bound = bound
    return out


def frame_timings(mesh, library, weights, hc, reps: int = 30) -> dict:
    """blend (auto backend) + render 1280×720 + read back, against render + read back only and
    against the floor (the same triangles drawn bare, read back), alternately."""
    from ..blend import Blender
    from ..render import Renderer
    from ..render.floor import Floor
    from ..render.renderer import auto_aa

    blender = Blender(mesh, library, ctx=hc.ctx)
    aa = dict(zip(("samples", "supersample"), auto_aa(hc.ctx, live=True)))
    # as a show without a window draws and reads its frames: top row first, through its reader
    renderer = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=(1280, 720), top_first=True, **aa)
    reader = renderer.reader()
    floor = Floor(hc.ctx, blender.vertex_buffer, renderer.index_buffer, renderer.size, renderer.camera,
                  cull=renderer.cull)
    ctx = hc.ctx

    def frame(w):
        blender.update(w)
        reader.submit(renderer.render())
        reader.flush()

    def render_only(_):
        reader.submit(renderer.render())
        reader.flush()

    frame(weights[0])
    floor.frame()
    # interleave the three so drift on a noisy machine hits them alike
    f_times, r_times, fl_times = [], [], []
    for i in range(reps):
        w = weights[i % len(weights)]
        t0 = time.perf_counter()
        frame(w)
        t1 = time.perf_counter()
        render_only(None)
        t2 = time.perf_counter()
        floor.frame()
        t3 = time.perf_counter()
        f_times.append(t1 - t0)
        r_times.append(t2 - t1)
        fl_times.append(t3 - t2)
    out = {
        "frame_ms": float(np.median(f_times) * 1e3),
        "render_only_ms": float(np.median(r_times) * 1e3),
        "floor_ms": float(np.median(fl_times) * 1e3),
        "backend": blender.backend,
        "backend_reason": blender.reason,
        "renderer": str(ctx.info.get("GL_RENDERER")),
        "msaa": renderer.samples,
        "aa": getattr(renderer, "aa", "off"),
    }
    out["frame_vs_render"] = round(out["frame_ms"] / out["render_only_ms"], 3)
    out["ratio_to_floor"] = {k: round(out[k] / out["floor_ms"], 3) for k in ("frame_ms", "render_only_ms")}
    floor.release()
    reader.release()
    renderer.release()
    blender.release()
    return out


def frames_vs_floor(mesh, library, weights, hc, reps: int = 20) -> list[dict]:
    """The mesh's frame beside its floor at each of FRAME_SIZES × FRAME_AA (`frame_vs_floor`);
    ``live_default`` marks the anti-aliasing a show picks on this GL (a row of its own, "live",
    where that is none of FRAME_AA: 4x MSAA + 2x supersampling on a GPU)."""
    from ..blend import Blender
    from ..render import Renderer
    from ..render.floor import frame_vs_floor
    from ..render.renderer import auto_aa

    blender = Blender(mesh, library, ctx=hc.ctx)
    blender.update(weights)
    live = auto_aa(hc.ctx, live=True)
    configs = dict(FRAME_AA)
    probe = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=(16, 16), samples=live[0], supersample=live[1])
    if not any((kw.get("samples", 0), kw.get("supersample", 1.0)) == (probe.samples, probe.supersample)
               for kw in FRAME_AA.values()):
        configs["live"] = {"samples": live[0], "supersample": live[1]}
    probe.release()
    out = []
    try:
        for size in FRAME_SIZES:
            for name, kw in configs.items():
                renderer = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=size, top_first=True, **kw)
                row = {"config": name, **frame_vs_floor(renderer, blender.vertex_buffer, reps=reps)}
                row["live_default"] = (renderer.samples, renderer.supersample) == (probe.samples, probe.supersample)
                renderer.release()
                out.append(row)
    finally:
        blender.release()
    return out


def run(quick: bool = False, rig: str | None = "frog", reps: int = 40) -> dict:
    from ..render import HeadlessContext

    loaded = None
    if rig:  # read first: a bad rig fails before the synthetic cases run
        from ..rig import load_rig

        r = load_rig(rig)
        loaded = (r.name, r.mesh, r.library)
    hc = HeadlessContext((1280, 720))
    cases = []
    for v, k, s in CASES_QUICK if quick else CASES_FULL:
        mesh = sphere_mesh(v)
        lib = synthetic_library(mesh, k, s)
        big = mesh.n_vertices * 6 * k * s * 4 > 6 * 2**30  # dense matrix over 6 GiB: skip it
        for active in (1.0, 0.15):
            r = bench_case(f"sphere V={v} K={k} S={s}", mesh, lib, active, hc,
                           reps=reps if v <= 20_000 else max(5, reps // 4), with_dense=not big)
            cases.append(r)
        del lib
        gc.collect()
    if loaded:
        name, mesh, library = loaded
        for active in (1.0, 0.15):
            cases.append(bench_case(f"rig {name}", mesh, library, active, hc, reps=reps, frames=active == 1.0))
    return {"benchmark": "blend", "renderer": str(hc.ctx.info.get("GL_RENDERER")), "cases": cases}


def register(bench_sub) -> None:
    p = bench_sub.add_parser("blend", help="sparse cpu/gpu blending vs dense numpy, and frame times")
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.add_argument("--quick", action="store_true", help="only the V=20k, K=80 cases")
    p.add_argument("--rig", default="frog", help="a rig to time besides the synthetic cases ('' for none)")
    p.add_argument("--reps", type=int, default=40)
    p.set_defaults(func=_main)


def _main(args) -> int:
    result = run(quick=args.quick, rig=args.rig or None, reps=args.reps)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"renderer: {result['renderer']}")
        for c in result["cases"]:
            dense = f"{c['numpy_dense_ms']:.3f}" if c["numpy_dense_ms"] else "  -  "
            gpu = f"{c['gpu_ms']:.2f}" if c["gpu_ms"] is not None else "-"
            print(f"{c['name']:<28} active {c['active']:<4} cpu {c['cpu_ms']:.3f} ms  dense {dense} ms  "
                  f"gpu {gpu} ms  frame {c['frame_ms']:.2f} / render {c['render_only_ms']:.2f} / floor "
                  f"{c['floor_ms']:.2f} ms ({c['backend']})")
            for f in c.get("frames", []):
                print(f"    {f['size']:>9} {f['config']:<5} render {f['render_ms']:.2f} ms  floor {f['floor_ms']:.2f} ms"
                      f"  x{f['ratio_to_floor']:.2f}{'  (live default)' if f['live_default'] else ''}")
    return 0
