"""What a person sees in the studio: small rendered views of a motion, and a model of seeing.

A simulated user that is to be honest about what a person can know (issue 12) is handed
pictures, not vertices. This module makes those pictures and models how they are seen.

**Pictures (``Perceiver``).** A displaced mesh is drawn with the runtime's ``Renderer``
(toon shading, its lights) from the studio's thumbnail camera (``pick.line_camera``:
between the front and the lines' mean normal, framing the lines' neighbourhood; for
several lines, their union) and from the same camera turned about the vertical axis
(``VIEWS``: "right" = 40° to the character's left side, as a person orbits the 3D view
to check depth). Images are small (``size``, default 128 px square), RGB float32 in
[0, 1]. One GL context, one renderer and one vertex buffer serve every picture (on
llvmpipe a 128-px picture of the 2,562-vertex head costs ~2 ms).

*Skin texture (a choice).* Toon shading of a smooth surface hides a slide along it: a
lip corner moved sideways on a sphere changes nothing but the shading's slow gradient.
The studio shows a wireframe for that; here the surface carries a pattern fixed to the
rest positions (``skin_colors``: the rig's colour times 1 ± ``contrast`` of a sum of three
sines of the rest coordinates with period ``period``·d_max), so sliding skin is seen as a
moving pattern, as a wireframe shows it. ``texture="plain"`` draws the rig's colours.

*Main points.* The studio draws each main point as a dot on the shape; ``Views.points``
holds their pixel positions (x right, y down) in each view, so a user can look at the
picture *where* each point is. A target (an expression someone has in mind) has no main
points drawn: its ``Views.points`` is None.

**Seeing (``Perception``).** Comparing two pictures a and b of the same view:

1. per-look noise: each pixel of each picture gets Gaussian noise of sd ``pixel_noise``
   (fresh noise every look: a person never sees the same thing twice);
2. acuity: the signed difference is blurred by a Gaussian of sd ``blur`` pixels;
3. just-noticeable difference: the local difference |G∗(a − b)| (mean over RGB) is seen
   only above ``jnd``: d' = max(d − jnd, 0) (Weber's law in intensity is not modelled —
   the pictures are all of one skin under one light);
4. how wrong overall: the mean of d' over pixels and views, times a log-normal
   judgement error of sd ``judgement_noise`` (magnitude estimates scatter by ~5–10 %);
5. how wrong near main point j: the mean of d' weighted by a Gaussian window (sd
   ``window`` × the screen distance to the nearest other main point, ≥ 3 px) around the
   point as drawn on the individual *and* around its rest position (where the target's
   feature starts), with the same judgement error.

Two overall judgements within the Weber fraction ``weber`` of each other look alike
(``Perception.better``). Values here are defaults of our choosing: the paper does not
model its users.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import scipy.ndimage
import scipy.sparse

from runtime.render.renderer import DEFAULT_COLOR

from .errors import EvolutionError
from .studio.pick import line_camera, project

__all__ = ["VIEWS", "Views", "Look", "Perception", "Perceiver", "skin_colors"]

VIEWS: dict[str, float] = {"front": 0.0, "right": 40.0, "left": -40.0, "side": 90.0}  # yaw offsets, degrees


@dataclass(frozen=True, eq=False)
class Views:
    """What is on screen of one shape.

    images : (n, H, W, 3) float32 RGB in [0, 1], one per view, top row first (read-only)
    points : (n, k, 2) float64 pixel positions of the main points as drawn, or None (a target)
    """

    images: np.ndarray
    points: np.ndarray | None = None

    def __post_init__(self) -> None:
        img = np.array(self.images, np.float32)  # a copy: a Views never shares memory with a caller's array
        if img.ndim != 4 or img.shape[-1] != 3:
            raise EvolutionError(f"views: images must have shape (n, H, W, 3), got {img.shape}")
        img.setflags(write=False)
        object.__setattr__(self, "images", img)
        if self.points is not None:
            pts = np.array(self.points, np.float64)
            pts.setflags(write=False)
            object.__setattr__(self, "points", pts)

    @property
    def n_views(self) -> int:
        return int(self.images.shape[0])


@dataclass(frozen=True)
class Look:
    """One look comparing a picture with the wanted one: overall (float) and near each main point (k,)."""

    total: float
    regions: np.ndarray


@dataclass(frozen=True)
class Perception:
    """How a person sees differences between pictures (see the module docstring)."""

    blur: float = 1.0
    jnd: float = 0.02
    pixel_noise: float = 0.01
    judgement_noise: float = 0.03
    weber: float = 0.05
    window: float = 0.4

    def __post_init__(self) -> None:
        for name in ("blur", "jnd", "pixel_noise", "judgement_noise", "weber", "window"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise EvolutionError(f"perception: {name} must be a finite number >= 0, got {v!r}")

    def noisier(self, factor: float) -> "Perception":
        """The same person seeing `factor` times as noisily (pixel and judgement noise)."""
        return replace(self, pixel_noise=self.pixel_noise * factor, judgement_noise=self.judgement_noise * factor)

    def seen_difference(self, a: Views, b: Views, rng: np.random.Generator) -> np.ndarray:
        """(n, H, W) float32 the difference seen between two pictures, after noise, blur and JND."""
        if a.images.shape != b.images.shape:
            raise EvolutionError(f"perception: pictures of shapes {a.images.shape} and {b.images.shape} cannot be compared")
        diff = a.images.astype(np.float32) - b.images
        if self.pixel_noise > 0.0:  # both pictures are looked at anew: the noise of their difference
            diff = diff + rng.normal(0.0, self.pixel_noise * math.sqrt(2.0), diff.shape).astype(np.float32)
        if self.blur > 0.0:
            diff = scipy.ndimage.gaussian_filter(diff, sigma=(0.0, self.blur, self.blur, 0.0), mode="nearest",
                                                 truncate=3.0)
        d = np.abs(diff).mean(axis=-1)
        return np.maximum(d - self.jnd, 0.0)

    def _judge(self, value, rng: np.random.Generator):
        if self.judgement_noise <= 0.0:
            return value
        return value * np.exp(rng.normal(0.0, self.judgement_noise, np.shape(value)))

    def look(self, seen: Views, wanted: Views, rng: np.random.Generator, windows: np.ndarray | None = None) -> Look:
        """Compare `seen` (an individual on screen) with `wanted` (the target's pictures).

        windows : (n, k, H, W) float32 region weights per view and main point
                  (``Perceiver.windows``); None gives no regions (k = 0)
        """
        d = self.seen_difference(seen, wanted, rng)
        total = float(self._judge(float(d.mean()) * 100.0, rng))
        if windows is None:
            return Look(total, np.zeros(0))
        w = np.asarray(windows, np.float32)
        num = np.einsum("nkhw,nhw->k", w, d)
        den = np.maximum(w.sum(axis=(0, 2, 3)), 1e-12)
        regions = np.asarray(self._judge(100.0 * num / den, rng), np.float64)
        return Look(total, regions)

    def better(self, a: float, b: float) -> bool:
        """Whether a dissimilarity a is seen as clearly less than b (beyond the Weber fraction)."""
        return a < b * (1.0 - self.weber)


def skin_colors(mesh, period: float = 0.06, contrast: float = 0.3) -> np.ndarray:
    """(V, 4) float32 sRGB-encoded vertex colours: the rig's colours times a pattern fixed to the
    rest positions (1 + contrast·(sin x' + sin y' + sin z')/3, x' = 2π·x/(period·d_max))."""
    if mesh.colors is not None:
        from runtime.mesh import linear_to_srgb

        base = np.array(mesh.colors, np.float64)
        base[:, :3] = linear_to_srgb(base[:, :3])
    else:
        base = np.tile(np.array(DEFAULT_COLOR, np.float64), (mesh.n_vertices, 1))
    x = mesh.vertices.astype(np.float64) * (2.0 * math.pi / (period * float(mesh.d_max)))
    pattern = 1.0 + contrast * np.sin(x).sum(axis=1) / 3.0
    out = base.copy()
    out[:, :3] = np.clip(base[:, :3] * pattern[:, None], 0.0, 1.0)
    return out.astype(np.float32)


class Perceiver:
    """Draws shapes of a search space as the studio shows them, and sees them (``perception``).

    space      : a MotionSpace (its mesh, lines, main points, ``dense`` and ``main_ends``)
    size       : pixels of a (square) picture
    views      : names from ``VIEWS``
    texture    : "stripes" (a pattern fixed to the skin, see ``skin_colors``) or "plain"
    ctx        : a moderngl context to draw in (None: a headless EGL context of its own)

    ``show(genome)`` is what the studio puts on screen for an individual; ``picture``
    draws any displacement (V, 3) — the harness uses it for the target a person has in
    mind, the user never calls it with vertex data it was not given.
    """

    def __init__(self, space, *, size: int = 128, views=("front", "right"), texture: str = "stripes",
                 perception: Perception | None = None, ctx=None, supersample: float | None = None):
        from runtime.render import Renderer

        unknown = [v for v in views if v not in VIEWS]
        if unknown or not views:
            raise EvolutionError(f"perceiver: unknown view {unknown[0] if unknown else None!r} "
                                 f"(expected some of {', '.join(VIEWS)})")
        if texture not in ("stripes", "plain"):
            raise EvolutionError(f"perceiver: texture must be 'stripes' or 'plain', got {texture!r}")
        if not 16 <= int(size) <= 1024:
            raise EvolutionError(f"perceiver: size must be 16–1024 pixels, got {size}")
        self.space = space
        self.mesh = mesh = space.mesh
        self.size = int(size)
        self.view_names = tuple(views)
        self.perception = perception or Perception()
        self._own_ctx = None
        if ctx is None:
            from runtime.render.context import HeadlessContext

            self._own_ctx = HeadlessContext((self.size, self.size))
            ctx = self._own_ctx.ctx
        self.ctx = ctx
        lines_vertices = np.unique(np.concatenate([np.asarray(line.vertices) for line in space.lines]))
        front = line_camera(mesh, SimpleNamespace(vertices=lines_vertices), aspect=1.0)
        self.cameras = [replace(front, yaw=(front.yaw + VIEWS[v]) % 360.0) for v in self.view_names]
        self.vbo = ctx.buffer(reserve=mesh.n_vertices * 24, dynamic=True)
        ss = supersample
        self.renderer = Renderer(ctx, mesh, self.vbo, size=(self.size, self.size), samples=0 if ss else None,
                                 supersample=ss)
        r = self.renderer
        self._plain_vao = r.vao
        colors = skin_colors(mesh) if texture == "stripes" else None
        self._colors = None
        if colors is not None:
            self._colors = ctx.buffer(colors.tobytes())
            r.vao = ctx.vertex_array(r.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"),
                                                 (self._colors, "4f", "in_color")],
                                     index_buffer=r.index_buffer, index_element_size=4)
        faces = mesh.faces.astype(np.int64)
        nf = faces.shape[0]
        self._faces = faces
        self._incidence = scipy.sparse.csr_matrix(
            (np.ones(3 * nf, np.float64), (faces.ravel(), np.repeat(np.arange(nf), 3))), shape=(mesh.n_vertices, nf))
        self._rest = mesh.vertices.astype(np.float64)
        self.rest_points = self._project(self._rest[np.asarray(space.main_vertices)])
        self.spacing = self._spacing(self.rest_points)
        self._grid = np.mgrid[0:self.size, 0:self.size].astype(np.float32)  # (2, H, W): y, x pixel centres
        self.renders = 0

    # ------------------------------------------------------------------ geometry
    def _project(self, points: np.ndarray) -> np.ndarray:
        """(n, N, 2) float64 pixel positions (x right, y down, pixel centres at +0.5) of points (N, 3)."""
        rect = (0.0, 0.0, float(self.size), float(self.size))
        return np.stack([project(cam, rect, points)[0] for cam in self.cameras])

    def _spacing(self, pts: np.ndarray) -> np.ndarray:
        """(n, k) screen distance from each main point to the nearest other one (≥ 3 px)."""
        n, k, _ = pts.shape
        if k < 2:
            return np.full((n, k), 0.25 * self.size)
        d = np.linalg.norm(pts[:, :, None] - pts[:, None], axis=-1)
        d[:, np.arange(k), np.arange(k)] = np.inf
        return np.maximum(d.min(axis=2), 3.0)

    def windows(self, points: np.ndarray | None) -> np.ndarray:
        """(n, k, H, W) float32 weights of the region around each main point: a Gaussian at its
        drawn position `points` (n, k, 2) and one at its rest position (the larger of the two)."""
        sd = np.maximum(self.perception.window * self.spacing, 3.0)[..., None, None]  # (n, k, 1, 1)
        gy, gx = self._grid[0] + 0.5, self._grid[1] + 0.5

        def bump(p):
            return np.exp(-((gx - p[..., 0, None, None]) ** 2 + (gy - p[..., 1, None, None]) ** 2) / (2.0 * sd**2))

        rest = bump(self.rest_points)
        return (rest if points is None else np.maximum(rest, bump(np.asarray(points)))).astype(np.float32)

    def _shape6(self, displacement: np.ndarray) -> np.ndarray:
        """(V, 6) float32 positions and the runtime's area-weighted unit normals of the displaced mesh."""
        pos = self._rest + displacement
        tri = pos[self._faces]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n = self._incidence @ fn
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.where(length > 0, n / np.maximum(length, 1e-300), np.array([0.0, 0.0, 1.0]))
        return np.ascontiguousarray(np.concatenate([pos, n], axis=1), np.float32)

    # ------------------------------------------------------------------ pictures
    def picture(self, displacement: np.ndarray) -> Views:
        """The views of the mesh displaced by `displacement` (V, 3) mesh units; no main points drawn."""
        disp = np.asarray(displacement, np.float64)
        if disp.shape != (self.mesh.n_vertices, 3):
            raise EvolutionError(f"perceiver: a displacement must have shape ({self.mesh.n_vertices}, 3), got {disp.shape}")
        if not np.isfinite(disp).all():
            raise EvolutionError("perceiver: the displacement has non-finite values")
        self.vbo.write(self._shape6(disp))
        images = np.empty((len(self.cameras), self.size, self.size, 3), np.float32)
        for i, cam in enumerate(self.cameras):
            self.renderer.render(cam)
            images[i] = self.renderer.read()[..., :3] * np.float32(1.0 / 255.0)
            self.renders += 1
        return Views(images)

    def show(self, genome) -> Views:
        """What the studio shows of an individual: its pictures and its main points as drawn."""
        space = self.space
        disp = space.dense(genome)
        views = self.picture(disp)
        ends = self._rest[np.asarray(space.main_vertices)] + np.asarray(space.main_ends(genome), np.float64)
        return Views(views.images, self._project(ends))

    def rest(self) -> Views:
        """The rest pose on screen (main points at rest)."""
        return Views(self.picture(np.zeros((self.mesh.n_vertices, 3))).images, self.rest_points)

    def release(self) -> None:
        r = self.renderer
        if self._colors is not None:
            r.vao.release()
            r.vao = self._plain_vao
            self._colors.release()
            self._colors = None
        r.release()
        self.vbo.release()
        if self._own_ctx is not None:
            self._own_ctx.release()
            self._own_ctx = None

    def __enter__(self) -> "Perceiver":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
