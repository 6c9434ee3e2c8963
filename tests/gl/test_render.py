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
    """Catches a camera that crops the character or leaves it tiny."""
    cam = Camera.framing(mesh.bounds * [1.5, 1.0, 0.8], aspect=aspect)
    verts = mesh.vertices * [1.5, 1.0, 0.8]
    clip = np.c_[verts, np.ones(len(verts))] @ (cam.projection(aspect) @ cam.view()).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert (np.abs(ndc) < 1).all() and (clip[:, 3] > 0).all()  # inside the frustum, near and far too
    assert np.abs(ndc[:, :2]).max() > 0.75  # and fills it: no tiny character in a big frame
    cam.zoom(2.0)
    assert cam.distance == pytest.approx(Camera.framing(mesh.bounds * [1.5, 1.0, 0.8], aspect=aspect).distance / 2)


def test_frame_shows_the_character_over_the_background(gl_ctx, mesh):
    """Catches a frame without the character or the studio background where they belong."""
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
    """Catches premultiplied colour leaking into the straight-alpha output (dark fringes)."""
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


@pytest.fixture(scope="module")
def frog():
    """The bundled Frog and the weights of its demo frame with the most going on (whatever
    the Frog's motions are called this week)."""
    from runtime.rig import load_rig
    from runtime.timeline import read_timeline

    rig = load_rig("frog")
    tl = read_timeline(rig.file("timeline") or rig.directory / "demo.csv")
    frames = [tl.weight_vector(t, rig.library) for t in np.linspace(0, tl.duration, 49)]
    return rig.mesh, rig.library, max(frames, key=lambda w: float(np.abs(w).sum()))


AA = [{}, {"samples": 4}, {"supersample": 4}, {"supersample": 2}]


def _frog_frames(gl_ctx, frog, size, background, **aa):
    mesh, lib, weights = frog
    blender = Blender(mesh, lib, backend="cpu", ctx=gl_ctx)
    blender.update(weights)
    key = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=size, transparent=True, **aa)
    opaque = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=size, background=background, **aa)
    key.render()
    opaque.render()
    frames = key.read(), opaque.read(), key.aa
    key.release(), opaque.release(), blender.release()
    return frames


def _test_plate(w, h) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 255 / w, y * 255 / h, 128 + 100 * np.sin(x / 9.0) * np.cos(y / 7.0)], -1).round().astype(np.uint8)


@pytest.mark.parametrize("aa, whole", [({}, True), ({"supersample": 2}, True), ({"samples": 4}, False),
                                       ({"supersample": 4}, False)], ids=["auto", "ss2", "msaa4", "ss4"])
def test_key_has_partial_alpha_along_the_whole_silhouette(gl_ctx, frog, aa, whole):
    """Catches a key whose alpha is only 0 or 255 along the outline (stair-stepped edges in a
    broadcast keyer): with the default, every outline pixel has partly covered pixels within
    2 pixels; regular 4-sample grids may miss short runs along near-horizontal edges (< 5 %)."""
    from scipy import ndimage

    key, _, what = _frog_frames(gl_ctx, frog, (320, 180), None, **aa)
    assert what != "off"
    a = key[..., 3]
    inside = a > 0
    outline = inside & ndimage.binary_dilation(~inside, np.ones((3, 3), bool))
    partial = (a > 0) & (a < 255)
    near = ndimage.binary_dilation(partial, np.ones((5, 5), bool))
    assert outline.sum() > 500
    missed = int((outline & ~near).sum())
    allowed = 0 if whole else 0.05 * outline.sum()
    assert missed <= allowed, f"{what}: {missed} of {int(outline.sum())} outline pixels have hard edges"


@pytest.mark.parametrize("aa", AA, ids=["auto", "msaa4", "ss4", "ss2"])
def test_key_and_fill_composite_to_the_opaque_frame_within_one_lsb(gl_ctx, frog, aa):
    """Catches a fill or key that a keyer cannot composite back into the picture (wrong
    premultiplication, a key from other samples than the fill, a background mixed in):
    fill·key + plate·(1 − key) must equal the opaque frame over the same plate within 1 LSB."""
    w, h = 320, 180
    plate = _test_plate(w, h)
    key, opaque, what = _frog_frames(gl_ctx, frog, (w, h), plate, **aa)
    a = key[..., 3:4].astype(np.float64) / 255.0
    composite = np.round(key[..., :3] * a + plate * (1.0 - a))
    err = np.abs(composite - opaque[..., :3])
    assert ((a > 0) & (a < 1)).sum() > 300  # the edges really are soft
    assert err.max() <= 1, f"{what}: {int((err > 1).sum())} channels off by more than 1, max {err.max()}"
    assert (opaque[..., 3] == 255).all()


def test_double_buffered_reader_returns_every_frame_in_order(gl_ctx, mesh):
    """Catches the read-back losing, repeating or reordering frames, or handing a frame another frame's
    picture: five frames from five cameras, submitted in a row, come back tagged in order, each the
    picture a synchronous read of that frame gives."""
    blender, r = _renderer(gl_ctx, mesh, samples=0, supersample=1.0)
    reader = r.reader()
    got = []
    for i in range(5):
        r.camera.orbit(30, 0)
        out = reader.submit(r.render(), i)
        if out is not None:
            got.append(out)
    got += reader.flush()
    assert [t for t, _ in got] == [0, 1, 2, 3, 4]
    r.camera.orbit(-5 * 30, 0)
    for tag, picture in got:
        r.camera.orbit(30, 0)
        r.render()
        assert np.array_equal(picture, r.read()), f"frame {tag}"  # the same frame read synchronously
    assert not np.array_equal(got[0][1], got[1][1])  # the camera moved between them
    reader.release(), r.release(), blender.release()


def test_vertex_colours_are_linear_light_and_the_output_is_srgb(gl_ctx, mesh):
    """Catches glTF's linear COLOR_0 shown as if it were sRGB: at the sphere's centre (no rim, no
    specular with alpha 0) two colours' decoded outputs keep the ratio of their linear values."""
    from runtime.mesh import Mesh
    from tests.helpers import srgb_decode

    out = []
    for level in (0.2, 0.6):
        colors = np.zeros((mesh.n_vertices, 4), np.float32)
        colors[:, :3] = level  # alpha 0: no specular
        m = Mesh(mesh.vertices, mesh.faces, colors=colors)
        blender = Blender(m, Library(m.n_vertices), backend="cpu", ctx=gl_ctx)
        r = Renderer(gl_ctx, m, blender.vertex_buffer, size=(64, 64), samples=0, toon=False)
        r.camera.yaw, r.camera.pitch = 0.0, 0.0
        r.render()
        out.append(r.read()[32, 32, :3].astype(np.float64) / 255.0)
        r.release(), blender.release()
    ratio = srgb_decode(out[0]) / srgb_decode(out[1])
    assert np.allclose(ratio, 0.2 / 0.6, atol=0.02), ratio
    assert not np.allclose(out[0] / out[1], 0.2 / 0.6, atol=0.05)  # encoded values are not linear


def _draw(gl_ctx, m, **kw):
    blender = Blender(m, Library(m.n_vertices), backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, m, blender.vertex_buffer, size=(96, 64), samples=0, **kw)
    r.render()
    img = r.read()
    r.release(), blender.release()
    return img


def test_an_inside_out_mesh_is_turned_around_at_load(gl_ctx, mesh, tmp_path):
    """Catches a clockwise-wound (inside-out) closed mesh drawn with its front culled: the
    viewer would see the inside of the far half, lit from behind."""
    from runtime.mesh import MeshWarning, load_mesh
    from tests.helpers import write_obj

    write_obj(tmp_path / "inside_out.obj", mesh.vertices, mesh.faces[:, [0, 2, 1]])
    with pytest.warns(MeshWarning, match="wound clockwise"):
        flipped = load_mesh(tmp_path / "inside_out.obj")
    write_obj(tmp_path / "right.obj", mesh.vertices, mesh.faces)
    right = load_mesh(tmp_path / "right.obj")
    assert not flipped.double_sided and not right.double_sided  # closed: culling stays on
    np.testing.assert_array_equal(_draw(gl_ctx, flipped), _draw(gl_ctx, right))


def test_an_open_surface_shows_its_back_lit_from_that_side(gl_ctx, tmp_path):
    """Catches back faces always culled (an open mesh seen from behind vanished) and the dead
    back-face branch of the shader (the back would be lit as if facing away: dark)."""
    from runtime.mesh import Mesh, load_mesh
    from tests.helpers import write_obj

    s = sphere(3, colors=False)
    keep = s.vertices[s.faces].mean(axis=1)[:, 2] < 0.2  # a cap open towards +z (the camera side)
    write_obj(tmp_path / "cap.obj", s.vertices, s.faces[keep])
    cap = load_mesh(tmp_path / "cap.obj")
    assert cap.double_sided
    inside = _draw(gl_ctx, cap, transparent=True)
    assert inside[32, 48, 3] == 255  # the inside of the cap, seen through the opening
    shut = Mesh(cap.vertices, cap.faces)  # the same surface forced single-sided
    culled = _draw(gl_ctx, shut, transparent=True, cull=True)
    lit_front = _draw(gl_ctx, Mesh(s.vertices, s.faces), transparent=True)
    assert culled[32, 48, 3] == 0  # culling removes exactly what double-sided drawing keeps
    # lit from its own side: as bright as the outside of the ball, not the dark of a normal facing away
    assert inside[32, 48, :3].astype(int).sum() > 0.85 * lit_front[32, 48, :3].astype(int).sum()


def test_gltf_double_sided_materials_turn_culling_off(tmp_path):
    """Catches the file's doubleSided material ignored (its back faces culled)."""
    from tests.unit.test_gltf_scenes import Gltf

    from runtime.mesh import load_mesh

    g = Gltf()
    prim = g.quad_prim(targets=())
    g.doc["materials"] = [{"doubleSided": True}]
    prim["material"] = 0
    g.node(mesh=g.mesh([prim], "card"))
    assert load_mesh(g.write(tmp_path / "card.glb")).double_sided


def test_read_back_pictures_are_reused_only_once_nobody_holds_them(gl_ctx, mesh):
    """Catches a read-back that reuses its picture arrays while an output still holds one (a
    queued frame changed under the encoder), or one that never reuses them (a fresh frame-sized
    array each frame: page faults every frame)."""
    blender, r = _renderer(gl_ctx, mesh)
    reader = r.reader()
    kept, copies = [], []
    for i in range(24):
        r.camera.orbit(15, 0)
        got = reader.submit(r.render(), i)
        if got is not None and got[0] % 8 == 0:  # an output holds these, and only these
            kept.append(got[1])
            copies.append(got[1].copy())
    reader.flush()
    for picture, copy in zip(kept, copies):
        assert np.array_equal(picture, copy)
    assert len({id(p) for p in kept}) == len(kept)
    assert reader.pool.allocated <= len(kept) + 3  # the frames let go were read into reused arrays
    reader.release(), r.release(), blender.release()


def test_a_highlight_between_vertices_is_drawn(gl_ctx):
    """Catches the specular taken per vertex and interpolated: on a coarse sphere seen so that no
    vertex's own n·h reaches the highlight's band (checked here in float64 from the very normals
    the shader gets), the surface between the vertices still faces the half vector, and the
    per-pixel normal's highlight must show (the small glints of the Frog's lids and nostrils)."""
    from runtime.mesh import Mesh

    ball = sphere(2)  # 162 vertices: triangles tens of pixels wide
    frames, found = {}, None
    for alpha in (1.0, 0.0):  # alpha 0: the specular's mask off, the same frame without highlight
        colors = np.array(ball.colors, np.float32)
        colors[:, 3] = alpha
        m = Mesh(ball.vertices, ball.faces, colors=colors)
        blender = Blender(m, Library(m.n_vertices), backend="cpu", ctx=gl_ctx)
        r = Renderer(gl_ctx, m, blender.vertex_buffer, size=(256, 256), samples=0)
        rows = np.frombuffer(blender.vertex_buffer.read(), np.float32).reshape(-1, 6).astype(np.float64)
        key = np.asarray(r.key_dir, np.float64)
        for step in range(40) if found is None else [found]:
            r.camera.yaw, r.camera.pitch = 9.0 * step, 10.0 * (step % 3)
            view = r.camera.view().astype(np.float64)
            p = rows[:, :3] @ view[:3, :3].T + view[:3, 3]
            n = rows[:, 3:] @ view[:3, :3].T
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            v = -p / np.linalg.norm(p, axis=1, keepdims=True)
            h = key + v
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            if np.einsum("ij,ij->i", n, h).max() ** 80 < 0.42:  # below the band (0.42 .. 0.58) at every vertex
                found = step
                break
        assert found is not None
        r.render()
        frames[alpha] = r.read()[..., :3].astype(int)
        r.release(), blender.release()
    glint = (frames[1.0] - frames[0.0]).max(axis=-1)
    assert (glint > 30).sum() >= 6, f"no highlight: {int((glint > 30).sum())} pixels lit by it"
