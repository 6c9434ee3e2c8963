"""Realistic target motions for tests and benchmarks (issue 12, point 2): motions not drawn
from the genome space.

A :class:`TargetCase` is a rig (a directory ``runtime.rig.load_rig`` reads), the lines a
search starts from, and a target displacement (V, 3) float64 in mesh units — geometry,
as an animator's sculpt or a real blend shape would hand it over, never a genome.

Cases
-----
- ``head_cases(directory)``: procedural sculpts on the synthetic head
  (``evolution.synthetic.head(24)``, 5,762 vertices; x = left/right, the character's
  left is +x; y = up; z = front): ``smile``, ``brow_raise`` (both), ``brow_raise_l``,
  ``lid_close`` (both), ``mouth_open``. The rig (``head_rig``) has the lines lip_upper,
  lip_lower, mouth (closed), cheek_l/r, brow_l/r, lid_l/r.
- ``frog_cases()``: the same kinds on the bundled Frog (34,080 vertices), placed from the
  rest positions of its lines (mouth, cheek_l/r, brow_l/r, eye_l/r).
- ``real_cases(cache)``: real blend shapes from other tools, fetched by
  tests/data/fetch_blendshapes.sh — the Khronos AnimatedMorphCube's "thin" and "angle"
  targets and two limb motions of Irrlicht's Sydney (Quake II MD2 key frames).

How the procedural fields are made (the paper has no such targets; these are our choices)
----------------------------------------------------------------------------------------
Each is a sum of *bumps*: a direction field times a weight ``W(r)``, with ``W`` Wendland's
C2 function ``(1 − r)⁴ (4r + 1)`` (1 at r = 0, 0 from r = 1 on: a compact support, so a
field is exactly zero away from its region). ``r`` is an anisotropic geodesic distance:
the shortest edge-path distance ``g`` from the bump's source vertices (scipy Dijkstra,
bounded by the largest radius) divided by a radius that depends on the direction ``u``
(unit, in space) from the nearest source, one radius per half-axis:
``r = g · sqrt(Σ_i (u_i / ρ_i(sign u_i))²)`` — e.g. a smile's corner pull reaches further
towards the cheek (+y) than towards the chin (−y). Edge paths rather than heat: a target
needs no exact geodesics, only a distance that is continuous, 1-Lipschitz along edges,
component-aware (the Frog's eyeballs are separate components and never move) and
cheap; the space distance would leak across the Frog's closed mouth between the lips.
Directions are projected into the rest surface's tangent plane where skin slides (brow
lift, corner pull) and kept as they are where it bulges (cheek). Symmetric motions are
built on the left (+x) and mirrored with ``evolution.synthetic.mirror_map``, so they are
mirror-symmetric to float64 rounding.

Rigs are cached: ``head_rig`` and the real cases write a directory once and reuse it while
its rig.toml is the one they would write (a directory is built aside and renamed in, so
a crash leaves no half-written rig).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra

from runtime.mesh import Mesh, vertex_normals

from .errors import EvolutionError
from .lines import edge_graph, trace_line
from .synthetic import head, mirror_map, nearest_vertex, write_obj, write_rig

__all__ = [
    "TargetCase", "head_rig", "head_cases", "frog_cases", "real_cases", "all_cases", "write_target_obj",
    "wendland", "bump", "band", "Radii", "HEAD_LINES", "blendshape_cache",
]

log = logging.getLogger(__name__)

MIRROR_X = np.array([-1.0, 1.0, 1.0])


@dataclass(frozen=True, eq=False)
class TargetCase:
    """One target motion on one rig.

    name         : "<rig>/<motion>", e.g. "head/smile"
    kind         : "smile" | "brow_raise" | "lid_close" | "mouth_open" | "real"
    rig          : rig directory (``runtime.rig.load_rig(rig)``)
    lines        : the line(s) a one-line search uses, e.g. ("lip_upper",)
    lines_multi  : the lines a several-line search uses, e.g. ("lip_upper", "lip_lower", "cheek_l", "cheek_r")
    displacement : (V, 3) float64 target displacement of the rig's mesh, mesh units
    source       : how it was made, where the data came from
    """

    name: str
    kind: str
    rig: Path
    lines: tuple[str, ...]
    lines_multi: tuple[str, ...]
    displacement: np.ndarray
    source: str

    def magnitude(self, d_max: float) -> float:
        """max_v |displacement_v| / d_max."""
        return float(np.linalg.norm(self.displacement, axis=1).max() / d_max)

    @property
    def support(self) -> int:
        """How many vertices move (|displacement| > 0)."""
        return int(np.count_nonzero(np.linalg.norm(self.displacement, axis=1)))


# --------------------------------------------------------------------------------------
# bumps: compact, anisotropic, geodesic


def wendland(r: np.ndarray) -> np.ndarray:
    """Wendland's C2 function (1 − r)⁴ (4r + 1) for 0 ≤ r < 1, 0 from 1 on; (n,) → (n,) float64."""
    r = np.asarray(r, np.float64)
    s = np.clip(1.0 - r, 0.0, None)
    return s**4 * (4.0 * r + 1.0)


@dataclass(frozen=True)
class Radii:
    """Half-axis radii (mesh units) of an anisotropic bump: (towards −axis, towards +axis) per axis."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]

    @classmethod
    def round(cls, r: float) -> "Radii":
        return cls((r, r), (r, r), (r, r))

    @property
    def largest(self) -> float:
        return float(max(*self.x, *self.y, *self.z))

    @property
    def smallest(self) -> float:
        return float(min(*self.x, *self.y, *self.z))

    def array(self) -> np.ndarray:
        """(2, 3): row 0 the radii towards −x, −y, −z, row 1 towards +x, +y, +z."""
        return np.array([[self.x[0], self.y[0], self.z[0]], [self.x[1], self.y[1], self.z[1]]], np.float64)


def _geodesic(mesh: Mesh, sources, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Edge-path distance from the nearest of `sources` and which source it is: (V,) float64
    (inf beyond `limit` or on other components), (V,) int64 (−1 where inf)."""
    src = np.unique(np.asarray(sources, np.int64))
    dist, _, nearest = dijkstra(edge_graph(mesh), directed=False, indices=src, limit=float(limit),
                                min_only=True, return_predecessors=True)
    return dist, np.asarray(nearest, np.int64)


def bump(mesh: Mesh, sources, radii: Radii) -> np.ndarray:
    """(V,) float64 weight in [0, 1]: W(r) with r the anisotropic geodesic distance from the
    nearest of `sources` (vertex ids) — 1 on the sources, 0 from r = 1 on (module docstring)."""
    v = mesh.vertices.astype(np.float64)
    g, nearest = _geodesic(mesh, sources, radii.largest)
    out = np.zeros(mesh.n_vertices)
    ok = np.isfinite(g)
    u = v[ok] - v[nearest[ok]]
    n = np.linalg.norm(u, axis=1, keepdims=True)
    u = np.divide(u, n, out=np.zeros_like(u), where=n > 0)
    rho = np.where(u > 0, radii.array()[1], radii.array()[0])  # (k, 3) the radius of each half-axis
    r = g[ok] * np.sqrt(((u / rho) ** 2).sum(axis=1))
    out[ok] = wendland(r)
    return out


def band(mesh: Mesh, sources, below: float, above: float, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(V,) float64 weight in [0, 1] round a line of `sources` (vertex ids, in line order):
    W(g / ρ), g the edge-path distance from the nearest source and ρ running smoothly from
    `below` to `above` with the height h of a vertex over the line, over −t..t, t = min(below, above).

    h = (v − Y(v))·up, Y(v) a Gaussian-weighted mean of the source positions (σ = twice the
    line's median edge): smooth in v. Not `bump` with per-axis radii, and not the height over
    the nearest source: both jump where the nearest source changes (the direction to it swings
    within each source's cell; its height steps by the line's rise, large where a lip turns
    into its corner), and a strongly anisotropic radius turns such jumps into streaks."""
    src = np.asarray(sources, np.int64)
    g, _ = _geodesic(mesh, src, max(below, above))
    out = np.zeros(mesh.n_vertices)
    ok = np.flatnonzero(np.isfinite(g))
    v = mesh.vertices.astype(np.float64)
    p = v[src]
    sigma = 2.0 * float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(src) > 1 else max(below, above)
    d2 = ((v[ok, None, :] - p[None]) ** 2).sum(axis=2)  # (k, n) squared space distances to the sources
    w = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / sigma**2)
    anchor = (w @ p) / w.sum(axis=1, keepdims=True)
    t = min(below, above)
    h = np.clip((v[ok] - anchor) @ _unit(up) / t, -1.0, 1.0)
    s = 0.5 + 0.5 * np.sin(0.5 * np.pi * h)  # 0 below, 1 above, C1
    rho = below + (above - below) * s
    out[ok] = wendland(g[ok] / rho)
    return out


def _tangent(normals: np.ndarray, direction) -> np.ndarray:
    """(V, 3) `direction` (3,) or (V, 3) with its component along the unit `normals` removed."""
    d = np.broadcast_to(np.asarray(direction, np.float64), normals.shape)
    return d - (d * normals).sum(axis=1, keepdims=True) * normals


def _symmetric(mesh: Mesh, left: np.ndarray, axis: int = 0) -> np.ndarray:
    """(V, 3) `left` plus its mirror image: exactly mirror-symmetric (the mesh must be)."""
    m = mirror_map(mesh, axis=axis)
    flip = np.ones(3)
    flip[axis] = -1.0
    return left + left[m] * flip


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def _chord_profile(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(V,) sin²(π t), t the position of `points` (V, 3) projected on the chord a → b, clipped
    to [0, 1]: 1 at the middle of the chord, 0 at and beyond its ends (C1)."""
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.sin(np.pi * t) ** 2


# --------------------------------------------------------------------------------------
# the synthetic head's rig

HEAD_FREQUENCY = 24
HEAD_AXES = (0.8, 1.0, 0.9)  # evolution.synthetic.head's default ellipsoid
MOUTH_CORNER = (0.28, -0.42)  # (x, y) of the left mouth corner on the face (front, z > 0)
UPPER_BOW, LOWER_BOW = 0.08, 0.09  # how far the lip middles lie above / below the corners


def _front(x, y) -> np.ndarray:
    """(n, 3) points of the head's ellipsoid front (z > 0) above (x, y) (n,) each."""
    ax, ay, az = HEAD_AXES
    x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
    z = az * np.sqrt(np.clip(1.0 - (x / ax) ** 2 - (y / ay) ** 2, 0.0, None))
    return np.stack([x, y, z], axis=1)


def _lip(t: np.ndarray, bow: float) -> np.ndarray:
    """(n, 2) a lip from the middle (t = 0) to the left corner (t = 1): an elliptic arc, so it
    leaves the corner vertically and the two lips part at once (no shared vertices but the corners)."""
    cx, cy = MOUTH_CORNER
    x = cx * t
    return np.stack([x, cy + bow * np.sqrt(np.clip(1.0 - t**2, 0.0, None))], axis=1)


def _arc(x0: float, x1: float, y0: float, rise: float, t: np.ndarray) -> np.ndarray:
    """(n, 2) a raised arc from (x0, y0) to (x1, y0), `rise` above at its middle."""
    return np.stack([x0 + (x1 - x0) * t, y0 + rise * np.sin(np.pi * t)], axis=1)


_T = np.linspace(0.0, 1.0, 25)
HEAD_LINES = {
    # (x, y) control curves of the left (+x) half; "mid" curves start on the plane x = 0
    "lip_upper": ("mid", _lip(_T, UPPER_BOW)),
    "lip_lower": ("mid", _lip(_T, -LOWER_BOW)),
    "cheek_l": ("left", np.stack([0.36 + 0.14 * _T, -0.32 + 0.24 * _T + 0.03 * np.sin(np.pi * _T)], axis=1)),
    "brow_l": ("left", _arc(0.12, 0.48, 0.30, 0.07, _T)),
    "lid_l": ("left", _arc(0.15, 0.45, 0.18, 0.035, _T)),
}


def _chain(mesh: Mesh, name: str, points: np.ndarray, first: int | None = None) -> list[int]:
    """Vertex ids of the edge path through the vertices nearest to `points` (n, 3)."""
    ids = [first] if first is not None else []
    for p in points:
        k = nearest_vertex(mesh, p)
        if not ids or ids[-1] != k:
            ids.append(k)
    return trace_line(mesh, name, ids).vertices.tolist()


def head_lines(mesh: Mesh) -> dict[str, tuple[list[int], bool]]:
    """{name: (vertex ids in order, closed)} of the head rig; every id is an anchor, so the
    rig's lines are these chains exactly. Left halves are traced, right halves mirrored."""
    mirror = mirror_map(mesh)
    on_plane = np.flatnonzero(mirror == np.arange(mesh.n_vertices))
    lines: dict[str, tuple[list[int], bool]] = {}
    halves = {}
    for name, (kind, xy) in HEAD_LINES.items():
        pts = _front(xy[:, 0], xy[:, 1])
        if kind == "mid":  # start on the mirror plane, so the whole line is symmetric
            v = mesh.vertices.astype(np.float64)[on_plane]
            first = int(on_plane[np.argmin(np.linalg.norm(v - pts[0], axis=1))])
            half = _chain(mesh, name, pts[1:], first)
            halves[name] = half
            lines[name] = ([int(mirror[k]) for k in half[:0:-1]] + half, False)  # right corner → left corner
        else:
            half = _chain(mesh, name, pts)
            lines[name] = (half, False)
            lines[name[:-2] + "_r"] = ([int(mirror[k]) for k in half], False)
    up, low = halves["lip_upper"], halves["lip_lower"]
    if up[-1] != low[-1]:
        raise EvolutionError(f"head rig on {mesh.name}: the lips end on different corner vertices ({up[-1]}, {low[-1]})")
    # mouth: from the upper lip's middle to the left corner, along the lower lip to the right corner, back
    right_upper = [int(mirror[k]) for k in up[1:]]  # middle → right corner, without the middle
    lower_full = lines["lip_lower"][0]  # right corner → left corner
    mouth = up + lower_full[::-1][1:-1] + right_upper[::-1]
    lines["mouth"] = (mouth, True)
    return lines


def head_rig(directory: Path, frequency: int = HEAD_FREQUENCY) -> Path:
    """The synthetic head's rig in ``directory/head-f{frequency}`` (written once, reused): head(f)
    with lines lip_upper, lip_lower, mouth (closed), cheek_l/r, brow_l/r, lid_l/r; x-symmetric."""
    mesh = head(frequency)
    lines = head_lines(mesh)
    material = {"elasticity": 0.3, "mu": 2.0, "inner": 0.5}

    def build(d: Path) -> None:
        write_rig(d, mesh, lines, material=material, symmetry={"axis": "x", "center": 0.0}, name=f"head-f{frequency}")

    return _cached_rig(Path(directory) / f"head-f{frequency}", build)


def _cached_rig(target: Path, build) -> Path:
    """`target` if it holds what `build(dir)` writes, else built aside and renamed into place."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        build(tmp)
        if target.is_dir() and all(
            (target / f.name).is_file() and (target / f.name).read_bytes() == f.read_bytes() for f in tmp.iterdir()
        ):
            return target
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old.{os.getpid()}")
            os.replace(target, old)
        os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return target
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------------------
# the head's sculpts


def _mirror_average(mesh: Mesh, field: np.ndarray) -> np.ndarray:
    """(V, 3) the mirror-symmetric part of a field meant to be symmetric (removes Dijkstra's
    last-bit differences between a path and its mirror image)."""
    return 0.5 * _symmetric(mesh, field)


def head_fields(mesh: Mesh, lines: dict[str, tuple[list[int], bool]]) -> dict[str, tuple[str, np.ndarray, str]]:
    """{motion: (kind, displacement (V, 3) float64, how it is made)} on the head rig's mesh."""
    v = mesh.vertices.astype(np.float64)
    n = vertex_normals(mesh.vertices, mesh.faces).astype(np.float64)
    d_max = mesh.d_max
    up = np.array([0.0, 1.0, 0.0])
    ids = {k: np.asarray(c, np.int64) for k, (c, _) in lines.items()}
    corner = int(ids["lip_upper"][-1])  # the left mouth corner (+x)
    cheek = int(ids["cheek_l"][len(ids["cheek_l"]) // 2])
    out: dict[str, tuple[str, np.ndarray, str]] = {}

    # smile: each corner up, out and back along the skin; wide towards the cheek, short towards
    # the chin and the lip middle; the cheek above it bulges forward and up a little
    pull = bump(mesh, [corner], Radii(x=(0.22, 0.34), y=(0.16, 0.40), z=(0.35, 0.35)))
    left = 0.030 * d_max * pull[:, None] * _tangent(n, _unit([0.45, 0.75, -0.35]))
    bulge = bump(mesh, [cheek], Radii(x=(0.18, 0.2), y=(0.16, 0.24), z=(0.3, 0.3)))
    left += 0.010 * d_max * bulge[:, None] * (0.7 * n + 0.3 * up)
    out["smile"] = ("smile", _symmetric(mesh, left),
                    "corner pull 0.030·d_max (up/out/back, tangent) + cheek bulge 0.010·d_max, Wendland C2 on edge-path distance")

    # brow raise: the brow slides up the forehead; the pull fades over 0.45 above (the skin
    # above moves less than the brow: it bunches), 0.12 below, 0.10 beyond the brow's ends
    brow = ids["brow_l"]
    lift = band(mesh, brow, below=0.12, above=0.45)
    lift *= 0.6 + 0.4 * _chord_profile(v, v[brow[0]], v[brow[-1]])
    left = 0.025 * d_max * lift[:, None] * _tangent(n, up)
    out["brow_raise"] = ("brow_raise", _symmetric(mesh, left), "both brows up 0.025·d_max along the skin")
    out["brow_raise_l"] = ("brow_raise", left, "left brow up 0.025·d_max along the skin")

    # lid close: the skin round the lid line slides down over the eye; short fall-off (0.14 up
    # to just below the brow, 0.12 down), most in the lid's middle, none at its corners
    lid = ids["lid_l"]
    drop = band(mesh, lid, below=0.12, above=0.14)
    drop *= _chord_profile(v, v[lid[0]], v[lid[-1]])
    left = 0.025 * d_max * drop[:, None] * _tangent(n, -up)
    out["lid_close"] = ("lid_close", _symmetric(mesh, left), "both upper lids down 0.025·d_max along the skin")

    # mouth open: the lower lip and the chin below it down and back (a jaw drop), most in the
    # lip's middle, a third of that at the corners; the upper lip slightly up
    low, upl = ids["lip_lower"], ids["lip_upper"]
    jaw = band(mesh, low, below=0.7, above=0.1)
    jaw *= 0.3 + 0.7 * _chord_profile(v, v[low[0]], v[low[-1]])
    lip = band(mesh, upl, below=0.06, above=0.3)
    lip *= _chord_profile(v, v[upl[0]], v[upl[-1]])
    field = 0.035 * d_max * jaw[:, None] * _unit([0.0, -0.95, -0.3]) + 0.006 * d_max * lip[:, None] * _tangent(n, up)
    out["mouth_open"] = ("mouth_open", _mirror_average(mesh, field),
                         "jaw drop 0.035·d_max (down/back) below the lower lip + upper lip up 0.006·d_max")
    return out


HEAD_CASE_LINES = {
    "smile": (("lip_upper",), ("lip_upper", "lip_lower", "cheek_l", "cheek_r")),
    "brow_raise": (("brow_l",), ("brow_l", "brow_r")),
    "brow_raise_l": (("brow_l",), ("brow_l", "lid_l")),
    "lid_close": (("lid_l",), ("lid_l", "lid_r")),
    "mouth_open": (("lip_lower",), ("lip_lower", "lip_upper")),
}


def head_cases(directory: Path, frequency: int = HEAD_FREQUENCY) -> list[TargetCase]:
    """The head's sculpted targets; the rig is written (once) under `directory`."""
    rig = head_rig(directory, frequency)
    mesh = head(frequency)
    fields = head_fields(mesh, head_lines(mesh))
    return [
        TargetCase(f"head/{name}", kind, rig, *HEAD_CASE_LINES[name], field, f"procedural on head({frequency}): {how}")
        for name, (kind, field, how) in fields.items()
    ]


# --------------------------------------------------------------------------------------
# the Frog's sculpts


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (radians) about the unit `axis` (Rodrigues)."""
    a = _unit(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def _component_of(mesh: Mesh, vertex: int) -> np.ndarray:
    """(V,) bool: the vertices of `vertex`'s connected component."""
    from scipy.sparse.csgraph import connected_components

    _, label = connected_components(edge_graph(mesh), directed=False)
    return label == label[vertex]


def _left_eye_center(mesh: Mesh, rim: np.ndarray) -> np.ndarray:
    """(3,) the centre of the eyeball inside the left lid rim: the mean of the component (a
    separate sphere on the Frog) nearest to the rim's centroid, other than the rim's own."""
    from scipy.sparse.csgraph import connected_components

    v = mesh.vertices.astype(np.float64)
    k, label = connected_components(edge_graph(mesh), directed=False)
    skin = label[rim[0]]
    centres = {c: v[label == c].mean(axis=0) for c in range(k) if c != skin}
    if not centres:
        raise EvolutionError(f"{mesh.name}: no eyeball component beside the lid rim")
    target = v[rim].mean(axis=0)
    return min(centres.values(), key=lambda c: float(np.linalg.norm(c - target)))


def frog_fields(rig) -> dict[str, tuple[str, np.ndarray, str]]:
    """{motion: (kind, displacement (V, 3) float64, how it is made)} on the Frog (symmetric in x)."""
    from .lines import line_from_rig

    mesh = rig.mesh
    v = mesh.vertices.astype(np.float64)
    n = vertex_normals(mesh.vertices, mesh.faces).astype(np.float64)
    d_max = mesh.d_max
    up = np.array([0.0, 1.0, 0.0])
    out: dict[str, tuple[str, np.ndarray, str]] = {}

    mouth = line_from_rig(rig, "mouth").vertices  # closed, from the upper lip's middle
    lc, rc = int(np.argmax(v[mouth, 0])), int(np.argmin(v[mouth, 0]))
    corner = int(mouth[lc])  # the left mouth corner (+x)
    lower = mouth[lc:rc + 1]  # left corner → lower middle → right corner
    upper = np.concatenate([mouth[rc:], mouth[:lc + 1]])  # right corner → upper middle → left corner
    cheek = line_from_rig(rig, "cheek_l").vertices

    # smile: the corner up and back along the skin, towards the cheek more than the chin; the
    # cheek bulges out and up a little
    pull = bump(mesh, [corner], Radii(x=(0.12, 0.12), y=(0.07, 0.22), z=(0.2, 0.2)))
    left = 0.025 * d_max * pull[:, None] * _tangent(n, _unit([0.2, 0.75, -0.5]))
    bulge = bump(mesh, [int(cheek[len(cheek) // 2])], Radii.round(0.1))
    left += 0.008 * d_max * bulge[:, None] * (0.7 * n + 0.3 * up)
    out["smile"] = ("smile", _symmetric(mesh, left), "corner pull 0.025·d_max (up/back, tangent) + cheek bulge 0.008·d_max")

    # brow raise: both brow ridges up the head, fading 0.18 above, 0.05 below (the lid rim)
    brow = line_from_rig(rig, "brow_l").vertices
    lift = band(mesh, brow, below=0.05, above=0.18)
    lift *= 0.6 + 0.4 * _chord_profile(v, v[brow[0]], v[brow[-1]])
    left = 0.02 * d_max * lift[:, None] * _tangent(n, up)
    out["brow_raise"] = ("brow_raise", _symmetric(mesh, left), "both brow ridges up 0.02·d_max along the skin")

    # lid close: the upper half of the lid rim (eye_l: top, inner, bottom, outer main points)
    # turns down about the eyeball's centre, so it slides over the ball; short fall-off on the
    # head skin, none at the lid's corners, the eyeball itself (its own component) never moves
    eye = line_from_rig(rig, "eye_l")
    rim = eye.vertices
    inner, outer = (int(p) for p in eye.main[[1, 3]])
    upper_lid = np.concatenate([rim[outer:], rim[: inner + 1]])
    c = _left_eye_center(mesh, rim)
    gaze = _unit(v[rim].mean(axis=0) - c)
    top = v[rim[0]] - c
    r_top = float(np.linalg.norm(top))
    angle = 2.0 * np.arcsin(min(1.0, 0.022 * d_max / (2.0 * r_top)))  # the rim's top moves 0.022·d_max
    rot = _rotation(np.cross(_unit(top - (top @ gaze) * gaze), gaze), angle)
    drop = band(mesh, upper_lid, below=0.04, above=0.06)
    drop *= _chord_profile(v, v[rim[inner]], v[rim[outer]])
    left = drop[:, None] * ((v - c) @ rot.T - (v - c))
    out["lid_close"] = ("lid_close", _symmetric(mesh, left),
                        f"both upper lids turned {np.degrees(angle):.1f}° down about the eyeball's centre (0.022·d_max at the top)")

    # mouth open: the lower lip, chin and throat turn down about a hinge through the corners
    hinge = 0.5 * (v[corner] + v[int(mouth[rc])]) - np.array([0.0, 0.0, 0.05])
    lever = float(v[lower[len(lower) // 2], 2] - hinge[2])
    angle = 0.035 * d_max / lever  # the lower lip's middle drops ≈ 0.035·d_max
    rot = _rotation(np.array([1.0, 0.0, 0.0]), angle)
    jaw = band(mesh, lower, below=0.5, above=0.08)
    lip = band(mesh, upper, below=0.02, above=0.1)
    lip *= _chord_profile(v, v[int(mouth[rc])], v[corner])
    field = jaw[:, None] * ((v - hinge) @ rot.T - (v - hinge)) + 0.005 * d_max * lip[:, None] * _tangent(n, up)
    out["mouth_open"] = ("mouth_open", _mirror_average(mesh, field),
                         f"jaw turned {np.degrees(angle):.1f}° about a hinge behind the corners + upper lip up 0.005·d_max")
    return out


FROG_CASE_LINES = {
    "smile": (("mouth",), ("mouth", "cheek_l", "cheek_r")),
    "brow_raise": (("brow_l",), ("brow_l", "brow_r")),
    "lid_close": (("eye_l",), ("eye_l", "eye_r")),
    "mouth_open": (("mouth",), ("mouth", "chin")),
}


def frog_cases() -> list[TargetCase]:
    """The Frog's sculpted targets (the bundled rig, built on first use)."""
    from runtime.rig import load_rig

    rig = load_rig("frog")
    return [
        TargetCase(f"frog/{name}", kind, rig.directory, *FROG_CASE_LINES[name], field, f"procedural on the Frog: {how}")
        for name, (kind, field, how) in frog_fields(rig).items()
    ]


# --------------------------------------------------------------------------------------
# real blend shapes (tests/data/fetch_blendshapes.sh)

CUBE_SUBDIVISION = 10  # each triangle of the welded cube cut into 10² (602 vertices)
SYDNEY_MOTIONS = {
    # name: (rest frame, target frame) — limb motions where few vertices move (the arm)
    "arm_point": ("point3", "point5"),
    "arm_wave": ("wave5", "wave7"),
}
SYDNEY_LINES = {"arm": [104, 124], "arm_back": [105, 128]}  # shoulder → hand (vertex ids of sydney.md2)


def blendshape_cache(cache: Path | None = None) -> Path:
    """Where fetch_blendshapes.sh puts the sets: `cache`, else $MIMESYS_CACHE/blendshapes, else
    <repo>/.cache/mimesys/blendshapes."""
    if cache is not None:
        return Path(cache)
    root = os.environ.get("MIMESYS_CACHE") or Path(__file__).resolve().parents[1] / ".cache" / "mimesys"
    return Path(root) / "blendshapes"


_GLTF_TYPES = {5123: "<u2", 5125: "<u4", 5126: "<f4"}
_GLTF_SIZES = {"SCALAR": 1, "VEC3": 3}


def read_morph_cube(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(rest (V, 3) float32, faces (F, 3) int64, {target name: displacement (V, 3) float32}) of a
    glTF's mesh 0, primitive 0, in mesh space (no node transform)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    buffers = [(Path(path).parent / b["uri"]).read_bytes() for b in doc["buffers"]]

    def accessor(i: int) -> np.ndarray:
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        dt, k = np.dtype(_GLTF_TYPES[a["componentType"]]), _GLTF_SIZES[a["type"]]
        if view.get("byteStride", dt.itemsize * k) != dt.itemsize * k:
            raise EvolutionError(f"{path}: accessor {i} is interleaved (byteStride), not read here")
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(buffers[view["buffer"]], dt, a["count"] * k, start).reshape(a["count"], k)

    prim = doc["meshes"][0]["primitives"][0]
    rest = accessor(prim["attributes"]["POSITION"]).astype(np.float32)
    faces = accessor(prim["indices"]).reshape(-1, 3).astype(np.int64)
    names = doc["meshes"][0].get("extras", {}).get("targetNames")
    targets = {}
    for i, t in enumerate(prim["targets"]):
        name = names[i] if names else doc["accessors"][t["POSITION"]].get("name", f"target{i}")
        targets[name] = accessor(t["POSITION"]).astype(np.float32)
    return rest, faces, targets


def weld(rest: np.ndarray, faces: np.ndarray, fields: dict[str, np.ndarray], where: str):
    """Merge vertices at the same rest position (glTF splits them per face normal / UV seam):
    (rest (W, 3), faces (F, 3), {name: (W, 3)}, index (V,) into the welded vertices).
    EvolutionError if copies of one position move differently (the shape would tear)."""
    uniq, first, index = np.unique(rest, axis=0, return_index=True, return_inverse=True)
    index = index.reshape(-1)
    welded = {}
    for name, d in fields.items():
        w = d[first]
        if not np.array_equal(w[index], d):
            raise EvolutionError(f"{where}: target {name!r} moves copies of one vertex differently; cannot weld")
        welded[name] = w
    return uniq, index[faces], welded, index


def subdivide(vertices: np.ndarray, faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each triangle cut into n² by its barycentric grid, shared edges shared:
    (weights (W, V) float64 sparse-as-dense barycentric rows, new faces (n²F, 3), corner ids (V,)).
    New positions are ``weights @ vertices``; a field linear on each triangle (a rendered morph
    target) is reproduced exactly by ``weights @ field``."""
    V = len(vertices)
    rows: dict[tuple, int] = {}
    weights: list[dict[int, float]] = []

    def point(a: int, b: int, c: int, i: int, j: int) -> int:
        k = n - i - j
        parts = {a: i / n, b: j / n, c: k / n}
        key = tuple(sorted((v, round(w * n)) for v, w in parts.items() if w > 0))
        if key not in rows:
            rows[key] = len(weights)
            weights.append({v: w for v, w in parts.items() if w > 0})
        return rows[key]

    out = []
    for a, b, c in faces.tolist():
        idx = {(i, j): point(a, b, c, i, j) for i in range(n + 1) for j in range(n + 1 - i)}
        for i in range(n):
            for j in range(n - i):
                out.append((idx[i + 1, j], idx[i, j + 1], idx[i, j]))
                if i + j < n - 1:
                    out.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    w = np.zeros((len(weights), V))
    for r, parts in enumerate(weights):
        for v, x in parts.items():
            w[r, v] = x
    corners = np.array([rows[((v, n),)] for v in range(V)], np.int64)
    return w, np.asarray(out, np.int64), corners


def read_md2(path: Path) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(frames (N, V, 3) float32, frame names [N], triangles (T, 3) int64) of a Quake II MD2:
    header of 17 int32, triangles of 3 vertex + 3 texture int16, frames of scale (3 float32),
    translate (3 float32), name (16 bytes) and per vertex 3 uint8 + a normal index. MD2 keeps
    texture coordinates in their own index, so vertices are not split at UV seams."""
    raw = Path(path).read_bytes()
    if raw[:4] != b"IDP2":
        raise EvolutionError(f"{path}: not an MD2 file (magic {raw[:4]!r})")
    h = np.frombuffer(raw, "<i4", 17)
    frame_size, n_verts, n_tris, n_frames, ofs_tris, ofs_frames = (int(h[k]) for k in (4, 6, 8, 10, 13, 14))
    tris = np.frombuffer(raw, "<i2", n_tris * 6, ofs_tris).reshape(n_tris, 6)[:, :3].astype(np.int64)
    frames, names = [], []
    for f in range(n_frames):
        o = ofs_frames + f * frame_size
        scale, shift = np.frombuffer(raw, "<f4", 3, o), np.frombuffer(raw, "<f4", 3, o + 12)
        names.append(raw[o + 24:o + 40].split(b"\0")[0].decode("ascii"))
        q = np.frombuffer(raw, np.uint8, n_verts * 4, o + 40).reshape(n_verts, 4)[:, :3]
        frames.append((q * scale + shift).astype(np.float32))
    return np.stack(frames), names, tris


def _cube_cases(path: Path, directory: Path) -> list[TargetCase]:
    rest, faces, targets = read_morph_cube(path)
    w_rest, w_faces, w_targets, _ = weld(rest, faces, targets, str(path))
    bary, sub_faces, corners = subdivide(w_rest.astype(np.float64), w_faces, CUBE_SUBDIVISION)
    mesh = Mesh((bary @ w_rest.astype(np.float64)).astype(np.float32), sub_faces, name="AnimatedMorphCube (welded, subdivided)")
    lo, hi = mesh.bounds
    # closed loops: round the bottom (the corners the targets move) and round the middle
    bottom = [int(corners[i]) for i in _ring(w_rest.astype(np.float64), lo[1])]
    mid = 0.5 * (lo[1] + hi[1])
    belt = [nearest_vertex(mesh, (p[0], mid, p[2])) for p in w_rest.astype(np.float64)[_ring(w_rest.astype(np.float64), lo[1])]]
    lines = {"bottom": (bottom, True), "belt": (belt, True)}
    rig = _cached_rig(Path(directory) / "morphcube", lambda d: write_rig(d, mesh, lines, name="morphcube"))
    out = []
    for name, delta in w_targets.items():
        disp = bary @ delta.astype(np.float64)
        out.append(TargetCase(f"morphcube/{name}", "real", rig, ("bottom",), ("bottom", "belt"), disp,
                              f"Khronos AnimatedMorphCube target {name!r} ({path}), welded 24 → {len(w_rest)} vertices, "
                              f"cut {CUBE_SUBDIVISION}² per triangle with the target interpolated linearly (as rendered)"))
    return out


def _ring(corners: np.ndarray, y: float) -> list[int]:
    """Ids of the welded cube's 4 corners at height y, in order round the y axis."""
    ids = np.flatnonzero(np.isclose(corners[:, 1], y))
    c = corners[ids]
    ang = np.arctan2(c[:, 2] - c[:, 2].mean(), c[:, 0] - c[:, 0].mean())
    return ids[np.argsort(ang)].tolist()


def _sydney_cases(path: Path, directory: Path) -> list[TargetCase]:
    frames, names, tris = read_md2(path)
    out = []
    for motion, (a, b) in SYDNEY_MOTIONS.items():
        ia, ib = names.index(a), names.index(b)
        mesh = Mesh(frames[ia], tris, name=f"sydney.md2 frame {a}")
        lines = {k: (trace_line(mesh, k, ids).vertices.tolist(), False) for k, ids in SYDNEY_LINES.items()}
        rig = _cached_rig(Path(directory) / f"sydney-{a}", lambda d: write_rig(d, mesh, lines, name=f"sydney-{a}"))
        disp = frames[ib].astype(np.float64) - frames[ia].astype(np.float64)
        out.append(TargetCase(f"sydney/{motion}", "real", rig, ("arm",), ("arm", "arm_back"), disp,
                              f"Irrlicht's Sydney ({path}): key frame {b} (#{ib}) minus {a} (#{ia}), the rest pose"))
    return out


def real_cases(cache: Path | None = None, directory: Path | None = None) -> list[TargetCase]:
    """Targets from real blend-shape sets: [] (with the reason logged) where they are not fetched.
    `cache` is the blend-shape cache (``blendshape_cache``); rigs go to `directory`
    (default: beside the cache, ``<cache>/../targets``)."""
    cache = blendshape_cache(cache)
    directory = Path(directory) if directory is not None else cache.parent / "targets"
    cube = cache / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"
    md2 = cache / "sydney" / "sydney.md2"
    missing = [str(p) for p in (cube, md2) if not p.is_file()]
    if missing:
        log.warning("real target cases skipped: %s not found (run tests/data/fetch_blendshapes.sh %s)",
                    ", ".join(missing), cache)
        return []
    return _cube_cases(cube, directory) + _sydney_cases(md2, directory)


def all_cases(directory: Path) -> list[TargetCase]:
    """Head, Frog and (where fetched) real cases; rigs written under `directory`."""
    return head_cases(directory) + frog_cases() + real_cases(directory=Path(directory) / "real")


def write_target_obj(case: TargetCase, path: str | os.PathLike) -> Path:
    """An OBJ of the rig's rest positions + the case's displacement, in the mesh's vertex order,
    with its faces — what ``mimesys evolve --auto --target`` reads. Written atomically; positions
    are float32 (what the OBJ reader returns), so the round trip is exact to float32 rounding."""
    from runtime.rig import load_rig

    mesh = load_rig(case.rig).mesh
    if case.displacement.shape != (mesh.n_vertices, 3):
        raise EvolutionError(f"{case.name}: displacement {case.displacement.shape} does not fit {case.rig} "
                             f"({mesh.n_vertices} vertices)")
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.partial")
    try:
        write_obj(tmp, mesh.vertices.astype(np.float64) + case.displacement, mesh.faces)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p
