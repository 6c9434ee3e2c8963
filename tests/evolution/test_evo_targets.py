"""Realistic targets (evolution.targets): the head rig's lines, the sculpted fields on the head
and the Frog, and the real blend-shape cases checked against the raw file bytes.

The regions, directions and reference values below are written from the geometry (where
the mouth, brows and eyes are on each mesh), not read back from the module.
"""

from __future__ import annotations

import json
import logging
import struct
import warnings

import numpy as np
import pytest

from evolution import targets as T
from evolution.lines import line_from_rig
from evolution.synthetic import head, mirror_map
from evolution.user import target_from_obj
from runtime.rig import load_rig
from tests.helpers import fetched_blendshapes

FLIP = np.array([-1.0, 1.0, 1.0])
HEAD_LINE_NAMES = {"lip_upper", "lip_lower", "mouth", "cheek_l", "cheek_r", "brow_l", "brow_r", "lid_l", "lid_r"}


@pytest.fixture(scope="module")
def rig_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("targets")


@pytest.fixture(scope="module")
def head_cases(rig_dir):
    return {c.name: c for c in T.head_cases(rig_dir)}


@pytest.fixture(scope="module")
def frog_cases():
    return {c.name: c for c in T.frog_cases()}


@pytest.fixture(scope="module")
def meshes(head_cases, frog_cases):
    return {name: load_rig(c.rig).mesh for name, c in {**head_cases, **frog_cases}.items()}


def _mag(d):
    return np.linalg.norm(d, axis=1)


# ---------------------------------------------------------------------------- the head rig


def test_wendland_values():
    """Catches a wrong profile: (1 − r)⁴(4r + 1) is 1, 0.1875, 0 at r = 0, ½, 1 and flat at both ends."""
    w = T.wendland(np.array([0.0, 0.5, 1.0, 1.5, 1e-6, 1 - 1e-6]))
    np.testing.assert_allclose(w[:4], [1.0, 0.1875, 0.0, 0.0], atol=1e-15)
    assert 1.0 - w[4] < 1e-10 and w[5] < 1e-20  # zero slope at 0 and at 1 (C2 needs both)


def test_head_rig_lines(rig_dir):
    """Catches lines that do not trace, lips that share more than their corners, a middle main
    point off the mirror plane, and right lines that are not the mirror images of the left."""
    rig = load_rig(T.head_rig(rig_dir))
    mesh = rig.mesh
    assert mesh.n_vertices == 5762 and rig.symmetry == {"axis": "x", "center": 0.0}
    assert set(rig.lines) == HEAD_LINE_NAMES
    lines = {n: line_from_rig(rig, n) for n in rig.lines}
    v = mesh.vertices.astype(np.float64)
    m = mirror_map(mesh)
    up, low = lines["lip_upper"], lines["lip_lower"]
    assert set(up.vertices) & set(low.vertices) == {up.vertices[0], up.vertices[-1]}
    assert (up.vertices[0], up.vertices[-1]) == (low.vertices[0], low.vertices[-1])
    corner = v[up.vertices[-1]]
    assert 0.2 < corner[0] < 0.35 and corner[2] > 0.5  # left corner, on the front
    for line, sign in ((up, 1), (low, -1)):
        middle = v[line.main_vertices[1]]
        assert middle[0] == 0.0 and sign * (middle[1] - corner[1]) > 0.05  # upper bowed up, lower down
        np.testing.assert_array_equal(m[line.vertices], line.vertices[::-1])
    for side in ("cheek", "brow", "lid"):
        np.testing.assert_array_equal(m[lines[f"{side}_l"].vertices], lines[f"{side}_r"].vertices)
        assert v[lines[f"{side}_l"].vertices, 0].min() > 0
    mouth = lines["mouth"]
    assert mouth.closed and set(mouth.vertices) == set(up.vertices) | set(low.vertices)
    # heights: lid under brow, both above the cheek, which is above-outside the corner
    y = {n: v[lines[n].main_vertices[1], 1] for n in ("brow_l", "lid_l", "cheek_l")}
    assert y["brow_l"] > y["lid_l"] + 0.1 > y["cheek_l"] + 0.1 > corner[1] + 0.1
    assert v[lines["cheek_l"].vertices, 0].min() > corner[0]


def test_head_rig_is_written_once(rig_dir):
    """Catches a cache that rewrites every time (paths and disk caches keyed on it would churn)
    and one that keeps a damaged rig.toml."""
    path = T.head_rig(rig_dir)
    toml = path / "rig.toml"
    stamp = toml.stat().st_mtime_ns
    assert T.head_rig(rig_dir) == path and toml.stat().st_mtime_ns == stamp
    good = toml.read_text()
    toml.write_text(good.replace("lip_upper", "lip_uper"))
    T.head_rig(rig_dir)
    assert toml.read_text() == good


# ---------------------------------------------------------------------------- the sculpted fields


def test_cases_are_finite_sized_and_named(head_cases, frog_cases, meshes):
    """Catches NaNs, a wrong shape, magnitudes far from 'a few % of d_max', and line names the
    rig does not have."""
    assert set(head_cases) == {f"head/{k}" for k in ("smile", "brow_raise", "brow_raise_l", "lid_close", "mouth_open")}
    assert set(frog_cases) == {f"frog/{k}" for k in ("smile", "brow_raise", "lid_close", "mouth_open")}
    for name, case in {**head_cases, **frog_cases}.items():
        mesh = meshes[name]
        d = case.displacement
        assert d.shape == (mesh.n_vertices, 3) and d.dtype == np.float64 and np.isfinite(d).all(), name
        assert 0.01 <= _mag(d).max() / mesh.d_max <= 0.05, name
        rig = load_rig(case.rig)
        for line in set(case.lines) | set(case.lines_multi):
            assert line_from_rig(rig, line).n >= 3, (name, line)
        assert set(case.lines) <= set(case.lines_multi), name


def test_symmetric_fields_are_mirror_symmetric(head_cases, frog_cases, meshes):
    """Catches a mirrored half put back with the wrong sign or on the wrong vertices; the
    one-sided brow raise must fail the same check (the check can fail)."""
    for name, case in {**head_cases, **frog_cases}.items():
        mesh = meshes[name]
        m = mirror_map(mesh)
        err = np.abs(case.displacement[m] * FLIP - case.displacement).max() / mesh.d_max
        if name == "head/brow_raise_l":
            assert err > 0.01, err
        else:
            assert err <= 1e-12, (name, err)


def test_fields_are_smooth(head_cases, frog_cases, meshes):
    """Catches a hard edge (a cut-off, a jump between Voronoi cells of line sources): no edge
    changes by more than 0.75 of the field's largest displacement (the head at f = 24 has edges
    of ≈ 0.04 and bumps of radius ≥ 0.09, which Wendland's slope 2.1/R lets change by ≈ 0.6)."""
    for name, case in {**head_cases, **frog_cases}.items():
        e = meshes[name].edges
        jump = _mag(case.displacement[e[:, 0]] - case.displacement[e[:, 1]]).max()
        assert jump <= 0.75 * _mag(case.displacement).max(), (name, jump / _mag(case.displacement).max())


def _lipschitz(mesh, d):
    e = mesh.edges
    v = mesh.vertices.astype(np.float64)
    return (_mag(d[e[:, 0]] - d[e[:, 1]]) / _mag(v[e[:, 0]] - v[e[:, 1]])).max() / _mag(d).max()


def test_fields_stay_smooth_when_the_mesh_is_refined(tmp_path):
    """Catches a discontinuous field: its edge slope grows as edges shrink (×1.5 from f = 24 to
    f = 36), a smooth field's stays put."""
    coarse = {c.name: c for c in T.head_cases(tmp_path, 24)}
    fine = {c.name: c for c in T.head_cases(tmp_path, 36)}
    mc, mf = head(24), head(36)
    for name in coarse:
        ratio = _lipschitz(mf, fine[name].displacement) / _lipschitz(mc, coarse[name].displacement)
        assert ratio < 1.25, (name, ratio)


HEAD_REGIONS = {
    # motion: vertices that must stay still (rest x, y, z) — written from where the features are
    "smile": lambda x, y, z: (y > 0.1) | (z < 0.2) | ((np.abs(x) < 0.04) & (y < -0.45)),
    "brow_raise": lambda x, y, z: (y < 0.05) | (z < 0.1) | (np.abs(x) > 0.7),
    "brow_raise_l": lambda x, y, z: (y < 0.05) | (x < -0.35),
    "lid_close": lambda x, y, z: (y < 0.0) | (y > 0.37) | (np.abs(x) < 0.12) | (np.abs(x) > 0.55),
    "mouth_open": lambda x, y, z: (y > 0.0) | (z < -0.2),
}


def test_head_fields_are_zero_away_from_their_region(head_cases, meshes, rig_dir):
    """Catches a field that leaks over the head (no compact support) or sits in the wrong place;
    and checks each moves its feature the right way."""
    rig = load_rig(T.head_rig(rig_dir))
    v = rig.mesh.vertices.astype(np.float64)
    ln = {n: line_from_rig(rig, n) for n in rig.lines}
    for motion, still in HEAD_REGIONS.items():
        d = head_cases[f"head/{motion}"].displacement
        far = still(*v.T)
        assert np.all(d[far] == 0.0), (motion, _mag(d[far]).max())
        assert (~far).sum() > 0 and np.count_nonzero(_mag(d)) > 50, motion
    smile = head_cases["head/smile"].displacement
    corner, mid = ln["lip_upper"].main_vertices[[2, 1]]
    assert smile[corner, 1] > 0 and smile[corner, 0] > 0  # up and out (the left corner, +x)
    assert _mag(smile)[mid] <= 0.1 * _mag(smile).max() and _mag(smile)[ln["lip_lower"].main_vertices[1]] <= 0.1 * _mag(smile).max()
    assert head_cases["head/brow_raise"].displacement[ln["brow_l"].main_vertices[1], 1] > 0
    assert head_cases["head/lid_close"].displacement[ln["lid_l"].main_vertices[1], 1] < 0
    mo = head_cases["head/mouth_open"].displacement
    assert mo[ln["lip_lower"].main_vertices[1], 1] < -0.5 * _mag(mo).max()
    assert 0 < mo[ln["lip_upper"].main_vertices[1], 1] < 0.3 * _mag(mo).max()
    # wider towards the cheek than towards the chin: count moving vertices above and below the corner
    moving = _mag(smile) > 0.05 * _mag(smile).max()
    cy = v[corner, 1]
    assert (moving & (v[:, 1] > cy + 0.1)).sum() > 2 * (moving & (v[:, 1] < cy - 0.1)).sum()


def test_frog_fields_leave_the_eyeballs_and_far_skin_still(frog_cases, meshes):
    """Catches distances that cross from the head skin onto the eyeballs (separate components)
    and fields that spread over the body; checks each moves its feature the right way."""
    from scipy.sparse.csgraph import connected_components

    from evolution.lines import edge_graph

    rig = load_rig("frog")
    mesh = rig.mesh
    v = mesh.vertices.astype(np.float64)
    _, label = connected_components(edge_graph(mesh), directed=False)
    skin = np.bincount(label).argmax()
    mouth = line_from_rig(rig, "mouth").vertices
    corners = mouth[[np.argmax(v[mouth, 0]), np.argmin(v[mouth, 0])]]
    brows = np.concatenate([line_from_rig(rig, n).vertices for n in ("brow_l", "brow_r")])
    eyes = np.concatenate([line_from_rig(rig, n).vertices for n in ("eye_l", "eye_r")])
    near = {  # (ids the motion is about, how far from them in space anything may move)
        "smile": (corners, 0.3), "brow_raise": (brows, 0.25), "lid_close": (eyes, 0.12), "mouth_open": (mouth, 0.6),
    }
    from scipy.spatial import cKDTree

    for motion, (ids, reach) in near.items():
        d = frog_cases[f"frog/{motion}"].displacement
        assert np.all(d[label != skin] == 0.0), motion
        dist = cKDTree(v[ids]).query(v)[0]
        assert np.all(d[dist > reach] == 0.0), (motion, dist[_mag(d) > 0].max())
    lid = frog_cases["frog/lid_close"].displacement
    eye = line_from_rig(rig, "eye_l")
    assert lid[eye.main_vertices[0], 1] < -0.5 * _mag(lid).max()  # the lid's top comes down
    assert _mag(lid)[eye.main_vertices[2]] <= 0.05 * _mag(lid).max()  # the lower lid stays
    assert frog_cases["frog/smile"].displacement[corners[0], 1] > 0
    mo = frog_cases["frog/mouth_open"].displacement
    low_mid, up_mid = mouth[line_from_rig(rig, "mouth").main[2]], mouth[0]  # main points: upper middle first
    assert mo[low_mid, 1] < -0.5 * _mag(mo).max() and mo[up_mid, 1] >= 0


def test_target_obj_round_trips(head_cases, frog_cases, meshes, tmp_path):
    """Catches an OBJ in another vertex order or precision than `mimesys evolve --target` reads."""
    for name in ("head/smile", "frog/lid_close"):
        case = {**head_cases, **frog_cases}[name]
        path = T.write_target_obj(case, tmp_path / "t.obj")
        got = target_from_obj(meshes[name], path)
        assert np.abs(got - case.displacement).max() <= 1e-6 * meshes[name].d_max, name
        assert not list(tmp_path.glob(".*partial"))


# ---------------------------------------------------------------------------- real blend shapes


@pytest.fixture(scope="module")
def real(rig_dir):
    cube = fetched_blendshapes("AnimatedMorphCube/AnimatedMorphCube.gltf")
    fetched_blendshapes("sydney/sydney.md2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Sydney's mesh is wound inconsistently (MeshWarning on load)
        cases = {c.name: c for c in T.real_cases(cube.parents[1], rig_dir / "real")}
    return cube.parents[1], cases


def test_real_cases_are_empty_without_the_sets(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="evolution.targets"):
        assert T.real_cases(tmp_path / "none", tmp_path / "rigs") == []
    assert "fetch_blendshapes.sh" in caplog.text and "sydney.md2" in caplog.text


def _md2_vertex(raw: bytes, frame: int, vertex: int) -> np.ndarray:
    """One vertex of one MD2 frame, decoded by hand: header ints at 4·k, frame = 12 B scale,
    12 B translate, 16 B name, then 4 B per vertex (x, y, z, normal index)."""
    frame_size, = struct.unpack_from("<i", raw, 16)
    ofs_frames, = struct.unpack_from("<i", raw, 56)
    o = ofs_frames + frame * frame_size
    scale = struct.unpack_from("<3f", raw, o)
    shift = struct.unpack_from("<3f", raw, o + 12)
    q = struct.unpack_from("<3B", raw, o + 40 + 4 * vertex)
    return np.array([q[i] * scale[i] + shift[i] for i in range(3)])


def _md2_frame_index(raw: bytes, name: str) -> int:
    frame_size, = struct.unpack_from("<i", raw, 16)
    n_frames, = struct.unpack_from("<i", raw, 40)
    ofs_frames, = struct.unpack_from("<i", raw, 56)
    for f in range(n_frames):
        o = ofs_frames + f * frame_size + 24
        if raw[o:o + 16].split(b"\0")[0] == name.encode():
            return f
    raise AssertionError(name)


@pytest.mark.filterwarnings("ignore:.*wound inconsistently")  # the MD2's own triangles (10 edges)
def test_sydney_targets_are_the_frame_deltas(real):
    """Catches a wrong frame, a wrong vertex order, a target taken from frame 0 instead of the
    motion's first frame, and an arm line that is not on the moving arm."""
    cache, cases = real
    raw = (cache / "sydney" / "sydney.md2").read_bytes()
    assert raw[:4] == b"IDP2"
    for motion, (a, b) in {"arm_point": ("point3", "point5"), "arm_wave": ("wave5", "wave7")}.items():
        case = cases[f"sydney/{motion}"]
        ia, ib = _md2_frame_index(raw, a), _md2_frame_index(raw, b)
        rig = load_rig(case.rig)
        mesh = rig.mesh
        d_max = mesh.d_max
        for k in (0, 57, 104, 124, 200, 341):
            rest, target = _md2_vertex(raw, ia, k), _md2_vertex(raw, ib, k)
            assert np.abs(mesh.vertices[k] - rest).max() <= 1e-6 * d_max
            assert np.abs(case.displacement[k] - (target - rest)).max() <= 1e-6 * d_max, (motion, k)
        arm = line_from_rig(rig, "arm")
        m = _mag(case.displacement)
        assert m[arm.vertices[-1]] >= 0.9 * m.max() and m[arm.vertices[0]] <= 0.35 * m.max()  # hand, shoulder
        assert not set(arm.vertices) & set(line_from_rig(rig, "arm_back").vertices)


def test_morph_cube_targets_from_the_bytes(real):
    """Catches a target not welded consistently, a subdivision that does not interpolate the
    morph linearly (as a renderer does), or the node transform applied to one side only."""
    cache, cases = real
    path = cache / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"
    doc = json.loads(path.read_text())
    buf = (path.parent / doc["buffers"][0]["uri"]).read_bytes()
    prim = doc["meshes"][0]["primitives"][0]

    def vec3(accessor: int, i: int) -> np.ndarray:
        a = doc["accessors"][accessor]
        view = doc["bufferViews"][a["bufferView"]]
        return np.array(struct.unpack_from("<3f", buf, view.get("byteOffset", 0) + a.get("byteOffset", 0) + 12 * i))

    names = [doc["accessors"][t["POSITION"]]["name"] for t in prim["targets"]]
    assert sorted(names) == ["angle", "thin"]
    rig = load_rig(cases["morphcube/thin"].rig)
    mesh = rig.mesh
    v = mesh.vertices.astype(np.float64)
    for name, t in zip(names, prim["targets"]):
        case = cases[f"morphcube/{name}"]
        for i in range(24):  # every original vertex: its welded copy carries its delta
            p = vec3(prim["attributes"]["POSITION"], i)
            k = int(np.argmin(_mag(v - p)))
            assert _mag(v[k:k + 1] - p)[0] <= 1e-7
            np.testing.assert_allclose(case.displacement[k], vec3(t["POSITION"], i), atol=1e-9)
        # an edge's middle: the mean of its corners' deltas (the morph is linear along a face)
        for i, j in ((0, 3), (4, 5), (2, 6)):
            pi, pj = vec3(prim["attributes"]["POSITION"], i), vec3(prim["attributes"]["POSITION"], j)
            k = int(np.argmin(_mag(v - 0.5 * (pi + pj))))
            assert _mag(v[k:k + 1] - 0.5 * (pi + pj))[0] <= 1e-7
            want = 0.5 * (vec3(t["POSITION"], i) + vec3(t["POSITION"], j))
            np.testing.assert_allclose(case.displacement[k], want, atol=1e-9)
        assert case.magnitude(mesh.d_max) > 0.3
    bottom = line_from_rig(rig, "bottom")
    assert bottom.closed and np.allclose(v[bottom.vertices, 1], v[:, 1].min())
    assert line_from_rig(rig, "belt").n == bottom.n
