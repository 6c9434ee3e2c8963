"""A synthetic production-style head in several pieces, for tests, journeys and benchmarks.

`make_multipiece_head(out_dir)` writes a rig directory (``rig.toml`` + ``head.obj``, or
``head.glb``) whose mesh has the pieces a real head has (Issue 20):

====================  =======================================================================
part (OBJ ``o``/``g``)  what
====================  =======================================================================
``skin``              an open face mask on an ellipsoid (x left/right, +x is the character's
                      left, y up, z front; about 1.0 wide): eye openings whose lids wrap the
                      eyeballs (on a sphere ρ = 1.12 r round each eye's centre) and a mouth slit
``eyeball_l/_r``      closed spheres (radius r = 0.082) behind the lids, in the openings
``teeth_upper/lower`` closed bent bars behind the lips (upper and lower blocks)
``lashes_upper_l``…   open strips (cards, 3 rows of vertices) along the rims: ``lashes_upper_l``,
                      ``lashes_lower_l``, ``lashes_upper_r``, ``lashes_lower_r``
====================  =======================================================================

Materials (``usemtl``): ``skin``, ``eye``, ``teeth``, ``lashes``. In a ``.glb`` (``fmt="glb"``)
the mesh ``head`` has one primitive per piece over one vertex buffer, each with a material
named like its part.

Lines (rig.toml): ``lid_upper_l``, ``lid_lower_l``, ``lid_upper_r``, ``lid_lower_r`` (the
rims of the eye openings, corner to corner over the top / under the bottom; ``_r`` lines are
the ``_l`` lines mirrored vertex for vertex), ``lip_upper``, ``lip_lower`` (the rims of the
mouth slit, corner to corner), ``jaw`` (under the lower lip round the chin), ``skull`` (temple
to temple over the forehead: what moves with the skull). ``[[attach]]``: the four lash
strips ``surface``; eyeballs and upper teeth ``rigid`` to the ``skull`` line; lower teeth
``rigid`` to the ``jaw`` line. The mesh is exactly mirror-symmetric in x (every vertex has a
bit-exact twin; ``symmetry = { axis = "x" }``), deterministic (no randomness), and
``attach=False`` leaves out the ``[[attach]]`` entries (a rig whose pieces are loose).

`head_geometry()` gives the arrays and facts without writing files (eye centres, radii, the
vertex ids of each part, the lines' anchors).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runtime.mesh import Mesh

__all__ = ["make_multipiece_head", "head_geometry", "HeadGeometry", "LINES", "PARTS"]

AXES = (0.5, 0.65, 0.55)  # the ellipsoid's semi-axes (x, y, z)
EYE = (0.17, 0.08)  # the left eye's centre on the mask's plane (X = AXES[0]·θ, Y = AXES[1]·φ)
EYE_AXES = (0.07, 0.03)  # the eye opening's semi-axes
MOUTH = (0.0, -0.25)
MOUTH_AXES = (0.13, 0.016)
EYE_R = 0.082  # eyeball radius
LID_R = 1.12 * EYE_R  # the lids lie on this sphere round the eye's centre
SINK = 0.85 * EYE_R  # the eye's centre below the ellipsoid surface
DOMAIN = (0.8, -0.55, 0.68)  # X up to ±0.8; Y from -0.55 to 0.68
PARTS = ("skin", "eyeball_l", "eyeball_r", "teeth_upper", "teeth_lower", "lashes_upper_l", "lashes_lower_l",
         "lashes_upper_r", "lashes_lower_r")
LINES = ("lid_upper_l", "lid_lower_l", "lid_upper_r", "lid_lower_r", "lip_upper", "lip_lower", "jaw", "skull")


@dataclass
class HeadGeometry:
    """The head's arrays and facts.

    mesh     : the whole mesh;  parts : {part: (k,) int64 vertex ids};  faces_of : {part: (f, 3) faces}
    eyes     : {"l"|"r": (centre (3,), radius)};  lines : {line: (anchors, closed)}
    materials: {part: material name};  twin : (V,) int64 the mirror image of every vertex
    """

    mesh: Mesh
    parts: dict
    faces_of: dict
    eyes: dict
    lines: dict
    materials: dict
    twin: np.ndarray


def _surface(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    a, b, c = AXES
    th, ph = X / a, Y / b
    return np.stack([a * np.sin(th) * np.cos(ph), b * np.sin(ph), c * np.cos(th) * np.cos(ph)], axis=-1)


def _normal(p: np.ndarray) -> np.ndarray:
    n = p / np.asarray(AXES) ** 2
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _ring(centre, axes, d: float, spacing: float, quarter: bool) -> np.ndarray:
    """Points on the offset ellipse (axes + d) round `centre`; `quarter`: a multiple of 4 (points on the axes)."""
    A, B = axes[0] + d, axes[1] + d
    perimeter = np.pi * (3 * (A + B) - np.sqrt((3 * A + B) * (A + 3 * B)))
    n = max(int(round(perimeter / spacing)), 8)
    n = 4 * ((n + 3) // 4) if quarter else 2 * ((n + 1) // 2)
    t = 2 * np.pi * np.arange(n) / n
    pts = np.stack([centre[0] + A * np.cos(t), centre[1] + B * np.sin(t)], axis=1)
    if quarter:  # exactly on the axes: the mirror plane goes through these
        pts[n // 4, 0] = pts[3 * n // 4, 0] = centre[0]
    return pts


def _inside(pts, centre, axes, d: float) -> np.ndarray:
    return ((pts[:, 0] - centre[0]) / (axes[0] + d)) ** 2 + ((pts[:, 1] - centre[1]) / (axes[1] + d)) ** 2 < 1.0


EYE_RINGS = (0.0, 0.008, 0.017, 0.027, 0.038, 0.05, 0.063)
MOUTH_RINGS = (0.0, 0.007, 0.015, 0.024, 0.034, 0.045, 0.057)


def _half_points(h: float) -> tuple[np.ndarray, dict]:
    """(n, 2) plane points with X >= 0 (the mask's left half and the mirror plane), and the
    positions in that array of each feature's rim (ring 0)."""
    X_max, Y_lo, Y_hi = DOMAIN
    pts, rims = [], {}
    eye_sp = [0.0085 + 0.12 * d for d in EYE_RINGS]
    for k, d in enumerate(EYE_RINGS):
        ring = _ring(EYE, EYE_AXES, d, eye_sp[k] * h / 0.022, quarter=False)
        if k == 0:
            rims["eye"] = (len(pts), len(ring))
        pts.extend(ring.tolist())
    for k, d in enumerate(MOUTH_RINGS):
        ring = _ring(MOUTH, MOUTH_AXES, d, (0.0085 + 0.12 * d) * h / 0.022, quarter=True)
        keep = ring[:, 0] >= 0.0
        if k == 0:
            rims["mouth"] = (len(pts), ring, keep)
        pts.extend(ring[keep].tolist())
    # the background: rows of a hexagonal grid, each row ending exactly on X = 0 and X = X_max
    rows = int(np.floor((Y_hi - Y_lo) / (h * np.sqrt(3) / 2))) + 1
    ys = np.linspace(Y_lo, Y_hi, rows)
    grid = []
    for r, y in enumerate(ys):
        xs = np.arange((r % 2) * h / 2, X_max - 0.3 * h, h)
        xs = np.concatenate([[0.0], xs[xs > 0.3 * h], [X_max]])
        grid.extend((x, y) for x in xs)
    grid = np.asarray(grid)
    clear = 0.6 * h
    keep = ~_inside(grid, EYE, EYE_AXES, EYE_RINGS[-1] + clear) & ~_inside(grid, MOUTH, MOUTH_AXES,
                                                                           MOUTH_RINGS[-1] + clear)
    pts.extend(grid[keep].tolist())
    return np.asarray(pts, np.float64), rims


def _triangulate_half(pts: np.ndarray) -> np.ndarray:
    from scipy.spatial import Delaunay

    tri = Delaunay(pts).simplices.astype(np.int64)
    c = pts[tri].mean(axis=1)
    holes = _inside(c, EYE, EYE_AXES, 0.0) | _inside(c, MOUTH, MOUTH_AXES, 0.0)
    tri = tri[~holes]
    e1, e2 = pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tri = np.where((signed < 0)[:, None], tri[:, [0, 2, 1]], tri)  # counter-clockwise in the plane: outwards
    return tri[np.abs(signed) > 1e-12]


def _lids(p: np.ndarray, plane: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Skin points near the eye moved onto the lid sphere (radius LID_R round `centre`), blending back
    to the ellipsoid 0.075 from the rim; never nearer the centre than LID_R."""
    q = plane - np.asarray(EYE)
    # approximate distance from the rim: the offset d whose ellipse passes through the point
    lo, hi = np.zeros(len(q)), np.full(len(q), 1.0)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        out = (q[:, 0] / (EYE_AXES[0] + mid)) ** 2 + (q[:, 1] / (EYE_AXES[1] + mid)) ** 2 > 1.0
        lo, hi = np.where(out, mid, lo), np.where(out, hi, mid)
    d = 0.5 * (lo + hi)
    s = np.clip((0.075 - d) / (0.075 - 0.02), 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    rel = p - centre
    rp = np.linalg.norm(rel, axis=1)
    radius = np.maximum(LID_R, (1 - s) * rp + s * LID_R)
    near = d < 0.2
    out = p.copy()
    out[near] = centre + rel[near] * (radius[near] / rp[near])[:, None]
    return out


def _sphere(f: int) -> tuple[np.ndarray, np.ndarray]:
    from .synthetic import geodesic_sphere

    s = geodesic_sphere(f)
    return s.vertices.astype(np.float64), s.faces.astype(np.int64)


def _strip(rows: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (r·n, 3) and quad-split faces of a card through `rows` (r arrays (n, 3))."""
    n = len(rows[0])
    v = np.concatenate(rows)
    faces = []
    for r in range(len(rows) - 1):
        for i in range(n - 1):
            a, b, c, d = r * n + i, r * n + i + 1, (r + 1) * n + i + 1, (r + 1) * n + i
            faces += [(a, b, c), (a, c, d)]
    return v, np.asarray(faces, np.int64)


@dataclass
class _Skin:
    """The skin: positions (V, 3) float64, faces, plane points, the eye's centre; index maps."""

    p: np.ndarray
    faces: np.ndarray
    plane: np.ndarray
    rims: dict
    new: np.ndarray  # half-point index → skin vertex id
    mirror: np.ndarray  # skin vertex id → its mirror twin
    eye: np.ndarray  # the left eye's centre


def _skin(h: float) -> _Skin:
    """The face mask: the left half triangulated in the plane and mirrored, mapped onto the ellipsoid,
    the lids laid onto their sphere. Vertex order: the mirror plane's points, the left half, the
    right half (the left half mirrored, in the same order)."""
    half, rims = _half_points(h)
    tri = _triangulate_half(half)
    axis = np.flatnonzero(half[:, 0] == 0.0)
    side = np.flatnonzero(half[:, 0] > 0.0)
    order = np.concatenate([axis, side])
    new = np.empty(len(half), np.int64)
    new[order] = np.arange(len(order))
    n_axis, n_side = len(axis), len(side)
    mirror = np.arange(len(order) + n_side)
    mirror[n_axis:n_axis + n_side] = np.arange(n_side) + n_axis + n_side
    mirror[n_axis + n_side:] = np.arange(n_side) + n_axis
    plane = half[order]
    plane = np.concatenate([plane, plane[n_axis:] * np.array([-1.0, 1.0])])
    left = new[tri]
    faces = np.concatenate([left, mirror[left][:, [0, 2, 1]]])
    p = _surface(plane[:, 0], plane[:, 1])
    s_eye = _surface(np.array([EYE[0]]), np.array([EYE[1]]))[0]
    eye = s_eye - _normal(s_eye) * SINK  # the eye's centre below the surface
    lp = plane[:, 0] > 0
    p[lp] = _lids(p[lp], plane[lp], eye)
    p[plane[:, 0] < 0] = p[n_axis:n_axis + n_side] * np.array([-1.0, 1.0, 1.0])
    fn = np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]])
    assert (np.einsum("ij,ij->i", fn, p[faces].mean(axis=1)) > 0).all(), "a skin face points inwards"
    return _Skin(p, faces, plane, rims, new, mirror, eye)


def _teeth() -> list[tuple]:
    """Bent bars behind the lips: (name, vertices, faces, twin) for the upper and the lower block."""
    s_m = _surface(np.array([MOUTH[0]]), np.array([MOUTH[1]]))[0]
    n_m = _normal(s_m)
    tv, tf = _sphere(5)
    twin = _mirror_ids(tv)
    out = []
    for name, dy in (("teeth_upper", 0.013), ("teeth_lower", -0.013)):
        x, y, z = tv[:, 0] * 0.085, tv[:, 1] * 0.011, tv[:, 2] * 0.015
        z = z - 1.6 * x * x
        centre = s_m - n_m * 0.03 + np.array([0.0, dy, 0.0])
        out.append((name, centre + np.stack([x, y, z], axis=1), tf, twin))
    return out


def _lashes(skin: _Skin) -> dict:
    """{"upper"|"lower": (vertices, faces)} of the left eye's lash cards, along its rim."""
    start, count = skin.rims["eye"]
    rim = skin.new[np.arange(start, start + count)]
    ang = 2 * np.pi * np.arange(count) / count
    up = np.array([0.0, 1.0, 0.0])
    out = {}
    for name, sel, length, sign in (("upper", (ang > 0) & (ang < np.pi), 0.016, 1.0),
                                    ("lower", (ang > np.pi), 0.009, -1.0)):
        ids = rim[sel]
        u = (skin.p[ids] - skin.eye) / np.linalg.norm(skin.p[ids] - skin.eye, axis=1, keepdims=True)
        root = skin.eye + u * (LID_R + 0.002)
        d = u * 0.75 + sign * up * 0.66
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        out[name] = _strip([root, root + 0.5 * length * d, root + length * d + sign * up * 0.25 * length])
    return out


def head_geometry(detail: float = 1.0) -> HeadGeometry:
    """The head's mesh and facts (see the module); `detail` > 1 refines the skin (vertex count ~ detail²)."""
    skin = _skin(0.022 / float(detail))
    flip = np.array([-1.0, 1.0, 1.0])
    sv, sf = _sphere(6)
    ball = skin.eye + EYE_R * sv
    ident = np.arange(len(sv))
    # (name, vertices, faces, material, twin: where each vertex's mirror image is, as (block, ids))
    blocks = [("skin", skin.p, skin.faces, "skin", ("skin", skin.mirror)),
              ("eyeball_l", ball, sf, "eye", ("eyeball_r", ident)),
              ("eyeball_r", ball * flip, sf[:, [0, 2, 1]], "eye", ("eyeball_l", ident))]
    blocks += [(name, v, f, "teeth", (name, twin)) for name, v, f, twin in _teeth()]
    lash = _lashes(skin)
    for side, other, sign in (("l", "r", 1.0), ("r", "l", -1.0)):
        for kind in ("upper", "lower"):
            v, f = lash[kind]
            v, f = (v, f) if sign > 0 else (v * flip, f[:, [0, 2, 1]])
            blocks.append((f"lashes_{kind}_{side}", v, f, "lashes", (f"lashes_{kind}_{other}", np.arange(len(v)))))
    verts, all_faces, parts, faces_of, materials, starts, offset = [], [], {}, {}, {}, {}, 0
    for name, v, f, mat, _ in blocks:
        starts[name] = offset
        parts[name] = np.arange(offset, offset + len(v), dtype=np.int64)
        faces_of[name] = f + offset
        materials[name] = mat
        verts.append(v)
        all_faces.append(f + offset)
        offset += len(v)
    twin = np.concatenate([starts[block] + ids for *_, (block, ids) in blocks])
    v = np.concatenate(verts).astype(np.float32)
    # bit-exact mirror twins: the right side is the left side's x negated (float32 after the fact)
    v[twin, 0] = -v[:, 0]
    v[twin, 1:] = v[:, 1:]
    v[:, 0] += np.float32(0.0)  # -0.0 (the mirror plane's own vertices) written as 0.0
    mesh = Mesh(v, np.concatenate(all_faces).astype(np.int32), name=f"multipiece_head({detail:g})")
    eyes = {"l": (skin.eye.astype(np.float64), EYE_R), "r": ((skin.eye * flip).astype(np.float64), EYE_R)}
    return HeadGeometry(mesh, parts, faces_of, eyes, _lines(skin), materials, twin)


def _mirror_ids(v: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    d, idx = cKDTree(v).query(v * np.array([-1.0, 1.0, 1.0]))
    assert d.max() < 1e-9
    return idx.astype(np.int64)


def _lines(skin: _Skin) -> dict:
    """{line: (anchors, closed)}: rims of the eye openings and the mouth slit, the chin, the forehead."""
    plane, rims, new, mirror = skin.plane, skin.rims, skin.new, skin.mirror
    start, count = rims["eye"]
    eye = new[np.arange(start, start + count)]  # ring 0 from angle 0 (outer corner), counter-clockwise
    q = count // 4
    inner, top, outer, bottom = int(eye[count // 2]), int(eye[q]), int(eye[0]), int(eye[3 * q])
    m_start, m_ring, m_keep = rims["mouth"]
    n = len(m_ring)
    pos = np.cumsum(m_keep) - 1
    half_ids = {k: int(new[m_start + pos[k]]) for k in range(n) if m_keep[k]}
    corner_l, top_m, bottom_m = half_ids[0], half_ids[n // 4], half_ids[3 * n // 4]
    corner_r = int(mirror[corner_l])

    def at(x, y, on_axis=False):
        d = (plane[:, 0] - x) ** 2 + (plane[:, 1] - y) ** 2
        if on_axis:
            d = np.where(plane[:, 0] == 0.0, d, np.inf)
        return int(np.argmin(d))

    lines = {
        "lid_upper_l": ([inner, top, outer], False),
        "lid_lower_l": ([inner, bottom, outer], False),
        "lid_upper_r": ([int(mirror[inner]), int(mirror[top]), int(mirror[outer])], False),
        "lid_lower_r": ([int(mirror[inner]), int(mirror[bottom]), int(mirror[outer])], False),
        "lip_upper": ([corner_r, top_m, corner_l], False),
        "lip_lower": ([corner_r, bottom_m, corner_l], False),
    }
    jaw_l = at(0.17, -0.40)
    lines["jaw"] = ([int(mirror[jaw_l]), at(0.0, -0.44, True), jaw_l], False)
    skull_l = at(0.55, 0.12)
    lines["skull"] = ([int(mirror[skull_l]), at(0.0, 0.5, True), skull_l], False)
    return lines


ATTACH = [
    ({"parts": ["lashes_upper_l", "lashes_lower_l", "lashes_upper_r", "lashes_lower_r"], "mode": "surface"}),
    ({"parts": ["eyeball_l"], "mode": "rigid", "to": "skull"}),
    ({"parts": ["eyeball_r"], "mode": "rigid", "to": "skull"}),
    ({"parts": ["teeth_upper"], "mode": "rigid", "to": "skull"}),
    ({"parts": ["teeth_lower"], "mode": "rigid", "to": "jaw"}),
]


def _toml_value(v) -> str:
    import json

    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(v)


def write_obj_parts(path: Path, geo: HeadGeometry) -> None:
    """The head as OBJ: ``v`` lines (repr-exact float32), then per part ``o``/``g``/``usemtl`` and its faces."""
    out = [f"# {geo.mesh.name}: {', '.join(geo.parts)}"]
    out += [f"v {x!r} {y!r} {z!r}" for x, y, z in geo.mesh.vertices.astype(float).tolist()]
    for name in geo.parts:
        out += [f"o {name}", f"g {name}", f"usemtl {geo.materials[name]}"]
        out += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in geo.faces_of[name].tolist()]
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")


def write_glb_parts(path: Path, geo: HeadGeometry) -> None:
    """The head as one glTF mesh ``head``: one vertex buffer, one primitive per part, each with a material
    named like the part."""
    from runtime.gltf import GlbBuilder, TARGET_ARRAY_BUFFER, TARGET_ELEMENT_ARRAY_BUFFER, write_atomic

    b = GlbBuilder()
    pos = b.accessor(geo.mesh.vertices.astype("<f4"), target=TARGET_ARRAY_BUFFER, bounds=True)
    prims, mats = [], []
    for name in geo.parts:
        idx = b.accessor(geo.faces_of[name].reshape(-1).astype("<u4"), target=TARGET_ELEMENT_ARRAY_BUFFER)
        mats.append({"name": name, "doubleSided": True})
        prims.append({"attributes": {"POSITION": pos}, "indices": idx, "material": len(mats) - 1, "mode": 4})
    doc = {"asset": {"version": "2.0", "generator": "mimesys evolution.multipiece"}, "scene": 0,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "head"}],
           "meshes": [{"name": "head", "primitives": prims}], "materials": mats}
    write_atomic(path, b.glb(doc))


def make_multipiece_head(out_dir, *, fmt: str = "obj", attach: bool = True, detail: float = 1.0) -> Path:
    """Write the multi-piece head's rig directory into `out_dir` and return it (see the module).

    Pieces: ``skin``, ``eyeball_l``, ``eyeball_r``, ``teeth_upper``, ``teeth_lower``, ``lashes_upper_l``,
    ``lashes_lower_l``, ``lashes_upper_r``, ``lashes_lower_r``. Lines: ``lid_upper_l``, ``lid_lower_l``,
    ``lid_upper_r``, ``lid_lower_r``, ``lip_upper``, ``lip_lower``, ``jaw``, ``skull``.

    fmt    : "obj" (``head.obj`` with o/g/usemtl groups) or "glb" (``head.glb``, a primitive per part)
    attach : write the ``[[attach]]`` entries (lashes surface; eyeballs, upper teeth rigid to ``skull``;
             lower teeth rigid to ``jaw``); False leaves every piece loose
    detail : skin refinement (1.0: 5,522 skin vertices, 6,966 in all; 2.0: 19,818 skin, 21,502 in all)
    """
    if fmt not in ("obj", "glb"):
        raise ValueError(f"fmt must be 'obj' or 'glb', got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    geo = head_geometry(detail)
    mesh_file = f"head.{fmt}"
    (write_obj_parts if fmt == "obj" else write_glb_parts)(out / mesh_file, geo)
    toml = ['name = "multipiece_head"', f'mesh = "{mesh_file}"', 'symmetry = { axis = "x", center = 0.0 }', "",
            "[material]", "elasticity = 0.05", "mu = 2.0", "inner = 0.4", "samples = 4", "",
            "[genes]", "elasticity = [0.02, 0.2]", "mu = [1.0, 4.0]", "inner = [0.0, 1.0]"]
    for name in LINES:
        anchors, closed = geo.lines[name]
        toml += ["", f"[lines.{name}]", f"anchors = {anchors}", f"closed = {'true' if closed else 'false'}"]
    if attach:
        for entry in ATTACH:
            toml += ["", "[[attach]]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
    (out / "rig.toml").write_text("\n".join(toml) + "\n", encoding="utf-8")
    return out
