"""Surface-bound vertices placed per frame (runtime.bound) on every blend path, against a placement
written here in float64 from the library's stored bindings: between a motion's samples the lashes keep
their distance to their bound skin point, at the samples they are where the motion baked them, and a
library without bindings blends exactly as its morph targets say."""

from __future__ import annotations

import dataclasses
import json
import struct

import numpy as np
import pytest

from evolution.attach import pieces_from_rig
from evolution.genome import MainPath
from evolution.multipiece import head_geometry, make_multipiece_head
from evolution.session import NewIndividual, Session
from evolution.space import space_from_rig
from runtime.blend.cpu import CpuBlend
from runtime.blend.gpu import ComputeBlend, FeedbackBlend
from runtime.blend.packed import MotionPack
from runtime.errors import LibraryError
from runtime.library import read_library, read_library_file, write_library
from runtime.library_merge import merge_libraries
from runtime.motion import Library
from runtime.rig import load_rig
from tests.helpers import angles_deg, reference_normals

pytestmark = pytest.mark.gl

BACKENDS = ["numba", "numpy", "compute", "feedback"]
NINE = [k / 8 for k in range(9)]


@pytest.fixture(scope="module")
def blink(tmp_path_factory):
    """(rig, geometry, library path) of a session's export: the left upper lid turned down 0.75 rad
    about the eye and the jaw opened 0.2 rad about its hinge (4 samples: their chords shorten the
    lashes' offsets and bend the lower teeth between them)."""
    tmp = tmp_path_factory.mktemp("bound")
    rig = load_rig(make_multipiece_head(tmp / "head"))
    space = space_from_rig(rig, ["lid_upper_l", "jaw"], genes=False)
    c = head_geometry().eyes["l"][0]
    lid, mid = space.lines[0].main_vertices, space.lines[0].main_vertices[1]
    paths = [MainPath("rigid", (0, 0, 0), (0.75 if v == mid else 0.0, 0, 0), c) if v in lid else
             MainPath("rigid", (0, 0, 0), (0.2, 0, 0), (0.0, -0.05, 0.0)) for v in space.slots]
    with Session(tmp / "session") as session:
        (ident,) = session.add([NewIndividual(space.rest().with_paths(paths), "hand", {})])
        session.save("blink", ident)
        session.export(tmp / "blink.glb", space)
    return rig, head_geometry(), tmp / "blink.glb"


def _make(kind, ctx, pack):
    if kind in ("numba", "numpy"):
        return CpuBlend(pack, use_numba=kind == "numba")
    return (ComputeBlend if kind == "compute" else FeedbackBlend)(ctx, pack)


def _positions(blend, w) -> np.ndarray:
    out = blend.blend(np.array([w]))
    out = blend.read() if hasattr(blend, "read") else out
    return out[:, :3].astype(np.float64)


def _unit(a):
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def _placed(bound, faces_by_corner, x):
    """(P, 3) p' = q + o_1 e1 + o_2 e2 + o_3 n on positions x (V, 3) float64, from the stored β, o and
    triangles; the corner normals are the area-weighted sums of the corner's skin faces."""
    tri = bound.corners[bound.tri_corner]
    corner_n = np.stack([np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]).sum(axis=0)
                         for f in faces_by_corner])
    beta, o = bound.bary, bound.local
    n = _unit((beta[:, :, None] * corner_n[bound.tri_corner]).sum(axis=1))
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    q = beta[:, :1] * a + beta[:, 1:2] * b + beta[:, 2:] * c
    edge = b - a
    e1 = _unit(edge - (edge * n).sum(axis=1, keepdims=True) * n)
    return q + o[:, :1] * e1 + o[:, 1:2] * np.cross(n, e1) + o[:, 2:] * n, q


def _corner_faces(bound):
    s = bound.corner_start
    return [bound.corner_faces[s[c] : s[c + 1]] for c in range(bound.corners.size)]


def _rigid(rest, x, region, piece):
    """(k, 3) the piece's rest positions moved by the rotation and translation that best map the region's
    rest positions onto x (least squares: the SVD of the centred cross-covariance, no reflection)."""
    a, b = rest[region], x[region]
    u, _, vt = np.linalg.svd((a - a.mean(0)).T @ (b - b.mean(0)))
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ s @ u.T
    return (rest[piece] - a.mean(0)) @ r.T + b.mean(0)


def _expected(lib, rest, w):
    """(positions (V, 3) float64: the baked blend with the bound vertices placed on its skin and the rigid
    pieces moved rigidly with their regions, q (P, 3))."""
    x = rest + lib["blink"].dense(rest.shape[0], w).astype(np.float64)
    faces = _corner_faces(lib.bound)
    p, q = _placed(lib.bound, faces, x)
    p0, _ = _placed(lib.bound, faces, rest)
    skin = x.copy()
    x[lib.bound.vertices] = rest[lib.bound.vertices] + (p - p0)
    r = lib.bound.rigid
    for _, first, count, rf, rc in r.entries:
        region, piece = r.regions[rf : rf + rc], r.vertices[first : first + count]
        if np.abs(skin[region] - rest[region]).max() > 0:
            x[piece] = _rigid(rest, skin, region, piece)
    return x, q


def test_the_library_carries_the_bindings_the_motions_were_baked_with(blink):
    """Catches bindings lost on export or reading (ids, β, o, corner faces), a frame other than the
    bake's (placing on the rest skin must give every bound vertex its rest position) and a binding
    that is not the mesh's lashes."""
    rig, geo, path = blink
    lib = read_library(path)
    want = pieces_from_rig(rig).bound()
    b = lib.bound
    for name in ("vertices", "tri_corner", "bary", "local", "corners", "corner_start", "corner_faces"):
        assert np.array_equal(getattr(b, name), getattr(want, name)), name
    assert b.key == lib["blink"].meta["pieces"]["attach"] and b.entries == want.entries
    lashes = np.concatenate([geo.parts[p] for p in ("lashes_upper_l", "lashes_lower_l", "lashes_upper_r",
                                                     "lashes_lower_r")])
    assert np.array_equal(np.sort(b.vertices), np.sort(lashes))
    rest = rig.mesh.vertices.astype(np.float64)
    p0, q0 = _placed(b, _corner_faces(b), rest)
    assert np.abs(p0 - rest[b.vertices]).max() <= 1e-12 * rig.mesh.d_max
    assert np.allclose(np.linalg.norm(p0 - q0, axis=1), np.linalg.norm(b.local, axis=1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", BACKENDS)
def test_bound_vertices_keep_their_gap_at_every_weight(gl_ctx, blink, kind):
    """Catches the linear blend between samples left on the lashes (their gap to the bound skin point
    drifts by ~1e-4·d_max at 5/8 here), a placement on the wrong positions (rest, or before the blend),
    a wrong frame on one path (CPU, compute, transform feedback), a bound vertex that moves where
    the skin does not, and normals shaded from the unplaced positions (placement after the normal pass)."""
    rig, _, path = blink
    lib = read_library(path)
    pack = MotionPack.from_library(lib, rig.mesh.vertices, rig.mesh.faces, rig.mesh.normals)
    rest, d_max, bv = rig.mesh.vertices.astype(np.float64), rig.mesh.d_max, lib.bound.vertices
    blend = _make(kind, gl_ctx, pack)
    try:
        drift = 0.0
        moved = np.concatenate([bv, lib.bound.rigid.vertices])
        for w in NINE:
            out = blend.blend(np.array([w]))
            out = (blend.read() if hasattr(blend, "read") else out).astype(np.float64)
            x = out[:, :3]
            # the normals are those of the placed surface: the placement runs before the normal pass
            assert angles_deg(out[moved, 3:], reference_normals(x, rig.mesh.faces)[moved]).max() <= 0.1, (kind, w)
            want, q = _expected(lib, rest, w)
            assert np.abs(x - want).max() <= 1e-6 * d_max, (kind, w)
            gap = np.linalg.norm(x[bv] - q, axis=1) - np.linalg.norm(lib.bound.local, axis=1)
            assert np.abs(gap).max() <= 1e-6 * d_max, (kind, w)
            baked = rest[bv] + lib["blink"].dense(rest.shape[0], w)[bv]
            drift = max(drift, float(np.abs(x[bv] - baked).max()))
        assert drift > 1e-5 * d_max  # the placement did something the baked blend does not
        assert gl_ctx.error == "GL_NO_ERROR"
    finally:
        if hasattr(blend, "release"):
            blend.release()


@pytest.mark.parametrize("kind", BACKENDS)
def test_at_its_samples_a_motion_gives_its_baked_positions(gl_ctx, blink, kind):
    """Catches a placement that disagrees with the bake where both are defined: at w = j/S every
    vertex, the lashes included, is where the library's morph targets put it."""
    rig, _, path = blink
    lib = read_library(path)
    pack = MotionPack.from_library(lib, rig.mesh.vertices, rig.mesh.faces, rig.mesh.normals)
    rest, d_max = rig.mesh.vertices.astype(np.float64), rig.mesh.d_max
    blend = _make(kind, gl_ctx, pack)
    try:
        for j in range(lib["blink"].segments + 1):
            w = j / lib["blink"].segments
            x = _positions(blend, w)
            assert np.abs(x - (rest + lib["blink"].dense(rest.shape[0], w))).max() <= 1e-6 * d_max, (kind, w)
        assert np.array_equal(_positions(blend, 0.0), rest)  # at rest exactly the rest positions
    finally:
        if hasattr(blend, "release"):
            blend.release()


@pytest.mark.parametrize("kind", BACKENDS)
def test_rigid_pieces_stay_rigid_at_every_weight(gl_ctx, blink, kind):
    """Catches the chord of the jaw's turn left on the lower teeth between samples (6e-6·d_max off rigid
    at 1/8 here), a rigid motion fitted on the wrong positions, and a still piece (the eyeballs: their
    region does not move) that moves."""
    rig, geo, path = blink
    lib = read_library(path)
    pack = MotionPack.from_library(lib, rig.mesh.vertices, rig.mesh.faces, rig.mesh.normals)
    rest, d_max = rig.mesh.vertices.astype(np.float64), rig.mesh.d_max
    pairwise = lambda y: np.linalg.norm(y[:, None] - y[None], axis=2)  # noqa: E731
    blend = _make(kind, gl_ctx, pack)
    try:
        for w in NINE:
            x = _positions(blend, w)
            for part in ("teeth_lower", "teeth_upper", "eyeball_l", "eyeball_r"):
                p = geo.parts[part]
                assert np.abs(pairwise(x[p]) - pairwise(rest[p])).max() <= 1e-6 * d_max, (kind, w, part)
            for part in ("eyeball_l", "eyeball_r", "teeth_upper"):
                assert np.array_equal(x[geo.parts[part]], rest[geo.parts[part]]), (kind, w, part)
            if w:
                teeth = geo.parts["teeth_lower"]
                assert np.abs(x[teeth] - rest[teeth]).max() > 1e-3 * d_max  # the jaw takes them along
    finally:
        if hasattr(blend, "release"):
            blend.release()


def test_a_library_without_bindings_blends_its_morph_targets_as_before(blink, tmp_path):
    """Catches an older library (no ``bound``) that does not load, or that is placed anyway, and a
    placement that changes a vertex it does not own: without the block every vertex is the baked
    linear blend, with it every vertex but the bound and rigid ones has the same bits."""
    rig, _, path = blink
    lib = read_library(path)
    lib.bound = None
    write_library(tmp_path / "old.glb", lib, rig.mesh)
    old = read_library_file(tmp_path / "old.glb")
    assert old.library.bound is None and "bound" not in old.document.json["extras"]["mimesys"]
    rest, v = rig.mesh.vertices, rig.mesh.n_vertices
    plain = CpuBlend(MotionPack.from_library(old.library, rest, rig.mesh.faces, rig.mesh.normals))
    placed = CpuBlend(MotionPack.from_library(read_library(path), rest, rig.mesh.faces, rig.mesh.normals))
    bound = read_library(path).bound
    others = np.setdiff1d(np.arange(v), np.concatenate([bound.vertices, bound.rigid.vertices]))
    for w in NINE:
        a, b = plain.blend(np.array([w]))[:, :3].copy(), placed.blend(np.array([w]))[:, :3]
        baked = (rest.astype(np.float64) + old.library["blink"].dense(v, w))
        assert np.abs(a - baked).max() <= 1e-6 * rig.mesh.d_max
        assert np.array_equal(a[others], b[others]), w


def test_merge_keeps_the_bindings_and_a_bad_block_is_named(blink, tmp_path):
    """Catches `library merge` dropping the bindings (the merged blink would play baked again), and a
    truncated ``bound`` block read as if it were whole."""
    rig, _, path = blink
    lib = read_library(path)
    other = Library(lib.n_vertices, [dataclasses.replace(lib["blink"], name="blink_2")])
    write_library(tmp_path / "b.glb", other, rig.mesh)
    merged, mesh, extras, _ = merge_libraries([path, tmp_path / "b.glb"])
    write_library(tmp_path / "m.glb", merged, mesh, extras=extras)
    back = read_library(tmp_path / "m.glb")
    assert back.names == ["blink", "blink_2"]
    assert np.array_equal(back.bound.local, lib.bound.local) and back.bound.key == lib.bound.key
    raw = (tmp_path / "m.glb").read_bytes()
    jlen = struct.unpack("<I", raw[12:16])[0]
    doc = json.loads(raw[20 : 20 + jlen])
    doc["extras"]["mimesys"]["bound"]["count"] += 1
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + raw[20 + jlen :]
    (tmp_path / "bad.glb").write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    with pytest.raises(LibraryError, match=r"bad\.glb.*extras\.mimesys\.bound"):
        read_library(tmp_path / "bad.glb")


def test_a_motion_baked_with_an_older_binding_is_placed_once(blink):
    """Catches a motion of an earlier binding (a session's older material, another merged file) whose baked
    lash and teeth entries stay in the blend while the placement moves them too (they would move twice)."""
    rig, _, path = blink
    lib = read_library(path)
    m = lib["blink"]
    older = Library(lib.n_vertices, [dataclasses.replace(m, meta={**m.meta, "pieces": {**m.meta["pieces"],
                                                                                    "attach": "0123456789abcdef"}})])
    older.bound = lib.bound
    mesh = rig.mesh
    now = CpuBlend(MotionPack.from_library(lib, mesh.vertices, mesh.faces, mesh.normals))
    then = CpuBlend(MotionPack.from_library(older, mesh.vertices, mesh.faces, mesh.normals))
    for w in (0.3, 0.625, 1.0):
        assert np.array_equal(now.blend(np.array([w])), then.blend(np.array([w]))), w


def test_the_rigid_regions_sum_alike_compiled_and_in_numpy(blink):
    """Catches the numpy fallback of the rigid regions' blend (used without numba) drifting from the
    compiled one: the same region positions at every weight, extrapolated ones included."""
    from runtime.blend.packed import frame_params
    from runtime.bound import RigidPlacer, _region_sum, _region_sum_numpy

    rig, _, path = blink
    lib = read_library(path)
    pack = MotionPack.from_library(lib, rig.mesh.vertices, rig.mesh.faces, rig.mesh.normals)
    rp = RigidPlacer(pack)
    for w in NINE + [1.3]:
        active, level, f = frame_params(np.array([w]), pack.segments, pack.clamp)
        lv = np.full(pack.n_motions, -1, np.int64)
        ff = np.zeros(pack.n_motions, np.float32)
        lv[active], ff[active] = level, f
        a, b = rp.rest_u.copy(), rp.rest_u.copy()
        _region_sum(a, rp.motion, rp.row, rp.at, lv, ff, pack.counts, pack.level_start, pack.levels)
        _region_sum_numpy(b, rp.motion, rp.row, rp.at, lv, ff, pack.counts, pack.level_start, pack.levels)
        assert np.abs(a - b).max() <= 1e-12 and (w == 0 or np.abs(a - rp.rest_u).max() > 0), w


def test_library_info_names_the_pieces_placed_per_frame(blink, capsys):
    """Catches a library whose bound pieces `library info` does not show (a modeller cannot tell a
    library that places its lashes from one that only bakes them)."""
    import argparse

    from runtime.library_cli import cmd_info, describe

    _, geo, path = blink
    d = describe(path)
    lashes = sum(len(geo.parts[p]) for p in ("lashes_upper_l", "lashes_lower_l", "lashes_upper_r", "lashes_lower_r"))
    assert [e["vertices"] for e in d["bound"]["surface"]] == [lashes]
    assert {e["name"] for e in d["bound"]["rigid"]} == {"eyeball_l", "eyeball_r", "teeth_upper", "teeth_lower"}
    assert cmd_info(argparse.Namespace(library=path, json=False)) == 0
    assert "placed per frame: lashes_upper_l+" in capsys.readouterr().out


def test_a_bound_block_naming_a_vertex_beyond_the_mesh_is_one_clear_error(blink, tmp_path):
    """Catches a ``bound`` block whose ids run past the mesh read anyway (the kernels would write out of
    bounds): the reader names the file and the block."""
    _, _, path = blink
    raw = bytearray(path.read_bytes())
    jlen = struct.unpack("<I", raw[12:16])[0]
    doc = json.loads(raw[20 : 20 + jlen])
    view = doc["bufferViews"][doc["extras"]["mimesys"]["bound"]["views"]["vertices"]]
    at = 20 + jlen + 8 + view.get("byteOffset", 0)  # the BIN chunk's data, then the view
    raw[at : at + 4] = struct.pack("<I", 10**7)
    (tmp_path / "far.glb").write_bytes(bytes(raw))
    with pytest.raises(LibraryError, match=r"far\.glb.*bound vertices must be distinct ids below"):
        read_library(tmp_path / "far.glb")
