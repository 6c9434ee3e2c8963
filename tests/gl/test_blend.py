"""Every blend backend against references written from the definitions: positions from the
sum of increment targets, normals recomputed in float64 from those positions."""

import numpy as np
import pytest

from runtime.blend import Blender, choose_backend
from runtime.blend.cpu import CpuBlend
from runtime.blend.gpu import ComputeBlend, FeedbackBlend
from runtime.blend.packed import MotionPack
from runtime.motion import BasicMotion, Library
from tests.helpers import angles_deg, random_library, reference_displacement, reference_normals, sphere

pytestmark = pytest.mark.gl

BACKENDS = ["numba", "numba-threads", "numpy", "compute", "feedback"]


def _weights(rng, k):
    w = rng.uniform(-1.6, 2.6, k)  # beyond every clamp: extrapolation and clamps both exercised
    w[rng.random(k) < 0.3] = 0.0  # resting motions are skipped
    return w


def _make(kind, ctx, pack):
    if kind in ("numba", "numpy"):
        return CpuBlend(pack, use_numba=kind == "numba")
    if kind == "numba-threads":  # vertex ranges split over threads: a seam bug shows here
        return CpuBlend(pack, use_numba=True, threads=2)
    return (ComputeBlend if kind == "compute" else FeedbackBlend)(ctx, pack)


def _run(blend, w) -> np.ndarray:
    out = blend.blend(w)
    return blend.read() if hasattr(blend, "read") else out.copy()


def _check(out, mesh, lib, w, max_deg=0.1):
    ref_p = mesh.vertices.astype(np.float64) + reference_displacement(lib, w)
    assert np.abs(out[:, :3] - ref_p).max() <= 1e-5 * np.abs(ref_p).max()
    # every vertex, moved or not: the normals are the blended surface's, and unit length
    assert angles_deg(out[:, 3:], reference_normals(ref_p, mesh.faces)).max() <= max_deg
    assert np.abs(np.linalg.norm(out[:, 3:], axis=1) - 1.0).max() <= 1e-5


@pytest.fixture(scope="module")
def case():
    mesh = sphere(3)
    lib = random_library(mesh, 10, seed=7, radius=0.5)
    pack = MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals)
    return mesh, lib, pack


@pytest.mark.parametrize("kind", BACKENDS)
def test_backend_matches_reference(gl_ctx, case, kind):
    """Catches a wrong blend sum, a wrong segment or clamp, or normals that are not the blended surface's."""
    mesh, lib, pack = case
    blend = _make(kind, gl_ctx, pack)
    rng = np.random.default_rng(1)
    try:
        for _ in range(6):
            w = _weights(rng, len(lib))
            _check(_run(blend, w), mesh, lib, w)
    finally:
        if hasattr(blend, "release"):
            blend.release()
    assert gl_ctx.error == "GL_NO_ERROR"


def _patch_motion(mesh, centre, radius, lift):
    """A motion that pushes a cap of the sphere outward by `lift` (a bump): the faces of the
    support's one-ring tilt although those vertices do not move."""
    d = np.linalg.norm(mesh.vertices - centre, axis=1)
    idx = np.flatnonzero(d < radius).astype(np.int32)
    off = mesh.vertices[idx] * lift
    return BasicMotion("bump", idx, off[None])


@pytest.mark.parametrize("kind", BACKENDS)
@pytest.mark.parametrize("w", [1.0, 0.5])
def test_normals_of_the_unmoved_ring_and_of_partial_weights(gl_ctx, kind, w):
    """Catches normals blended from offsets: the one-ring around a motion would keep rest normals
    (off by tens of degrees here) and a half weight would not give the half-bump's normals."""
    mesh = sphere(3)
    lib = Library(mesh.n_vertices, [_patch_motion(mesh, mesh.vertices[0], 0.35, 0.4)])
    pack = MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals)
    blend = _make(kind, gl_ctx, pack)
    try:
        out = _run(blend, np.array([w]))
    finally:
        if hasattr(blend, "release"):
            blend.release()
    ref_p = mesh.vertices.astype(np.float64) + reference_displacement(lib, [w])
    ref_n = reference_normals(ref_p, mesh.faces)
    moved = np.zeros(mesh.n_vertices, bool)
    moved[lib[0].indices] = True
    ring = np.zeros(mesh.n_vertices, bool)
    ring[mesh.faces[moved[mesh.faces].any(axis=1)].ravel()] = True
    ring &= ~moved
    assert ring.sum() > 10
    assert angles_deg(mesh.normals[ring], ref_n[ring]).max() > 10  # the ring's normals really turn
    assert angles_deg(out[ring, 3:], ref_n[ring]).max() <= 0.1
    assert angles_deg(out[moved, 3:], ref_n[moved]).max() <= 0.1


@pytest.mark.parametrize("kind", BACKENDS)
def test_nan_rests_and_inf_is_the_clamp_end_on_every_path(gl_ctx, case, kind):
    """Catches a path where NaN poisons the mesh or is clamped into the range, or where ±inf
    rests the motion instead of going to the end of its clamp range."""
    mesh, lib, pack = case
    blend = _make(kind, gl_ctx, pack)
    w = np.full(len(lib), np.nan)  # m7's clamp (0.2, 0.8) excludes 0: NaN must not clamp to 0.2
    w[1], w[2], w[3] = np.inf, -np.inf, 0.4  # m1 clamp (-0.5, 1.5), m2 (-1, 2)
    try:
        out = _run(blend, w)
    finally:
        if hasattr(blend, "release"):
            blend.release()
    assert np.isfinite(out).all()
    _check(out, mesh, lib, w)
    # the runtime's float64 reference reads the weights the same way
    assert np.abs(lib.displacement(w) - reference_displacement(lib, w)).max() <= 1e-12
    assert np.abs(lib.displacement(w) - reference_displacement(lib, [0, 1.5, -1, 0.4] + [np.nan] * 6)).max() <= 1e-12


def test_threads_give_the_same_bits(case):
    """Catches results that depend on the thread split (a vertex range boundary summed twice or
    not at all, faces of a ring summed in another order)."""
    mesh, lib, pack = case
    w = _weights(np.random.default_rng(9), len(lib))
    one = CpuBlend(pack, threads=1).blend(w).copy()
    for t in (2, 3):
        np.testing.assert_array_equal(CpuBlend(pack, threads=t).blend(w), one)


def test_blender_counts_nan_weights():
    """Catches NaN weights that rest silently, with nothing for the show's stats to report."""
    mesh = sphere(2)
    lib = random_library(mesh, 3, seed=4, normals=False)
    b = Blender(mesh, lib, backend="cpu")
    b.update([np.nan, 0.5, np.nan])
    b.update([np.inf, 0.5, 0.1])
    assert b.nan_weights == 2


def test_backends_agree_through_the_blender(gl_ctx, case):
    """Catches the Blender wiring a backend differently (buffer layout, weight order)."""
    mesh, lib, _ = case
    w = _weights(np.random.default_rng(3), len(lib))
    got = {}
    for backend in ("cpu", "gpu"):
        b = Blender(mesh, lib, backend=backend, ctx=gl_ctx)
        b.update(w)
        got[backend] = b.vertices()
        assert np.array_equal(b.normals(), got[backend][:, 3:])
        b.release()
    assert np.abs(got["cpu"][:, :3] - got["gpu"][:, :3]).max() <= 1e-5 * np.abs(got["cpu"]).max()
    assert angles_deg(got["cpu"][:, 3:], got["gpu"][:, 3:]).max() <= 0.05


def test_backend_choice(gl_ctx, monkeypatch):
    """Catches auto picking the slower backend for the renderer, or overrides being ignored."""
    monkeypatch.delenv("MIMESYS_BLEND", raising=False)
    backend, reason = choose_backend(gl_ctx)
    renderer = gl_ctx.info["GL_RENDERER"].lower()
    software = any(s in renderer for s in ("llvmpipe", "softpipe", "swrast"))
    assert backend == ("cpu" if software else "gpu") and "renderer" in reason
    monkeypatch.setenv("MIMESYS_BLEND", "gpu")
    assert choose_backend(gl_ctx) == ("gpu", "requested by MIMESYS_BLEND")
    assert choose_backend(gl_ctx, "cpu") == ("cpu", "requested by --blend")
    with pytest.raises(ValueError, match="unknown blend backend 'fast'"):
        choose_backend(gl_ctx, "fast")


def test_gpu_without_context_is_an_error(monkeypatch):
    """Catches a gpu request without GL failing later with an obscure error."""
    monkeypatch.delenv("MIMESYS_BLEND", raising=False)
    with pytest.raises(ValueError, match="needs a GL context"):
        choose_backend(None, "gpu")


def test_compute_blend_issues_the_barriers_the_gl_spec_requires(gl_ctx, case, monkeypatch):
    """Catches missing glMemoryBarrier calls: shader-storage writes are incoherent, so without a
    SHADER_STORAGE barrier the normals pass may read stale positions, and without
    VERTEX_ATTRIB_ARRAY | BUFFER_UPDATE the draw and --positions may see the previous frame
    (llvmpipe runs dispatches synchronously and hides this, so the calls themselves are checked)."""
    import moderngl

    mesh, lib, pack = case
    calls = []
    real_run, real_barrier = moderngl.ComputeShader.run, moderngl.Context.memory_barrier
    monkeypatch.setattr(moderngl.ComputeShader, "run",
                        lambda self, *a, **k: (calls.append("dispatch"), real_run(self, *a, **k))[1])
    monkeypatch.setattr(moderngl.Context, "memory_barrier",
                        lambda self, barriers=moderngl.ALL_BARRIER_BITS, by_region=False:
                        (calls.append(int(barriers)), real_barrier(self, barriers, by_region))[1])
    blend = ComputeBlend(gl_ctx, pack)
    try:
        blend.blend(_weights(np.random.default_rng(5), len(lib)))
    finally:
        blend.release()
    assert calls[0] == "dispatch" and calls[2] == "dispatch", calls
    assert calls[1] & moderngl.SHADER_STORAGE_BARRIER_BIT, calls  # positions → normals pass
    after = [c for c in calls[3:] if c != "dispatch"]
    assert len(calls) > 3 and calls[3:] == after, calls  # nothing dispatched after the last barrier
    bits = 0
    for c in after:
        bits |= c
    need = moderngl.VERTEX_ATTRIB_ARRAY_BARRIER_BIT | moderngl.BUFFER_UPDATE_BARRIER_BIT
    assert bits & need == need, calls


@pytest.mark.parametrize("kind", ["feedback", "compute"])
def test_libraries_of_more_than_4096_motions(gl_ctx, kind):
    """Catches the GL 3.3 path fetching the weights of motions >= 4096 past the end of a
    4096-wide texture row (they were silently ignored)."""
    mesh = sphere(3)
    rng = np.random.default_rng(8)
    lib = Library(mesh.n_vertices)
    for k in range(5000):
        lib.add(BasicMotion(f"m{k}", [k % mesh.n_vertices], rng.normal(0, 0.01, (1, 1, 3))))
    pack = MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals)
    blend = _make(kind, gl_ctx, pack)
    w = np.zeros(len(lib))
    w[4096:] = rng.uniform(0.2, 1.0, 5000 - 4096)  # only the motions past the first texture row
    w[[0, 4095]] = 1.0
    try:
        _check(_run(blend, w), mesh, lib, w)
    finally:
        blend.release()
