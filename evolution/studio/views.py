"""What the studio draws with GL: the thumbnails' flipbooks and the large 3D view.

Both draw with the runtime's ``Renderer`` (toon shading, its camera) into textures
that the UI shows. Shapes come from the line's ``RegionShapes`` (positions and
recomputed normals of one motion at one weight); a preview combined with library
motions goes through the runtime's ``Blender``.

**Flipbooks.** On a software renderer a 50k-triangle frame costs ≈6 ms whatever its
size, so nine thumbnails redrawn every UI frame would take the whole frame. A
thumbnail's motion is a function of one number, its weight, so each thumbnail is
rendered once at ``frames`` weights w = k/(frames − 1) and played back (0 → 1 → 0,
or the frame nearest the shared time slider). A new generation first renders every
thumbnail at w = 1 (the whole motion: what a still should show) as a draft — one pass at
tile size without anti-aliasing, 0.6× the time of a supersampled still on a software
renderer, so the grid shows the new descendants at once — then, a few per UI frame, the
stills again anti-aliased and the other frames, nearest to the current weight first. Each flipbook
draws only the faces that can be seen from the thumbnail camera while its motion
plays (``pick.visible_faces``): the image is the same, the cost is the visible part.

**Only what moves.** Every motion of a line moves the same vertices, and only the faces
touching the line's *ring* (``RegionShapes.ring``: the support and its one-ring, whose
normals turn) can change. The rest — the static part — is drawn once per line and camera
(colour and depth kept in a framebuffer of its own); each thumbnail frame starts from a
copy of it and draws only its visible ring faces over it, depth-tested, then the
renderer's compose pass. The picture is the whole mesh's (static faces are at rest in
every frame), at the cost of the moving region (``static=False``: every visible face
drawn each frame, as before; ``mimesys bench studio`` times both).

**Framing.** The thumbnails of a grid share one camera (`grid_camera`), framed on what the
grid's motions move (each motion's vertices that move by more than a tenth of its largest
move, at rest and at weight 1) and their lines — not on the whole character: a 3 cm lid on a
head with shoulders fills the tile. A new grid keeps the camera while its region still fits
it (a drag or a pin leaves the others' pictures alone), else every flipbook is made again.
"""

from __future__ import annotations

import bisect
import time
from collections import OrderedDict

import numpy as np

from runtime.motion import BasicMotion, Library
from runtime.render import Renderer
from runtime.render.renderer import DEFAULT_COLOR

from .pick import FaceCuller, region_camera

__all__ = ["Thumbnails", "MainView", "reach", "grid_camera", "moving"]

TINT = np.float32([1.0, 0.55, 0.15, 1.0])


def picture_texture(ctx, size):
    """A texture for a picture the UI shows at its own size (thumbnails, the view), sampled nearest: at one
    texel a pixel (ImGui places images on whole pixels) the same picture as linear filtering, and a
    software rasterizer fetches one texel a pixel instead of filtering four."""
    import moderngl

    tex = ctx.texture(size, 4)
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return tex


_LENGTHS: OrderedDict = OrderedDict()  # id(motion) → (motion, (m,) its support's largest move): a grid's


def _lengths(motion: BasicMotion) -> np.ndarray:
    """(m,) float64 the largest length of each support vertex's offset over the samples (computed once per
    motion object: the grid camera, the culler and the bench ask for it again every generation)."""
    got = _LENGTHS.get(id(motion))
    if got is not None and got[0] is motion:
        return got[1]
    r = np.linalg.norm(motion.offsets.astype(np.float64), axis=2).max(axis=0)
    _LENGTHS[id(motion)] = (motion, r)
    while len(_LENGTHS) > 64:
        _LENGTHS.popitem(last=False)
    return r


def reach(motion: BasicMotion, n_vertices: int) -> np.ndarray:
    """(V,) float64 how far each vertex can move while the motion plays over [0, 1] (mesh units).

    The path is piecewise linear between its samples (and 0 at w = 0), so every position
    on it is within the largest sample's length of the rest position.
    """
    r = np.zeros(n_vertices, np.float64)
    r[motion.indices] = _lengths(motion)
    return r


def moving(motion: BasicMotion, share: float = 0.1) -> np.ndarray:
    """(k,) the vertices of `motion` that move by more than `share` of its largest move (over [0, 1])."""
    r = _lengths(motion)
    top = float(r.max(initial=0.0))
    return motion.indices[r > share * top] if top > 0.0 else motion.indices[:0]


def grid_camera(mesh, entries, aspect: float = 1.0):
    """The thumbnails' camera for `entries` [(motion, lines)]: `region_camera` of what the motions move
    (at rest and at weight 1) and of their lines' vertices.

    The motions of a grid move much the same vertices: each rest position is taken once (the framing
    depends on the points' extent, not on how often a point comes), and the normals' sum — the view's
    direction — counts each vertex once per motion or line that brings it, as one concatenation would."""
    v, nrm = mesh.vertices.astype(np.float64), mesh.normals.astype(np.float64)
    count = np.zeros(mesh.n_vertices, np.int64)
    moved = []
    for motion, lines in entries:
        ids = moving(motion)
        if ids.size:
            count[ids] += 1  # ids are unique (a motion's sorted support)
            at = np.searchsorted(motion.indices, ids)
            moved.append(v[ids] + motion.offsets[-1][at])
        for ln in lines:
            np.add.at(count, np.asarray(ln.vertices, np.int64), 1)
    if not count.any():
        return region_camera(mesh, v, nrm, aspect=aspect)
    at_rest = count > 0
    normal = (count[at_rest, None] * nrm[at_rest]).sum(0, keepdims=True)
    return region_camera(mesh, np.concatenate([v[at_rest], *moved]), normal, aspect=aspect)


def _same_framing(old, new) -> bool:
    """Whether `new` is close enough to `old` to keep the pictures drawn with `old`."""
    if old is None:
        return False
    ratio = new.distance / old.distance
    shift = float(np.linalg.norm(np.asarray(new.target) - np.asarray(old.target)))
    return 0.85 <= ratio <= 1.0 / 0.85 and shift <= 0.1 * old.distance and \
        abs(new.yaw - old.yaw) <= 5.0 and abs(new.pitch - old.pitch) <= 5.0


class _Static:
    """A line's static part under one camera: its framebuffer (colour, depth), which faces move
    (`moving` (F,) bool, `ring_faces` their indices) and a culler of those faces alone (`culler`: a
    thumbnail's faces are culled among the ring's, not among the whole mesh's)."""

    def __init__(self, shapes, moving: np.ndarray, culler: FaceCuller, fbo, objects):
        self.shapes, self.moving, self.fbo, self._objects = shapes, moving, fbo, objects
        self.ring_faces = np.flatnonzero(moving)
        self.culler = culler
        self.draft_fbo = None  # the same static part at output size, for drafts (`Thumbnails._draft_static`)

    def visible(self, reach: np.ndarray) -> np.ndarray:
        """(F',) the ring faces (mesh face indices) to draw for a motion of this `reach` (V,)."""
        return self.ring_faces[self.culler.visible(reach)]

    def release(self) -> None:
        for obj in self._objects:
            obj.release()
        self._objects = ()
        self.draft_fbo = None


class _Book:
    def __init__(self, ident: int, motion: BasicMotion, work, ibo, vao, textures: list):
        self.ident, self.motion, self.work = ident, motion, work
        self.ibo, self.vao = ibo, vao
        self.textures = textures
        self.done = np.zeros(len(textures), bool)  # rendered as the renderer renders (anti-aliased)
        self.drafted = np.zeros(len(textures), bool)  # holds a draft (no anti-aliasing), to be rendered again
        self._shown = None  # (weights, frame numbers) of the frames that can be shown; None: to be read again

    def shown(self, weights: np.ndarray) -> tuple[list[float], list[int]]:
        """The frames that can be shown (rendered or drafted), by weight, ascending: read once after a frame
        is rendered (`changed`), not on each of the UI frames between (nine tiles a frame)."""
        if self._shown is None:
            ks = np.flatnonzero(self.done | self.drafted)
            self._shown = ([float(x) for x in weights[ks]], [int(k) for k in ks])
        return self._shown

    def changed(self) -> None:
        self._shown = None

    def release(self) -> list:
        """Release the GL objects of this flipbook; its textures are handed back for reuse."""
        self.vao.release()
        self.ibo.release()
        textures, self.textures = self.textures, []
        return textures


class Thumbnails:
    """Flipbooks of the grid's individuals.

    size   : (w, h) pixels of a thumbnail
    frames : rendered weights per flipbook, w = k/(frames − 1)
    """

    def __init__(self, ctx, mesh, size: tuple[int, int] = (184, 184), frames: int = 17, static: bool = True):
        self.ctx, self.mesh = ctx, mesh
        self.size = (int(size[0]), int(size[1]))
        self.frames = int(frames)
        self._weights = np.linspace(0.0, 1.0, self.frames)
        self._weights.flags.writeable = False
        self.static = bool(static)
        self._statics: OrderedDict = OrderedDict()  # id(shapes) → _Static: a line's static part, this camera
        self.vbo = ctx.buffer(reserve=mesh.n_vertices * 24, dynamic=True)
        self.renderer = Renderer(ctx, mesh, self.vbo, size=self.size)
        self._own_vao = self.renderer.vao  # each flipbook swaps in its own; restored before release
        # a generation's stills first as drafts (one pass at tile size, no anti-aliasing: on a software
        # renderer 0.6x the time), drawn again anti-aliased before any other frame (`step`)
        self.draft = None
        if not self.renderer.direct:
            self.draft = Renderer(ctx, mesh, self.vbo, size=self.size, samples=0, supersample=1.0)
            self.draft.program = self.renderer.program  # the flipbooks' vertex arrays draw with this one
        self.books: dict[int, _Book] = {}
        self._spare: list = []  # textures of dropped flipbooks: a generation reuses them
        self.cam = None  # the grid's camera (grid_camera), and its culler
        self._culler: FaceCuller | None = None
        self.rendered = 0  # thumbnail frames rendered so far
        self._complete = False  # every book's every frame done, as last found (`complete`)
        self.faces_drawn: list[float] = []  # share of the mesh's faces each flipbook draws
        self.reframed = 0  # how many times the grid got a new camera

    @property
    def weights(self) -> np.ndarray:
        return self._weights

    def framing(self) -> dict | None:
        """The grid camera (for layout.json): target, distance, yaw, pitch."""
        c = self.cam
        return None if c is None else {"target": [float(x) for x in c.target], "distance": float(c.distance),
                                       "yaw": float(c.yaw), "pitch": float(c.pitch), "fov": float(c.fov)}

    def set_grid(self, entries) -> list[int]:
        """Show `entries` [(ident, motion, shapes, lines)]; returns the idents that got a new flipbook."""
        self._complete = False
        cam = grid_camera(self.mesh, [(m, lines) for _, m, _, lines in entries], self.size[0] / self.size[1])
        if not _same_framing(self.cam, cam):
            self.cam, self.reframed = cam, self.reframed + 1
            # the whole mesh's culler only for whole-mesh flipbooks: over their static part, a thumbnail's faces
            # are culled among the ring's (`_Static.culler`), and the static part is drawn once, unculled
            self._culler = None if self.static else FaceCuller(self.mesh.vertices, self.mesh.faces, cam,
                                                               self.size[0] / self.size[1])
            for ident in list(self.books):  # drawn with the old camera
                self._spare.extend(self.books.pop(ident).release())
            self._drop_statics()
        keep = {ident for ident, _, _, _ in entries}
        for ident in [i for i in self.books if i not in keep]:
            self._spare.extend(self.books.pop(ident).release())
        new = []
        for ident, motion, shapes, _ in entries:
            if ident in self.books and self.books[ident].motion is motion:
                continue
            if ident in self.books:
                self._spare.extend(self.books.pop(ident).release())
            r_motion = reach(motion, self.mesh.n_vertices)
            if self.static:  # the static part is drawn once (`_static_of`): only the ring's faces here
                faces = self._static_of(shapes).visible(r_motion)
            else:
                faces = self._culler.visible(r_motion)
            self.faces_drawn.append(faces.size / self.mesh.n_faces)
            ibo = self.ctx.buffer(self.mesh.faces[faces].astype(np.uint32).tobytes())
            r = self.renderer
            vao = self.ctx.vertex_array(
                r.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"), (r.color_buffer, "4f", "in_color")],
                index_buffer=ibo, index_element_size=4)
            textures = [self._spare.pop() if self._spare else picture_texture(self.ctx, self.size)
                        for _ in range(self.frames)]
            self.books[ident] = _Book(ident, motion, shapes, ibo, vao, textures)
            new.append(ident)
        return new

    def _render(self, jobs: list[tuple[_Book, int]], draft: bool = False) -> None:
        """Render flipbook frames [(book, k)] (`draft`: without anti-aliasing, marked to be rendered again);
        shapes on one support are computed in one batch."""
        self._complete = False
        by_support: dict[int, list[tuple[_Book, int]]] = {}
        for book, k in jobs:
            by_support.setdefault(id(book.work), []).append((book, k))
        w = self.weights
        draft = draft and self.draft is not None
        r = self.draft if draft else self.renderer
        for group in by_support.values():
            work = group[0][0].work
            static = self._static_of(work) if self.static else None
            over = None if static is None else self._draft_static(static) if draft else static.fbo
            shapes = work.vertices([b.motion for b, _ in group], [w[k] for _, k in group])
            for (book, k), shape in zip(group, shapes):
                self.vbo.write(shape)
                if over is None:
                    own, r.vao = r.vao, book.vao
                    try:
                        out = r.render(self.cam)
                    finally:
                        r.vao = own
                else:
                    out = r.render(self.cam, over=over, vao=book.vao)
                self.ctx.copy_framebuffer(book.textures[k], out)
                book.done[k], book.drafted[k] = not draft, draft
                book.changed()
                self.rendered += 1

    def _static_of(self, shapes) -> "_Static":
        """The static part of `shapes`' line under the grid camera: drawn once (the faces that touch no ring
        vertex, at rest; not culled on the CPU: drawn once, the GL's own clipping and back-face culling cost
        less than culling the whole mesh), its colour and depth kept; `moving` (F,) bool marks the faces a
        thumbnail frame draws over it."""
        got = self._statics.get(id(shapes))
        if got is not None and got.shapes is shapes:
            return got
        mesh = self.mesh
        ring = np.zeros(mesh.n_vertices, bool)
        ring[shapes.ring] = True
        moving = ring[mesh.faces].any(axis=1)
        culler = FaceCuller(mesh.vertices, mesh.faces[moving], self.cam, self.size[0] / self.size[1])
        fbo, objects = self._draw_static(self.renderer, moving, shapes)
        self._statics.pop(id(shapes), None)
        got = self._statics[id(shapes)] = _Static(shapes, moving, culler, fbo, objects)
        while len(self._statics) > 4:
            self._statics.popitem(last=False)[1].release()
        return got

    def _draft_static(self, static: "_Static"):
        """`static`'s part at tile size for the draft renderer: drawn on its first draft (the same faces)."""
        if static.draft_fbo is None:
            static.draft_fbo, objects = self._draw_static(self.draft, static.moving, static.shapes)
            static._objects = (*static._objects, *objects)
        return static.draft_fbo

    def _draw_static(self, r: Renderer, moving: np.ndarray, shapes):
        """(framebuffer, its objects): the faces not in `moving` (F,) bool drawn at rest by `r` under the grid
        camera, its colour and depth kept (`Renderer.keep_target`)."""
        mesh, ctx = self.mesh, self.ctx
        ibo = ctx.buffer(mesh.faces[~moving].astype(np.uint32).tobytes())
        vao = ctx.vertex_array(r.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"), (r.color_buffer, "4f", "in_color")],
                               index_buffer=ibo, index_element_size=4)
        self.vbo.write(shapes.rest6)
        r.render(self.cam, vao=vao)  # leaves the static part (colour and depth) in r.target
        try:
            return r.keep_target()
        finally:
            vao.release()
            ibo.release()

    def _drop_statics(self) -> None:
        for st in self._statics.values():
            st.release()
        self._statics.clear()

    def prime(self) -> None:
        """Render the w = 1 frame of every flipbook that lacks it (a new generation's stills), as drafts where
        the renderer anti-aliases (`step` renders them again first)."""
        last = self.frames - 1
        self._render([(b, last) for b in self.books.values() if not (b.done[last] or b.drafted[last])], draft=True)

    def step(self, budget_s: float, w_now: float, clock=time.perf_counter) -> int:
        """Render missing frames — drafts again first, then the others nearest to `w_now` — until `budget_s`
        is spent; returns how many."""
        start = clock()
        count = 0
        order = np.argsort(np.abs(self.weights - w_now), kind="stable")
        while count == 0 or clock() - start < budget_s:  # at least one frame per call
            job = next(((b, int(k)) for b in self.books.values() for k in np.flatnonzero(b.drafted & ~b.done)), None)
            if job is None:
                for book in self.books.values():
                    missing = [k for k in order if not book.done[k]]
                    if missing:
                        job = (book, int(missing[0]))
                        break
            if job is None:
                break
            self._render([job])
            count += 1
        return count

    def complete(self) -> bool:
        """Every frame of every flipbook rendered, anti-aliased (no draft left). Asked every UI frame:
        once found, kept until the grid changes or a frame is rendered."""
        if not self._complete:
            self._complete = all(b.done.all() for b in self.books.values())
        return self._complete

    def texture(self, ident: int, w: float):
        """The texture of the rendered frame (or draft) nearest weight w (of two as near, the lower), or None."""
        book = self.books.get(ident)
        if book is None:
            return None
        ws, ks = book.shown(self.weights)  # the weights ascend (linspace)
        if not ks:
            return None
        i = bisect.bisect_left(ws, w)
        if i == len(ws) or (i > 0 and w - ws[i - 1] <= ws[i] - w):
            i -= 1
        return book.textures[ks[i]]

    def release(self) -> None:
        for b in self.books.values():
            self._spare.extend(b.release())
        self.books.clear()
        self._drop_statics()
        for t in self._spare:
            t.release()
        self._spare = []
        self.renderer.vao = self._own_vao
        if self.draft is not None:
            self.draft.program = None  # the renderer's: released with it (the draft's own went with its objects)
            self.draft.release()
        self.renderer.release()
        self.vbo.release()


class _Wireframe:
    """A vertex array that draws its triangles as lines: only the character's pass, not the
    renderer's compose pass, is drawn in wireframe."""

    def __init__(self, ctx, vao):
        self.ctx, self.vao = ctx, vao

    def render(self, mode, *args, **kwargs):
        self.ctx.wireframe = True
        try:
            self.vao.render(mode, *args, **kwargs)
        finally:
            self.ctx.wireframe = False


class MainView:
    """The large view: one shape (or two side by side) into textures, the support tinted.

    size : (w, h) pixels of the whole view
    """

    def __init__(self, ctx, mesh, size: tuple[int, int] = (640, 480)):
        self.ctx, self.mesh = ctx, mesh
        self.size = (int(size[0]), int(size[1]))
        v = mesh.n_vertices
        self.vbo = ctx.buffer(reserve=v * 24, dynamic=True)
        self.vbo.write(np.ascontiguousarray(np.concatenate([mesh.vertices, mesh.normals], axis=1), np.float32))
        self.base_colors = (mesh.colors if mesh.colors is not None else
                            np.tile(np.float32(DEFAULT_COLOR), (v, 1))).astype(np.float32)
        self.tint = ctx.buffer(self.base_colors.tobytes(), dynamic=True)
        self._renderers: dict[tuple[int, int], tuple[Renderer, object, object]] = {}
        self.camera = None  # shared by both halves; made by the first renderer
        self._tinted_for = None
        self._blend = None  # (key, Blender) of a preview with library motions
        self._cache: OrderedDict = OrderedDict()  # key → texture: frames already drawn
        self.half_backoff = 1.6  # a half-width picture (comparison) looks from this much farther
        self._subsets: dict = {}  # (size, faces) → vertex arrays of a subset of the faces
        self.renders = 0

    def _renderer(self, size):
        got = self._renderers.get(size)
        if got is None:
            r = Renderer(self.ctx, self.mesh, self.vbo, size=size)
            tinted = self.ctx.vertex_array(
                r.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"), (self.tint, "4f", "in_color")],
                index_buffer=r.index_buffer, index_element_size=4)
            got = self._renderers[size] = (r, r.vao, tinted)
            if self.camera is None:
                self.camera = r.camera
        return got

    def set_tint(self, motion: BasicMotion | None) -> None:
        """Tint the support of `motion`: lightly everywhere it reaches, strongly where it moves most."""
        key = None if motion is None else id(motion)
        if key == self._tinted_for:
            return
        colors = self.base_colors.copy()
        if motion is not None and motion.support:
            amount = np.linalg.norm(motion.offsets[-1].astype(np.float64), axis=1)
            strength = 0.12 + 0.45 * amount / max(float(amount.max()), 1e-30)
            s = strength[:, None].astype(np.float32)
            colors[motion.indices] = (1.0 - s) * colors[motion.indices] + s * TINT
            colors[motion.indices, 3] = self.base_colors[motion.indices, 3]
        self.tint.write(colors.tobytes())
        self._tinted_for = key

    def blended(self, motions: list[BasicMotion], weights) -> np.ndarray:
        """(V, 6) float32 through the runtime's Blender: a motion with library motions."""
        key = tuple(id(m) for m in motions)
        if self._blend is None or self._blend[0] != key:
            from runtime.blend import Blender

            named = [BasicMotion(f"m{i}_{m.name}", m.indices, m.offsets, clamp=m.clamp) for i, m in enumerate(motions)]
            self._blend = (key, Blender(self.mesh, Library(self.mesh.n_vertices, named), backend="cpu"))
        blender = self._blend[1]
        blender.update(np.asarray(weights, np.float64))
        return blender.vertices()

    def view_camera(self, half: bool = False):
        """The camera a picture is drawn with: the view's, backed off for a half-width picture."""
        if not half or self.camera is None:
            return self.camera
        from dataclasses import replace

        return replace(self.camera, distance=self.camera.distance * self.half_backoff)

    CACHE = 48  # frames kept: a whole play (17 weights) of a view and its comparison, and some

    def cached(self, key):
        """The texture drawn earlier under `key` (a hashable description of everything drawn), or None."""
        tex = self._cache.get(key)
        if tex is not None:
            self._cache.move_to_end(key)
        return tex

    def _subset(self, size, faces: np.ndarray):
        """(plain, tinted) vertex arrays drawing only `faces` (F',) — pieces hidden while picking."""
        key = (size, faces.size, hash(faces.tobytes()))
        got = self._subsets.get(key)
        if got is None:
            r, _, _ = self._renderer(size)
            ibo = self.ctx.buffer(self.mesh.faces[faces].astype(np.uint32).tobytes())
            made = [self.ctx.vertex_array(r.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"), (colors, "4f", "in_color")],
                                          index_buffer=ibo, index_element_size=4)
                    for colors in (r.color_buffer, self.tint)]
            got = self._subsets[key] = (made[0], made[1], ibo)
            while len(self._subsets) > 4:
                old = self._subsets.pop(next(iter(self._subsets)))
                for obj in old:
                    obj.release()
        return got[0], got[1]

    def draw(self, shape: np.ndarray | None, *, key, half: bool = False, tinted: bool = True,
             wireframe: bool = False, faces: np.ndarray | None = None):
        """Render `shape` (V, 6) (None: the rest pose) and keep it under `key`; returns the texture.
        faces: (F',) the faces to draw (None: all).

        The key must describe the picture (shape, weight, camera, size, flags): a view that does
        not change, or plays the same weights again, is then shown without drawing.
        """
        w, h = self.size
        size = (w // 2, h) if half else (w, h)
        r, plain, tint = self._renderer(size)
        if faces is not None:
            plain, tint = self._subset(size, np.asarray(faces, np.int64))
        if shape is None:
            shape = np.concatenate([self.mesh.vertices, self.mesh.normals], axis=1)
        self.vbo.write(np.ascontiguousarray(shape, np.float32))
        vao = tint if tinted else plain
        own = r.vao
        r.vao = _Wireframe(self.ctx, vao) if wireframe else vao
        ctx = self.ctx
        try:
            out = r.render(self.view_camera(half))
        finally:
            r.vao = own
        self.renders += 1
        tex = None
        if len(self._cache) >= self.CACHE:
            old_key, tex = self._cache.popitem(last=False)
            if tex.size != size:
                tex.release()
                tex = None
        if tex is None:
            tex = picture_texture(ctx, size)
        ctx.copy_framebuffer(tex, out)
        self._cache[key] = tex
        return tex

    def release(self) -> None:
        for objects in self._subsets.values():
            for obj in objects:
                obj.release()
        self._subsets.clear()
        for r, plain, tint in self._renderers.values():
            r.vao = plain
            tint.release()
            r.release()
        for t in self._cache.values():
            t.release()
        self._cache.clear()
        self.tint.release()
        self.vbo.release()
