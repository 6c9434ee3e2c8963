"""The Frog's vertex colours are linear light, so it shows its designed (sRGB) colours in any glTF viewer
and in our renderer alike."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from runtime.rig import load_rig

# the palette as designed: display (sRGB-encoded) values, as a painter picks them (rigs/frog/body.py)
SCLERA = (0.97, 0.97, 0.94)
PUPIL = (0.03, 0.03, 0.05)
GAZE = (0.12, 0.02, 1.0)  # the left pupil's direction (the design)


def _encode(c):
    """IEC 61966-2-1 encoding of linear light, float64 (written here, not imported)."""
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def _glb_colours(path):
    """(positions, COLOR_0, indices) of the GLB's first primitive, read from its chunks as a viewer does."""
    data = path.read_bytes()
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF"
    jlen, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + jlen])
    blen, _ = struct.unpack_from("<II", data, 20 + jlen)
    binary = data[28 + jlen:28 + jlen + blen]

    def accessor(i):
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[a["type"]]
        dtype = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}[a["componentType"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(binary, dtype, a["count"] * width, start).reshape(a["count"], width)

    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["attributes"]["COLOR_0"]]["componentType"] == 5126  # float: no normalisation
    return (accessor(prim["attributes"]["POSITION"]).astype(np.float64),
            accessor(prim["attributes"]["COLOR_0"]).astype(np.float64),
            accessor(prim["indices"]).reshape(-1, 3))


@pytest.fixture(scope="module")
def frog():
    rig = load_rig("frog")
    return _glb_colours(rig.mesh_path)


def _round(p) -> bool:
    r = np.linalg.norm(p - p.mean(axis=0), axis=1)
    return bool(r.std() < 1e-3 * r.mean())


def _sclera_and_pupil(v, f):
    """A sclera vertex (the back of the left eyeball) and the left pupil's centre, found from the geometry."""
    labels = connected_components(coo_matrix((np.ones(f.size), (f.ravel(), np.roll(f, 1, axis=1).ravel())),
                                             shape=(len(v),) * 2), directed=False)[1]
    sizes = np.bincount(labels)
    balls = [lab for lab in np.argsort(sizes)[:-1] if _round(v[labels == lab])]  # not the arms
    left = max(balls, key=lambda lab: v[labels == lab, 0].mean())
    ids = np.flatnonzero(labels == left)
    c = v[ids].mean(axis=0)
    u = (v[ids] - c) / np.linalg.norm(v[ids] - c, axis=1, keepdims=True)
    g = np.asarray(GAZE) / np.linalg.norm(GAZE)
    return int(ids[np.argmin(u @ g)]), int(ids[np.argmax(u @ g)])


def test_vertex_colours_are_linear_light(frog):
    """Catches display-referred colours written into glTF's COLOR_0 (linear by the spec): every viewer
    encodes them to sRGB once more and the Frog renders pale."""
    v, col, f = frog
    sclera, pupil = _sclera_and_pupil(v, f)
    np.testing.assert_allclose(_encode(col[sclera, :3]), SCLERA, atol=2e-4)
    np.testing.assert_allclose(_encode(col[pupil, :3]), PUPIL, atol=2e-4)
    # alpha is not a colour but the renderer's specular mask: 1 (glossy) on the eyes, less on the lids and nostrils
    assert col[sclera, 3] == 1.0 and col[pupil, 3] == 1.0 and ((col[:, 3] > 0.0) & (col[:, 3] <= 1.0)).all()


@pytest.mark.gl
@pytest.mark.parametrize("which", ["sclera", "pupil"])
def test_a_flat_lit_patch_renders_the_designed_colour(gl_ctx, frog, which):
    """Catches a Frog colour that reaches the screen other than designed (encoded twice, or not at all):
    a square facing the camera, painted with the Frog's COLOR_0 of the sclera or pupil, renders its
    designed sRGB colour times the shader's light, computed here in float64."""
    from runtime.blend import Blender
    from runtime.mesh import Mesh
    from runtime.motion import Library
    from runtime.render import Camera, Renderer

    v, col, f = frog
    vid = dict(zip(("sclera", "pupil"), _sclera_and_pupil(v, f)))[which]
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    mesh = Mesh(quad, np.array([[0, 1, 2], [0, 2, 3]], np.int32), colors=np.tile(col[vid].astype(np.float32), (4, 1)),
                name="patch")
    blender = Blender(mesh, Library(mesh.n_vertices), backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=(64, 64), toon=False, samples=0, supersample=1)
    try:
        r.render(Camera(target=np.zeros(3), distance=4.0, yaw=0.0, pitch=0.0, radius=1.5))
        pixel = r.read()[30:34, 30:34, :3].reshape(-1, 3).astype(np.float64).mean(axis=0)
    finally:
        r.release(), blender.release()
    # character.frag, smooth (toon off) at the image centre: normal = view = +z in view space
    key = np.array([0.45, 0.65, 0.62]) / np.linalg.norm([0.45, 0.65, 0.62])
    fill_dir = np.array([-0.6, -0.2, 0.5]) / np.linalg.norm([-0.6, -0.2, 0.5])
    light = 0.35 + 0.65 * key[2] + 0.12 * fill_dir[2]
    h = (key + [0, 0, 1]) / np.linalg.norm(key + [0, 0, 1])
    assert h[2] ** 80 < 0.3  # no specular highlight at the centre
    designed = {"sclera": SCLERA, "pupil": PUPIL}[which]
    expected = np.clip(np.asarray(designed) * light, 0.0, 1.0) * 255.0
    np.testing.assert_allclose(pixel, expected, atol=1.5)
