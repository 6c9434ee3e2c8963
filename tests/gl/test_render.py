"""The renderer draws the character where the camera frames it, with keyable alpha."""

import numpy as np
import pytest

from runtime.blend import Blender
from runtime.motion import Library
from runtime.render import Camera, Renderer
from tests.helpers import sphere

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def mesh():
    return sphere(3)


def _renderer(gl_ctx, mesh, **kw):
    blender = Blender(mesh, Library(mesh.n_vertices), backend="cpu", ctx=gl_ctx)
    return blender, Renderer(gl_ctx, mesh, blender.vertex_buffer, size=(320, 180), **kw)


@pytest.mark.parametrize("aspect", [16 / 9, 1.0, 9 / 16])
def test_camera_framing_fills_the_view_with_the_whole_mesh(mesh, aspect):
    cam = Camera.framing(mesh.bounds * [1.5, 1.0, 0.8], aspect=aspect)
    verts = mesh.vertices * [1.5, 1.0, 0.8]
    clip = np.c_[verts, np.ones(len(verts))] @ (cam.projection(aspect) @ cam.view()).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert (np.abs(ndc) < 1).all() and (clip[:, 3] > 0).all()  # inside the frustum, near and far too
    assert np.abs(ndc[:, :2]).max() > 0.75  # and fills it: no tiny character in a big frame
    cam.zoom(2.0)
    assert cam.distance == pytest.approx(Camera.framing(mesh.bounds * [1.5, 1.0, 0.8], aspect=aspect).distance / 2)


def test_frame_shows_the_character_over_the_background(gl_ctx, mesh):
    blender, r = _renderer(gl_ctx, mesh, samples=4)
    r.render()
    img = r.read()
    assert img.shape == (180, 320, 4) and img.dtype == np.uint8
    center, corner = img[90, 160, :3].astype(int), img[2, 2, :3].astype(int)
    assert center[1] > center[2] and center[1] > center[0]  # the green character in the middle
    assert corner[2] > corner[1]  # the blue studio background at the edge
    assert (img[..., 3] == 255).all()
    assert gl_ctx.error == "GL_NO_ERROR"
    r.release(), blender.release()


def test_transparent_frames_have_straight_alpha_for_keying(gl_ctx, mesh):
    blender, r = _renderer(gl_ctx, mesh, samples=4, transparent=True)
    r.render()
    img = r.read()
    assert img[2, 2, 3] == 0 and img[90, 160, 3] == 255
    edge = (img[..., 3] > 0) & (img[..., 3] < 255)
    assert edge.any(), "MSAA should leave partly covered pixels on the silhouette"
    # straight (not premultiplied): edge pixels keep the character's colour, not a darkened one
    inside = img[img[..., 3] == 255][:, :3].astype(float).mean(axis=0)
    assert img[edge][:, 1].astype(float).mean() > 0.6 * inside[1]
    r.release(), blender.release()


def test_double_buffered_reader_returns_every_frame_in_order(gl_ctx, mesh):
    blender, r = _renderer(gl_ctx, mesh)
    reader = r.reader()
    got = []
    for i in range(5):
        r.camera.orbit(30, 0)
        out = reader.submit(r.render(), i)
        if out is not None:
            got.append(out)
    got += reader.flush()
    assert [t for t, _ in got] == [0, 1, 2, 3, 4]
    assert not np.array_equal(got[0][1], got[1][1])  # the camera moved between them
    r.render()
    assert np.array_equal(got[-1][1], r.read())  # the same frame read synchronously
    reader.release(), r.release(), blender.release()
