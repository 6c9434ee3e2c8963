"""The frame's floor and what brings the frame near it: a bare draw that covers exactly the
frame's pixels, frames drawn top row first that are the same pictures, the live default AA."""

import mmap
import sys

import numpy as np
from scipy.ndimage import binary_dilation
import pytest

from runtime.blend import Blender
from runtime.motion import Library
from runtime.render import Renderer
from runtime.render.floor import Floor, frame_vs_floor, interleaved_ms
from runtime.render.renderer import auto_aa
from tests.helpers import sphere

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def mesh():
    return sphere(3)


def _plate(w, h) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 255 / w, y * 255 / h, 128 + 100 * np.sin(x / 5.0)], -1).round().astype(np.uint8)


def _frame(gl_ctx, mesh, size=(160, 90), **kw):
    blender = Blender(mesh, Library(mesh.n_vertices), backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=size, **kw)
    r.camera.orbit(20, 10)  # off-axis: a flip or a mirror of the picture shows
    r.render()
    img = r.read()
    reader = r.reader()
    reader.submit(r.render(), 0)
    (_, piped), = reader.flush()
    reader.release(), r.release(), blender.release()
    return img, piped


@pytest.mark.parametrize("kw", [{"supersample": 1.0}, {"supersample": 1.0, "transparent": True},
                                {"supersample": 1.0, "background": "plate"}, {"supersample": 2.0},
                                {"supersample": 2.0, "background": "plate"}, {"samples": 4, "transparent": True}],
                         ids=["studio", "key", "plate", "ss2", "ss2-plate", "msaa4-key"])
def test_frames_drawn_top_row_first_are_the_same_pictures(gl_ctx, mesh, kw):
    """Catches the top-first frame (drawn y-flipped so it is read back without turning it over)
    wrong anywhere: its faces culled the wrong way (no character), the studio gradient or the
    plate upside down, a mirrored or flipped character, the reader turning it over again. Equal
    to the frame drawn as GL draws it, but for the pixels whose centre falls exactly on an edge
    (the rasteriser's tie-break rule turns over with the picture)."""
    if kw.get("background") == "plate":
        kw = {**kw, "background": _plate(160, 90)}
    plain, plain_piped = _frame(gl_ctx, mesh, **kw)
    top, top_piped = _frame(gl_ctx, mesh, top_first=True, **kw)
    np.testing.assert_array_equal(plain_piped, plain)
    np.testing.assert_array_equal(top_piped, top)
    assert (plain[..., 3] == 255).all() != bool(kw.get("transparent"))
    off = np.abs(plain.astype(int) - top.astype(int)).max(axis=-1) > 2
    # where they differ is an edge of the picture (the tie-break, and MSAA's sample pattern, turn over
    # with it): next to a step of more than 2 levels between neighbours, never inside a smooth area
    g = plain.astype(int)
    edges = np.zeros(off.shape, bool)
    step = np.abs(np.diff(g, axis=0)).max(axis=-1) > 2
    edges[:-1] |= step
    edges[1:] |= step
    step = np.abs(np.diff(g, axis=1)).max(axis=-1) > 2
    edges[:, :-1] |= step
    edges[:, 1:] |= step
    near = binary_dilation(edges, iterations=1)
    assert not off[~near].any(), f"{int(off[~near].sum())} pixels differ away from any edge"
    assert off.mean() < 0.03, f"{int(off.sum())} pixels differ"
    assert top[2, 2, 2] == plain[2, 2, 2] and top[-3, -3, 2] == plain[-3, -3, 2]  # background corners


def test_the_floor_covers_exactly_the_frames_pixels(gl_ctx):
    """Catches a floor that times other work than the frame: another camera, size, culling or
    triangles (fewer or more pixels drawn). Its bare draw covers the pixels the frame's character
    covers (a key without anti-aliasing), on the Frog."""
    from runtime.rig import load_rig

    rig = load_rig("frog")
    blender = Blender(rig.mesh, rig.library, backend="cpu", ctx=gl_ctx)
    blender.update(np.zeros(len(rig.library)))
    r = Renderer(gl_ctx, rig.mesh, blender.vertex_buffer, size=(320, 180), supersample=1.0, transparent=True)
    r.camera.orbit(25, 5)
    r.render()
    key = r.read()[::-1, :, 3]  # GL's rows, as the floor reads them
    floor = Floor(gl_ctx, blender.vertex_buffer, rig.mesh.faces, r.size, r.camera, cull=r.cull)
    floor.draw()
    bare = floor.read()[..., 3]
    assert (key > 0).sum() > 5000
    assert ((key > 0) != (bare > 0)).sum() == 0
    figures = frame_vs_floor(r, blender.vertex_buffer, reps=2)
    assert figures["ratio_to_floor"] == round(figures["render_ms"] / figures["floor_ms"], 3)
    assert figures["floor_render_size_ms"] is None and figures["size"] == "320x180" and figures["aa"] == "off"
    if sys.platform.startswith("linux"):  # None: frame_vs_floor lost interleaved_ms's counts (their size: below)
        assert all(isinstance(figures[k], float) and figures[k] >= 0
                   for k in ("render_faults_per_frame", "floor_faults_per_frame")), figures
    floor.release(), r.release(), blender.release()


class _Ctx:
    def __init__(self, renderer):
        self.info = {"GL_RENDERER": renderer, "GL_MAX_SAMPLES": 8}


def test_a_show_on_a_software_gl_draws_one_pass_and_renders_keep_supersampling():
    """Catches the live default paying for anti-aliasing a software GL cannot afford at 30 fps
    (2x supersampling: over twice the frame), or that choice leaking into offline renders (no
    deadline: they keep soft edges) or onto a GPU (where 4x MSAA + 2x supersampling is cheap)."""
    llvmpipe, gpu = _Ctx("llvmpipe (LLVM 15.0.7, 256 bits)"), _Ctx("NVIDIA H100 PCIe/PCIe/SSE2")
    assert auto_aa(llvmpipe, live=True) == (0, 1.0)
    assert auto_aa(llvmpipe) == (0, 2.0)
    assert auto_aa(gpu, live=True) == auto_aa(gpu) == (4, 2.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="minor page faults as Linux counts them")
def test_page_faults_are_counted_per_call_of_each_work():
    """Catches the fault counts of `interleaved_ms` (frame_vs_floor's render_faults_per_frame and
    floor_faults_per_frame) summed over the reps instead of per call, given to the wrong work, or
    taken the wrong way round. One work touches every page of a fresh anonymous mapping of 256
    pages (no huge pages: never madvised), the other nothing."""
    pages = 256

    def touch(_):
        m = mmap.mmap(-1, pages * mmap.PAGESIZE)
        for p in range(pages):
            m[p * mmap.PAGESIZE] = 1
        m.close()

    faults: dict = {}
    interleaved_ms({"touch": touch, "idle": lambda _: None}, reps=5, faults=faults)
    assert pages <= faults["touch"] < pages + 32, faults
    assert faults["idle"] < 8, faults
