"""Both blend backends against the float64 reference written from the definitions."""

import numpy as np
import pytest

from runtime.blend import Blender, choose_backend
from runtime.blend.cpu import CpuBlend
from runtime.blend.gpu import ComputeBlend, FeedbackBlend
from runtime.blend.packed import MotionPack
from runtime.mesh import vertex_normals
from tests.helpers import random_library, reference_displacement, sphere

pytestmark = pytest.mark.gl


def _weights(rng, k):
    w = rng.uniform(-1.6, 2.6, k)  # beyond every clamp: extrapolation and clamps both exercised
    w[rng.random(k) < 0.3] = 0.0  # resting motions are skipped
    return w


def _check(out, mesh, lib, w):
    dp, dn = reference_displacement(lib, w)
    ref_p = mesh.vertices.astype(np.float64) + dp
    ref_n = mesh.normals.astype(np.float64) + dn
    scale = np.abs(ref_p).max()
    assert np.abs(out[:, :3] - ref_p).max() / scale <= 1e-5
    assert np.abs(out[:, 3:] - ref_n).max() / np.abs(ref_n).max() <= 1e-5


@pytest.fixture(scope="module")
def case():
    mesh = sphere(3)
    lib = random_library(mesh, 10, seed=7)
    pack = MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals)
    return mesh, lib, pack


@pytest.mark.parametrize("use_numba", [True, False])
def test_cpu_matches_reference(case, use_numba):
    mesh, lib, pack = case
    blend = CpuBlend(pack, use_numba=use_numba)
    rng = np.random.default_rng(1)
    for _ in range(10):
        w = _weights(rng, len(lib))
        _check(blend.blend(w), mesh, lib, w)


@pytest.mark.parametrize("cls", [ComputeBlend, FeedbackBlend])
def test_gpu_matches_reference(gl_ctx, case, cls):
    mesh, lib, pack = case
    blend = cls(gl_ctx, pack)
    rng = np.random.default_rng(2)
    try:
        for _ in range(6):
            w = _weights(rng, len(lib))
            blend.blend(w)
            _check(blend.read(), mesh, lib, w)
    finally:
        blend.release()
    assert gl_ctx.error == "GL_NO_ERROR"


def test_backends_agree_through_the_blender(gl_ctx, case):
    mesh, lib, _ = case
    w = _weights(np.random.default_rng(3), len(lib))
    got = {}
    for backend in ("cpu", "gpu"):
        b = Blender(mesh, lib, backend=backend, ctx=gl_ctx)
        b.update(w)
        got[backend] = b.vertices()
        assert np.allclose(np.linalg.norm(b.normals(), axis=1), 1.0, atol=1e-5)
        b.release()
    assert np.abs(got["cpu"] - got["gpu"]).max() <= 1e-5 * np.abs(got["cpu"]).max()


def test_nan_weights_rest_instead_of_poisoning_the_mesh(case):
    mesh, lib, pack = case
    blend = CpuBlend(pack)
    rest = blend.blend(np.zeros(len(lib))).copy()
    weights = np.full(len(lib), np.nan)
    weights[1] = np.inf
    out = blend.blend(weights)
    assert np.isfinite(out).all()
    assert np.array_equal(out, rest)  # NaN/inf read as 0, then each motion's clamp applies


def test_missing_normal_offsets_are_derived_from_the_displaced_mesh():
    mesh = sphere(2)
    lib = random_library(mesh, 3, seed=4, normals=False)
    pack = MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals)
    out = CpuBlend(pack).blend(np.array([1.0, 0.0, 0.0]))
    moved = mesh.vertices.copy()
    moved[lib[0].indices] += lib[0].offsets[0]
    expect = vertex_normals(moved, mesh.faces)[lib[0].indices]
    assert np.allclose(out[lib[0].indices, 3:], expect, atol=1e-5)


def test_backend_choice(gl_ctx, monkeypatch):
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
    monkeypatch.delenv("MIMESYS_BLEND", raising=False)
    with pytest.raises(ValueError, match="needs a GL context"):
        choose_backend(None, "gpu")
