"""Shapes and normals of a line's motions, screen geometry, picking, and the thumbnails' face culling."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.distances import line_distances
from evolution.lines import line_from_rig
from evolution.material import Material, MaterialParams
from evolution.operators import LineFrame, random_genome
from evolution.studio.normals import RegionShapes
from evolution.studio.pick import FaceCuller, line_camera, pick_vertex, project, ray, screen_delta_to_world
from evolution.studio.views import reach
from runtime.rig import load_rig


@pytest.fixture
def rig_material(head_rig):
    rig = load_rig(head_rig)
    line = line_from_rig(rig, "mouth")
    mat = Material(rig.mesh, line, line_distances(rig.mesh, line), MaterialParams.of(rig.material))
    frame = LineFrame.of(rig.mesh, line, 4, rig.symmetry)
    motions = mat.motions([random_genome(frame, np.random.default_rng(s))[0] for s in range(4)])
    return rig.mesh, line, mat, motions


def _normals64(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals in float64, from the definition."""
    v = vertices.astype(np.float64)
    n = np.zeros_like(v)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("use_numba", [True, False])
def test_shapes_are_the_displaced_mesh_with_its_own_normals(rig_material, use_numba):
    """Bug caught: normals kept from rest on the one-ring, or positions off the motion's evaluation."""
    mesh, line, mat, motions = rig_material
    shapes = RegionShapes(mesh, mat.support, use_numba=use_numba)
    weights = [1.0, 0.37, 0.0, 0.8]
    out = shapes.vertices(motions, weights)
    assert out.shape == (4, mesh.n_vertices, 6)
    for m, w, got in zip(motions, weights, out):
        pos = mesh.vertices.astype(np.float64) + m.dense(mesh.n_vertices, w)
        np.testing.assert_allclose(got[:, :3], pos, atol=1e-6)
        np.testing.assert_allclose(got[:, 3:], _normals64(pos, mesh.faces), atol=2e-5)
    outside = np.setdiff1d(np.arange(mesh.n_vertices), shapes.ring)
    assert outside.size > 0 and np.array_equal(out[0][outside, 3:], mesh.normals[outside])


def test_points_on_the_shape_in_line_order(rig_material):
    """Bug caught: the overlay's line read from the support in sorted order (a zig-zag line), or failing
    for vertices outside the support."""
    mesh, line, mat, motions = rig_material
    shapes = RegionShapes(mesh, mat.support)
    full = shapes.vertices(motions[:1], [0.6])[0]
    order = line.vertices[::-1].copy()  # not sorted
    np.testing.assert_allclose(shapes.points(motions[0], order, 0.6), full[order, :3], atol=1e-6)
    far = np.setdiff1d(np.arange(mesh.n_vertices), mat.support)[:3]
    assert far.size == 3
    mixed = np.concatenate([far, order[:2]])
    np.testing.assert_allclose(shapes.points(motions[0], mixed, 0.6), full[mixed, :3], atol=1e-6)


def test_project_and_ray_are_inverse(rig_material):
    """Bug caught: a y flip or an aspect mix-up between what is drawn and what is picked."""
    mesh, line, _, _ = rig_material
    cam = line_camera(mesh, line, aspect=640 / 480)
    rect = (100.0, 50.0, 640.0, 480.0)
    pts = mesh.vertices[line.vertices].astype(np.float64)
    screen, depth = project(cam, rect, pts)
    assert (depth > 0).all()
    for p, (sx, sy) in zip(pts, screen):
        o, d = ray(cam, rect, sx, sy)
        miss = np.linalg.norm(np.cross(p - o, d))
        assert miss < 1e-6 * mesh.d_max  # the camera matrices are float32


def test_pick_finds_the_vertex_under_the_pointer_and_misses_off_the_mesh(rig_material):
    """Bug caught: picking a vertex on the far side of the head, or of the wrong triangle."""
    mesh, line, _, _ = rig_material
    cam = line_camera(mesh, line)
    rect = (0.0, 0.0, 400.0, 400.0)
    target = int(line.main_vertices[1])  # on the front, facing the camera
    ((sx, sy),), _ = project(cam, rect, mesh.vertices[[target]])
    o, d = ray(cam, rect, sx + 0.2, sy - 0.2)
    assert pick_vertex(mesh.vertices, mesh.faces, o, d) == target
    o, d = ray(cam, rect, 1.0, 1.0)  # a corner of the view: background
    assert pick_vertex(mesh.vertices, mesh.faces, o, d) is None


def test_screen_delta_moves_the_projection_by_that_many_pixels(rig_material):
    """Bug caught: a drag that moves the main point slower or faster than the pointer."""
    mesh, line, _, _ = rig_material
    cam = line_camera(mesh, line, aspect=1.5)
    cam.orbit(25.0, -10.0)
    rect = (10.0, 20.0, 600.0, 400.0)
    p = mesh.vertices[line.main_vertices[0]].astype(np.float64)
    for dx, dy in [(40.0, -25.0), (-3.0, 0.0), (0.0, 17.5)]:
        delta = screen_delta_to_world(cam, rect, p, dx, dy)
        (a, b), _ = project(cam, rect, np.stack([p, p + delta]))
        np.testing.assert_allclose(b - a, [dx, dy], atol=1e-6)


def test_culler_keeps_faces_that_can_move_into_view():
    """Bug caught: culling by rest position only (a face that a motion brings into view went missing)."""
    from runtime.render import Camera

    cam = Camera(target=np.zeros(3), distance=5.0, fov=30.0, radius=1.0)
    # two triangles facing the camera (+z): one in view, one far left of the frustum
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [-9, 0, 0], [-8.9, 0, 0], [-9, 0.1, 0],
                  [0, 0, 0.5], [0, 0.1, 0.5], [0.1, 0, 0.5]], float)  # the last faces away
    f = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    culler = FaceCuller(v, f, cam, 1.0)
    assert culler.visible(np.zeros(9)).tolist() == [0]
    far = np.zeros(9)
    far[3:6] = 10.0  # the far-left face may come 10 units closer: keep it
    assert culler.visible(far).tolist() == [0, 1]
    turn = np.zeros(9)
    turn[6:9] = 0.2  # corners that move 0.2 can flip a 0.1 triangle: keep it
    assert culler.visible(turn).tolist() == [0, 2]


@pytest.mark.gl
def test_culled_thumbnails_are_pixel_identical(gl_ctx, rig_material):
    """Bug caught: a culled face that would have covered pixels (a different thumbnail picture)."""
    from runtime.render import Renderer

    mesh, line, mat, motions = rig_material
    shapes = RegionShapes(mesh, mat.support)
    cam = line_camera(mesh, line)
    culler = FaceCuller(mesh.vertices, mesh.faces, cam, 1.0)
    vbo = gl_ctx.buffer(reserve=mesh.n_vertices * 24, dynamic=True)
    r = Renderer(gl_ctx, mesh, vbo, size=(160, 160), samples=0)
    full_vao = r.vao
    checked = 0
    for m in motions:
        faces = culler.visible(reach(m, mesh.n_vertices))
        assert faces.size < 0.8 * mesh.n_faces  # the test means something: faces do go
        ibo = gl_ctx.buffer(mesh.faces[faces].astype(np.uint32).tobytes())
        vao = gl_ctx.vertex_array(r.program, [(vbo, "3f 3f", "in_pos", "in_nrm"), (r.color_buffer, "4f", "in_color")],
                                  index_buffer=ibo, index_element_size=4)
        for w in (0.0, 0.5, 1.0):
            vbo.write(shapes.vertices([m], [w])[0])
            r.vao = full_vao
            a = r.render(cam) and r.read()
            r.vao = vao
            b = r.render(cam) and r.read()
            assert np.array_equal(a, b)
            assert a[..., :3].std() > 5  # a picture, not a blank
            checked += 1
        vao.release()
        ibo.release()
    r.vao = full_vao
    r.release()
    vbo.release()
    assert checked == 12


def test_thumbnails_frame_what_the_motions_move(head_rig):
    """Bug caught: thumbnails framed on the whole character (the old floor of 0.16·d_max: a lid-sized motion
    is a few pixels of the tile), or a framing that crops what a motion moves."""
    from evolution.studio.views import grid_camera
    from evolution.synthetic import nearest_vertex
    from runtime.motion import BasicMotion

    rig = load_rig(head_rig)
    mesh = rig.mesh
    from evolution.lines import trace_line

    lid = trace_line(mesh, "lid", [nearest_vertex(mesh, p) for p in [(0.2, 0.3, 0.8), (0.3, 0.35, 0.75),
                                                                     (0.4, 0.3, 0.68)]])
    v = mesh.vertices.astype(np.float64)
    near = np.flatnonzero(np.min(np.linalg.norm(v[:, None] - v[lid.vertices][None], axis=2), axis=1)
                          < 0.02 * mesh.d_max)  # the lid and a thin band round it
    down = np.zeros((1, near.size, 3), np.float32)
    down[0, :, 1] = -0.08 * mesh.d_max  # a blink: the lid comes down
    motion = BasicMotion("blink", near.astype(np.int32), down)
    cam = grid_camera(mesh, [(motion, [lid])])
    rect = (0.0, 0.0, 184.0, 184.0)
    pts = np.concatenate([v[near], v[near] + down[0]])
    px, _ = project(cam, rect, pts)
    assert px.min() >= 0.0 and px.max() <= 184.0  # nothing that moves is cropped
    span = np.ptp(px, axis=0).max()
    assert span > 0.7 * 184  # the lid fills the tile
    old = np.ptp(project(line_camera(mesh, lid), rect, pts)[0], axis=0).max()  # the old framing
    assert old < 0.5 * 184 and span > 1.5 * old


@pytest.mark.gl
def test_thumbnails_drawn_over_their_static_part_are_the_whole_picture(gl_ctx, rig_material, head_rig):
    """Bug caught: a thumbnail drawn as the static part plus its moving region (issue 21) differing from the whole
    mesh drawn — a ring face left out (its normal turns though it does not move), the static part kept after the
    camera or the line changed, depth lost (a static face in front of a moving one drawn behind it)."""
    from evolution.studio.views import Thumbnails

    mesh, line, mat, motions = rig_material
    shapes = RegionShapes(mesh, mat.support)
    other = line_from_rig(load_rig(head_rig), "ring")
    other_mat = Material(mesh, other, line_distances(mesh, other), MaterialParams.of(load_rig(head_rig).material))
    frame = LineFrame.of(mesh, other, 4, None)
    other_motions = other_mat.motions([random_genome(frame, np.random.default_rng(9 + s))[0] for s in range(3)])
    other_shapes = RegionShapes(mesh, other_mat.support)
    books = {True: Thumbnails(gl_ctx, mesh, (96, 96), frames=3), False: Thumbnails(gl_ctx, mesh, (96, 96), frames=3,
                                                                                    static=False)}

    def pictures(entries):
        out = {}
        for static, thumbs in books.items():
            thumbs.set_grid(entries)
            while not thumbs.complete():
                thumbs.step(1.0, 1.0)
            out[static] = [np.frombuffer(thumbs.texture(i, w).read(), np.uint8).reshape(96, 96, 4)
                           for i, *_ in entries for w in thumbs.weights]
        return out

    checked = worst = 0
    for entries in ([(i, m, shapes, [line]) for i, m in enumerate(motions)],  # a grid, then another line's grid
                    [(10 + i, m, other_shapes, [other]) for i, m in enumerate(other_motions)],
                    [(20 + i, m, shapes, [line]) for i, m in enumerate(motions[:2])]):  # back: the camera changes
        got = pictures(entries)
        for a, b in zip(got[True], got[False]):
            assert a[..., :3].std() > 5  # a picture, not a blank
            differ = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 2
            assert differ.mean() <= 0.002, differ.sum()  # at most a few edge pixels (equal depths drawn in turn)
            worst = max(worst, int(differ.sum()))
            checked += 1
    assert np.mean(books[True].faces_drawn) < np.mean(books[False].faces_drawn)  # the static part was left out
    for thumbs in books.values():
        thumbs.release()
    assert checked == 3 * (4 + 3 + 2), worst


@pytest.mark.gl
def test_a_generations_stills_are_drafts_until_step_draws_them_anti_aliased_first(gl_ctx, rig_material):
    """Catches: a generation's stills (drawn first without anti-aliasing, to be shown at once) left as drafts
    for good, drawn again after other frames instead of first, a draft framed or shaded otherwise than the
    still that replaces it, or flipbooks called complete while a draft is still shown."""
    from evolution.studio.views import Thumbnails

    mesh, line, mat, motions = rig_material
    shapes = RegionShapes(mesh, mat.support)
    thumbs = Thumbnails(gl_ctx, mesh, (96, 96), frames=5)
    assert thumbs.draft is not None and thumbs.draft.render_size == thumbs.size != thumbs.renderer.render_size
    entries = [(i, m, shapes, [line]) for i, m in enumerate(motions)]
    thumbs.set_grid(entries)
    thumbs.prime()
    last = thumbs.frames - 1

    def picture(ident, w):
        return np.frombuffer(thumbs.texture(ident, w).read(), np.uint8).reshape(96, 96, 4)[..., :3].astype(int)

    drafts = [picture(i, 1.0) for i, *_ in entries]
    assert not thumbs.complete()
    assert all(b.drafted[last] and not b.done.any() for b in thumbs.books.values())
    assert thumbs.step(0.0, 0.0) == 1  # nearest to w = 0 would be frame 0; a draft goes first
    assert sum(b.done[last] for b in thumbs.books.values()) == 1 and not any(b.done[0] for b in thumbs.books.values())
    while not thumbs.complete():
        thumbs.step(1.0, 0.0)
    assert not any(b.drafted.any() for b in thumbs.books.values())
    for (i, *_), draft in zip(entries, drafts):
        still = picture(i, 1.0)
        assert draft.std() > 5 and still.std() > 5  # pictures, not blanks
        differ = np.abs(still - draft).max(axis=2) > 24
        assert differ.mean() < 0.05, differ.mean()  # the same picture but for its edges' anti-aliasing
        assert np.abs(still - draft).mean() < 3.0
    assert thumbs.complete()
    # one more motion in the grid: not complete (the answer is kept between UI frames) until it is rendered too
    thumbs.set_grid(entries + [(len(entries), motions[0], shapes, [line])])
    assert not thumbs.complete()
    while not thumbs.complete():
        assert thumbs.step(1.0, 0.0) >= 1
    assert all(b.done.all() for b in thumbs.books.values()) and len(thumbs.books) == len(entries) + 1
    thumbs.release()


def test_a_thumbnail_shows_the_frame_nearest_the_weight_among_those_rendered_and_follows_each_render():
    """`Thumbnails.texture` keeps the frames a flipbook can show by weight (read once after each render,
    not per UI frame); what it picks is, independently, the argmin of |weight - w| over the shown frames
    (the first of two as near), for any mix of rendered and drafted frames and any w, the ends and ties."""
    from types import SimpleNamespace

    from evolution.studio.views import Thumbnails, _Book

    rng = np.random.default_rng(7)
    weights = np.linspace(0.0, 1.0, 17)
    book = _Book(1, None, None, None, None, [f"tex{k}" for k in range(17)])
    thumbs = SimpleNamespace(books={1: book}, weights=weights)
    assert Thumbnails.texture(thumbs, 1, 0.5) is None  # nothing rendered yet
    assert Thumbnails.texture(thumbs, 2, 0.5) is None  # no such flipbook
    ws = np.concatenate([rng.uniform(-0.1, 1.1, 200), weights, (weights[:-1] + weights[1:]) / 2])  # ties too
    for _ in range(30):
        k = int(rng.integers(17))
        if rng.random() < 0.5:
            book.done[k] = True
        else:
            book.drafted[k] = True
        book.changed()  # as Thumbnails._render does after each frame
        shown = np.flatnonzero(book.done | book.drafted)
        for w in ws:
            want = shown[np.argmin(np.abs(weights[shown] - w))]
            assert Thumbnails.texture(thumbs, 1, w) == f"tex{want}", (w, shown)
