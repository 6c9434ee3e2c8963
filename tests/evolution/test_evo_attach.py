"""Bound pieces (rig.toml ``[[attach]]``, `evolution.attach`) on the multi-piece head
(`evolution.multipiece`): lashes follow the lid, eyeballs and teeth move rigidly with their
regions or not at all, the lid slides over the eyeball, and rigs without entries are untouched.

Golden values are computed here in float64 from the definitions (closest points by brute force
over every skin triangle, normals by np.add.at, rotations by Rodrigues), not by the module."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.attach import pieces_from_rig
from evolution.genome import MainPath
from evolution.multipiece import head_geometry, make_multipiece_head
from evolution.space import space_from_rig
from runtime.errors import RigError
from runtime.rig import load_rig

TOL = 1e-6  # of d_max


@pytest.fixture(scope="module")
def geo():
    return head_geometry()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    return load_rig(make_multipiece_head(tmp_path_factory.mktemp("head") / "head"))


@pytest.fixture(scope="module")
def lid(rig):
    return space_from_rig(rig, ["lid_upper_l"], genes=False)


def _rotation(omega) -> np.ndarray:
    w = np.asarray(omega, np.float64)
    t = np.linalg.norm(w)
    k = w / t
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _blink(space, geo, angle=0.75):
    """The upper lid turned down about the eye's centre (the corners stay): rigid paths, one pivot."""
    c = geo.eyes["l"][0]
    paths = [MainPath("rigid", (0, 0, 0), (0, 0, 0), c), MainPath("rigid", (0, 0, 0), (angle, 0, 0), c),
             MainPath("rigid", (0, 0, 0), (0, 0, 0), c)]
    return space.rest().with_paths(paths)


def _evolved_blinks(space, geo, n=4):
    """The blink and a few of its mutants (the operators' own variation of it)."""
    g = _blink(space, geo)
    out = [g]
    rng = np.random.default_rng(7)
    for _ in range(n):
        out.append(space.mutate(out[-1], 0.6, rng)[0])
    return out


def _positions(rig, motion, w) -> np.ndarray:
    pos = rig.mesh.vertices.astype(np.float64)
    pos[motion.indices] += motion.evaluate(w)
    return pos


def _samples(motion):
    S = motion.segments
    return [j / S for j in range(S + 1)]


# ----------------------------------------------------------------------------- float64 references


def _closest_brute(p, tri):
    """(points (3,), distance) nearest p over triangles tri (F, 3, 3): the plane inside, else the edges."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    best = np.full(len(tri), np.inf)
    pts = np.zeros((len(tri), 3))
    e1, e2 = b - a, c - a
    g = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2), np.einsum("ij,ij->i", e2, e2)], 1)
    r = p - a
    rhs = np.stack([np.einsum("ij,ij->i", e1, r), np.einsum("ij,ij->i", e2, r)], 1)
    det = g[:, 0] * g[:, 2] - g[:, 1] ** 2
    u = (g[:, 2] * rhs[:, 0] - g[:, 1] * rhs[:, 1]) / det
    v = (g[:, 0] * rhs[:, 1] - g[:, 1] * rhs[:, 0]) / det
    inside = (u >= 0) & (v >= 0) & (u + v <= 1)
    q = a + u[:, None] * e1 + v[:, None] * e2
    d = np.linalg.norm(p - q, axis=1)
    best = np.where(inside, d, best)
    pts[inside] = q[inside]
    for s, t in ((a, b), (b, c), (c, a)):
        e = t - s
        k = np.clip(np.einsum("ij,ij->i", p - s, e) / np.einsum("ij,ij->i", e, e), 0, 1)
        q = s + k[:, None] * e
        d = np.linalg.norm(p - q, axis=1)
        better = d < best
        best[better], pts[better] = d[better], q[better]
    i = int(np.argmin(best))
    return pts[i], best[i]


def _frames64(pos, skin_faces, tri, bary):
    """Frames (q, e1, e2, n) of bound points on positions pos (V, 3), from the module's definition."""
    f = skin_faces
    fn = np.cross(pos[f[:, 1]] - pos[f[:, 0]], pos[f[:, 2]] - pos[f[:, 0]])
    vn = np.zeros_like(pos)
    for k in range(3):
        np.add.at(vn, f[:, k], fn)
    n = np.einsum("pk,pkc->pc", bary, vn[tri])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = np.einsum("pk,pkc->pc", bary, pos[tri])
    edge = pos[tri[:, 1]] - pos[tri[:, 0]]
    t = edge - np.einsum("pc,pc->p", edge, n)[:, None] * n
    e1 = t / np.linalg.norm(t, axis=1, keepdims=True)
    return q, e1, np.cross(n, e1), n


def _skin_faces(rig):
    skin = rig.skin_mask
    f = rig.mesh.faces.astype(np.int64)
    return f[skin[f].all(axis=1)]


# ----------------------------------------------------------------------------- binding


def test_surface_binding_matches_an_independent_float64_computation(rig):
    """Catches a wrong nearest triangle (a vertex bound to a triangle that is not the nearest),
    wrong barycentric coordinates, or a normal offset / local frame other than the definition's."""
    pieces = pieces_from_rig(rig)
    (b,) = pieces.surface
    pos = rig.mesh.vertices.astype(np.float64)
    faces = _skin_faces(rig)
    tri_pos = pos[faces]
    d_max = rig.mesh.d_max
    worst_point = worst_local = 0.0
    for i, v in enumerate(b.vertices):
        q_ref, dist = _closest_brute(pos[v], tri_pos)
        q = b.bary[i] @ pos[b.triangles[i]]
        assert np.all(b.bary[i] >= -1e-12) and abs(b.bary[i].sum() - 1) < 1e-12
        assert abs(np.linalg.norm(pos[v] - q) - dist) <= 1e-12 * d_max, (i, dist)
        worst_point = max(worst_point, float(np.linalg.norm(q - q_ref)))
    q, e1, e2, n = _frames64(pos, faces, b.triangles, b.bary)
    d = pos[b.vertices] - q
    local = np.stack([np.einsum("pc,pc->p", d, e) for e in (e1, e2, n)], axis=1)
    worst_local = float(np.abs(local - b.local).max())
    assert worst_point <= 1e-9 * d_max, worst_point  # a tie on a shared edge gives the same point
    assert worst_local <= 1e-9 * d_max, worst_local
    assert np.all(b.local[:, 2] > 0)  # every lash lies outside the skin (normal offset > 0)


def test_lashes_follow_the_lid_at_every_segment_weight(rig, lid, geo):
    """Catches lashes left behind by a blink (pieces missing from the motion), lashes that keep their
    distance but not their place on the lid (translation only, no turn), and a sample left out."""
    faces = _skin_faces(rig)
    (b,) = pieces_from_rig(rig).surface
    d_max = rig.mesh.d_max
    upper = np.isin(b.vertices, geo.parts["lashes_upper_l"])
    right = np.isin(b.vertices, np.concatenate([geo.parts["lashes_upper_r"], geo.parts["lashes_lower_r"]]))
    for genome in _evolved_blinks(lid, geo):
        m = lid.motion(genome, "blink")
        assert "lashes_upper_l+lashes_lower_l+lashes_upper_r+lashes_lower_r" in m.meta["pieces"]["moved"]
        rest_gap = np.linalg.norm(b.local, axis=1)
        for w in _samples(m):
            pos = _positions(rig, m, w)
            q, e1, e2, n = _frames64(pos, faces, b.triangles, b.bary)
            gap = np.linalg.norm(pos[b.vertices] - q, axis=1)
            assert np.abs(gap - rest_gap).max() <= TOL * d_max, (w, np.abs(gap - rest_gap).max())
            placed = q + b.local[:, :1] * e1 + b.local[:, 1:2] * e2 + b.local[:, 2:] * n
            assert np.abs(placed - pos[b.vertices]).max() <= TOL * d_max, w
        moved = np.linalg.norm(m.dense(rig.mesh.n_vertices, 1.0)[b.vertices], axis=1)
        assert moved[upper].max() > 0.02 * d_max  # the upper lashes came down with the lid
        assert moved[right].max() == 0.0  # the other eye's lashes stay exactly


def test_eyeball_is_still_in_a_blink_and_moves_rigidly_with_its_region(rig, lid, geo):
    """Catches an eyeball dragged by the lid (a region that includes the lids, or the geodesic spread
    reaching it), and an eyeball deformed or left behind when the skull it is bound to turns."""
    d_max = rig.mesh.d_max
    eye = geo.parts["eyeball_l"]
    for genome in _evolved_blinks(lid, geo, 2):
        m = lid.motion(genome, "blink")
        assert np.abs(m.dense(rig.mesh.n_vertices, 1.0)[eye]).max() <= TOL * d_max
    skull = space_from_rig(rig, ["skull"], genes=False)
    pivot, omega = np.array([0.0, -0.1, 0.0]), np.array([0.12, 0.05, 0.0])
    nod = skull.rest().with_paths([MainPath("rigid", (0, 0.01, 0), omega, pivot)] * skull.k)
    m = skull.motion(nod, "nod")
    rest = rig.mesh.vertices.astype(np.float64)
    i, j = np.triu_indices(len(eye), 1)
    d0 = np.linalg.norm(rest[eye][i] - rest[eye][j], axis=1)
    for w in _samples(m)[1:]:
        pos = _positions(rig, m, w)
        d = np.linalg.norm(pos[eye][i] - pos[eye][j], axis=1)
        assert np.abs(d - d0).max() <= TOL * d_max, w  # rigid: every pairwise distance kept
        want = (rest[eye] - pivot) @ _rotation(w * omega).T + pivot + w * np.array([0, 0.01, 0])
        assert np.abs(pos[eye] - want).max() <= TOL * d_max, w  # the skull line's own rigid motion
    assert np.linalg.norm(m.dense(rig.mesh.n_vertices, 1.0)[eye], axis=1).min() > 0.01 * d_max


def test_jaw_moves_the_lower_teeth_rigidly_with_the_chin(rig, geo):
    """Catches teeth that stay behind when the jaw opens, teeth bent by the fit, or upper teeth
    carried along with the jaw."""
    d_max = rig.mesh.d_max
    jaw = space_from_rig(rig, ["jaw"], genes=False)
    pivot, omega = np.array([0.0, -0.05, 0.0]), np.array([0.2, 0.0, 0.0])
    m = jaw.motion(jaw.rest().with_paths([MainPath("rigid", (0, 0, 0), omega, pivot)] * jaw.k), "jaw_open")
    rest = rig.mesh.vertices.astype(np.float64)
    lower, upper = geo.parts["teeth_lower"], geo.parts["teeth_upper"]
    chin = jaw.lines[0].vertices
    for w in _samples(m)[1:]:
        pos = _positions(rig, m, w)
        R = _rotation(w * omega)
        assert np.abs(pos[chin] - ((rest[chin] - pivot) @ R.T + pivot)).max() <= TOL * d_max  # the chin turns
        assert np.abs(pos[lower] - ((rest[lower] - pivot) @ R.T + pivot)).max() <= TOL * d_max, w
        assert np.abs(pos[upper] - rest[upper]).max() == 0.0
    assert "teeth_lower" in m.meta["pieces"]["moved"]


def test_the_lid_slides_over_the_eyeball_at_nine_weights(rig, lid, geo):
    """Catches a lid that cuts into the eyeball: the material alone does (a turned lid's points off
    the line move along chords); the collision step must keep every skin vertex outside."""
    centre, radius = geo.eyes["l"]
    skin = rig.skin_mask
    rest = rig.mesh.vertices.astype(np.float64)
    worst = np.inf
    for genome in _evolved_blinks(lid, geo):
        m = lid.motion(genome, "blink")
        for w in np.linspace(0.0, 1.0, 9):
            pos = _positions(rig, m, w)
            worst = min(worst, float((np.linalg.norm(pos[skin] - centre, axis=1) - radius).min()))
    assert worst > 0.0, worst
    # the same blink without the pieces' step: the material's own motion crosses the ball
    bare = rest.copy()
    bare[lid.support] += lid.offsets(_blink(lid, geo))[-1]
    assert (np.linalg.norm(bare[skin] - centre, axis=1) - radius).min() < 0.0


def test_rigs_without_attach_are_unchanged(tmp_path, geo):
    """Catches the binding step changing motions of rigs that have no [[attach]] (the Frog's library
    is rebuilt bit for bit from its sessions)."""
    rig = load_rig(make_multipiece_head(tmp_path / "loose", attach=False))
    assert pieces_from_rig(rig) is None and rig.skin_mask.all()
    space = space_from_rig(rig, ["lid_upper_l"], genes=False)
    g = _blink(space, geo)
    m = space.motion(g, "blink")
    assert np.array_equal(m.indices, space.support) and np.array_equal(m.offsets, space.offsets(g))
    assert "pieces" not in m.meta and "attach" not in space.extras()


def test_a_line_on_a_piece_leaves_that_piece_to_the_material(tmp_path):
    """Catches the binding overwriting the motion of a piece a motion's own line lies on (a gaze line
    on an eyeball), which would make such a motion do nothing."""
    d = make_multipiece_head(tmp_path / "gaze")
    geo = head_geometry()
    eye = geo.parts["eyeball_l"]
    v = geo.mesh.vertices
    top = int(eye[np.argmax(v[eye, 1])])
    front = int(eye[np.argmax(v[eye, 2])])
    bottom = int(eye[np.argmin(v[eye, 1])])
    with open(d / "rig.toml", "a") as f:
        f.write(f"\n[lines.gaze_l]\nanchors = [{top}, {front}, {bottom}]\nclosed = false\n")
    rig = load_rig(d)
    space = space_from_rig(rig, ["gaze_l"], genes=False)
    g = space.rest().with_paths([MainPath("translation", (0.01, 0, 0))] * space.k)
    m = space.motion(g, "look")
    moved = m.dense(rig.mesh.n_vertices, 1.0)[eye]
    assert np.allclose(moved[np.isin(eye, space.lines[0].vertices)], [0.01, 0, 0], atol=1e-6)
    assert m.meta["pieces"]["moved"] == []


def test_a_material_with_pieces_gives_motions_on_its_motion_support(rig, lid, geo):
    """Catches `Material(..., pieces=)` (the studio's per-line material) leaving the pieces out."""
    from evolution.distances import line_distances
    from evolution.genome import Genome
    from evolution.material import Material, MaterialParams

    line = lid.lines[0]
    mat = Material(rig.mesh, line, line_distances(rig.mesh, line), MaterialParams.of(rig.material),
                   pieces=pieces_from_rig(rig))
    g = _blink(lid, geo)
    (m,) = mat.motions([Genome(line.name, g.paths, g.samples)])
    assert np.array_equal(m.indices, mat.motion_support) and len(mat.motion_support) > mat.n_support
    lashes = geo.parts["lashes_upper_l"]
    assert np.abs(m.dense(rig.mesh.n_vertices, 1.0)[lashes]).max() > 0.01


def test_parts_read_alike_from_obj_groups_glb_materials_and_ranges(tmp_path, geo):
    """Catches OBJ o/g/usemtl names or glTF primitive materials resolving to other vertices."""
    obj = load_rig(make_multipiece_head(tmp_path / "obj"))
    glb = load_rig(make_multipiece_head(tmp_path / "glb", fmt="glb"))
    for name, ids in geo.parts.items():
        assert np.array_equal(obj.parts[name], ids) and np.array_equal(glb.parts[name], ids), name
    assert np.array_equal(obj.parts["eye"], np.concatenate([geo.parts["eyeball_l"], geo.parts["eyeball_r"]]))
    assert np.array_equal(obj.skin_mask, glb.skin_mask)
    assert np.flatnonzero(obj.skin_mask).tolist() == geo.parts["skin"].tolist()
    lo, hi = int(geo.parts["teeth_lower"][0]), int(geo.parts["teeth_lower"][-1])
    text = (tmp_path / "obj" / "rig.toml").read_text().replace('parts = ["teeth_lower"]', f'parts = ["{lo}-{hi}"]')
    (tmp_path / "obj" / "rig.toml").write_text(text)
    ranged = load_rig(tmp_path / "obj")
    assert np.array_equal(ranged.skin_mask, obj.skin_mask)


@pytest.mark.parametrize("entry, message", [
    ('parts = ["eyeball_l"]\nmode = "glue"', "mode must be"),
    ('parts = ["eyeball_l"]\nmode = "rigid"\nspeed = 2', "unknown key 'speed'"),
    ('mode = "rigid"', "'parts' is required"),
    ('parts = ["eyeball_l"]\nmode = "rigid"\nto = "skull"\nradius = 0.1', "radius is the region"),
    ('parts = ["lashes_upper_l"]\nmode = "surface"\ncollide = true', "collide must be"),
])
def test_bad_attach_entries_name_the_entry_and_the_problem(tmp_path, entry, message):
    """Catches a malformed [[attach]] entry loading silently (and then binding nothing)."""
    d = make_multipiece_head(tmp_path / "bad", attach=False)
    with open(d / "rig.toml", "a") as f:
        f.write(f"\n[[attach]]\n{entry}\n")
    with pytest.raises(RigError, match=message) as exc:
        load_rig(d)
    assert "[[attach]] #1" in str(exc.value)


@pytest.mark.parametrize("entry, message", [
    ('parts = ["eyeball_x"]\nmode = "rigid"', "no part named 'eyeball_x'"),
    ('parts = ["eyeball_l", "eye"]\nmode = "rigid"\n\n[[attach]]\nparts = ["eyeball_r"]\nmode = "rigid"',
     "is also in"),
    ('parts = ["teeth_lower"]\nmode = "rigid"\nto = "1-2"', "at least 3"),
    ('parts = ["teeth_lower"]\nmode = "rigid"\ncollide = true', "needs a round piece"),
    ('parts = ["999990-999999"]\nmode = "surface"', "not inside the mesh"),
])
def test_attach_entries_that_do_not_fit_the_mesh_are_rig_errors(tmp_path, entry, message):
    """Catches an unknown part, a vertex in two entries, a region too small for a rigid motion and
    a collision asked of a piece that is not round, passing unnoticed."""
    d = make_multipiece_head(tmp_path / "bad", attach=False)
    with open(d / "rig.toml", "a") as f:
        f.write(f"\n[[attach]]\n{entry}\n")
    with pytest.raises(RigError, match=message):
        pieces_from_rig(load_rig(d))


def test_the_multipiece_head_is_in_pieces_and_mirror_symmetric(rig, geo):
    """Catches a fixture that stops being what its users rely on: one component per part, closed
    eyeballs and teeth, open lash cards, lids clear of the eyeballs at rest, an exact mirror twin for
    every vertex, and `_r` lines that are the `_l` lines mirrored vertex for vertex."""
    from evolution.lines import line_from_rig
    from runtime.parts import components

    mesh = rig.mesh
    labels = components(mesh)
    assert labels.max() + 1 == len(geo.parts)
    for name, ids in geo.parts.items():
        assert len(np.unique(labels[ids])) == 1 and (labels == labels[ids[0]]).sum() == len(ids), name
        f = geo.faces_of[name].astype(np.int64)
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        closed = bool((np.unique(e, axis=0, return_counts=True)[1] == 2).all())
        assert closed == (name.startswith(("eyeball", "teeth"))), name
    v = mesh.vertices
    assert np.array_equal(v[geo.twin, 0], -v[:, 0]) and np.array_equal(v[geo.twin, 1:], v[:, 1:])
    assert np.array_equal(geo.twin[geo.twin], np.arange(mesh.n_vertices))
    for side in ("l", "r"):
        centre, radius = geo.eyes[side]
        gap = np.linalg.norm(v[geo.parts["skin"]] - centre, axis=1) - radius
        assert gap.min() > 0.1 * radius
    for name in ("lid_upper", "lid_lower"):
        left, right = line_from_rig(rig, f"{name}_l"), line_from_rig(rig, f"{name}_r")
        assert np.array_equal(geo.twin[left.vertices], right.vertices)
    for name in ("lip_upper", "lip_lower", "jaw", "skull"):
        ln = line_from_rig(rig, name)
        assert np.array_equal(np.sort(geo.twin[ln.vertices]), np.sort(ln.vertices)), name
