"""The bundled Frog: its generator builds a clean, symmetric, deterministic rig of evolved motions."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

pytest.importorskip("skimage")
trimesh = pytest.importorskip("trimesh")

from scipy.sparse import coo_matrix  # noqa: E402
from scipy.sparse.csgraph import connected_components, dijkstra  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from rigs.frog import body  # noqa: E402
from rigs.frog import build as frog_build  # noqa: E402
from runtime.library import read_library_file  # noqa: E402
from runtime.mesh import load_mesh  # noqa: E402
from runtime.rig import load_rig  # noqa: E402

FROG_DIR = Path(frog_build.__file__).resolve().parent
FLIP = np.array([-1.0, 1.0, 1.0], np.float32)


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")  # the bundled build (cached once per generator version)


@pytest.fixture(scope="module")
def rig_dir(rig) -> Path:
    return rig.directory


@pytest.fixture(scope="module")
def mesh(rig):
    return rig.mesh


@pytest.fixture(scope="module")
def libfile(rig):
    return read_library_file(rig.library_path)


@pytest.fixture(scope="module")
def library(libfile):
    return libfile.library


@pytest.fixture(scope="module")
def twin(mesh):
    d, j = cKDTree(mesh.vertices).query(mesh.vertices * FLIP)
    assert d.max() == 0.0
    return j


def test_rig_directory_is_complete(rig_dir, rig):
    """Catches a build that leaves out a file the rig names or a user needs (mappings, sessions)."""
    for name in ("frog.glb", "motions.glb", "rig.toml", "mapping.toml", "mapping-arkit.toml", "mapping-desk.toml",
                 "mapping-weather.toml", "demo.csv", "sessions.csv", "weather.mcap"):
        assert (rig_dir / name).is_file(), name
    assert rig.name == "frog"
    assert rig.symmetry == {"axis": "x", "center": 0.0}
    assert rig.material == {"elasticity": 0.09, "mu": 2.0, "inner": 0.4, "samples": 4}
    assert rig.library_path == (rig_dir / "motions.glb").resolve()
    assert rig.file("sessions") == (rig_dir / "sessions.csv").resolve()


def test_vertex_count_and_colors(mesh):
    """Catches a mesh far off the intended resolution or with colours outside 0..1."""
    assert 25_000 <= mesh.n_vertices <= 45_000  # 34,600 head and eyeballs, ~7,000 the arms
    assert mesh.colors is not None and mesh.colors.shape == (mesh.n_vertices, 4)
    assert np.all((mesh.colors >= 0) & (mesh.colors <= 1))
    lo, hi = mesh.bounds
    assert 1.0 <= hi[0] - lo[0] <= 1.6
    assert hi[1] > 0.4 and lo[1] < -0.4


def _components(mesh):
    e = mesh.edges
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(mesh.n_vertices,) * 2)
    return connected_components(g, directed=False)[1]


def _arms(mesh, labels):
    """The labels of the two arm pieces: the components after the head and the eyeballs that are not round."""
    out = []
    for lab in range(labels.max() + 1):
        v = mesh.vertices[labels == lab].astype(np.float64)
        r = np.linalg.norm(v - v.mean(axis=0), axis=1)
        if lab != np.argmax(np.bincount(labels)) and r.std() > 1e-3:
            out.append(lab)
    return out


def test_head_is_one_closed_surface_and_the_eyeballs_are_spheres(mesh):
    """Catches holes, flipped or degenerate triangles in the head, or eyeballs that are not round."""
    labels = _components(mesh)
    sizes = np.bincount(labels)
    assert len(sizes) == 5  # the head, two eyeballs, two arms
    head = int(np.argmax(sizes))
    faces = mesh.faces[labels[mesh.faces[:, 0]] == head]
    tm = trimesh.Trimesh(mesh.vertices, faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert len(np.unique(np.sort(mesh.faces, axis=1), axis=0)) == mesh.n_faces
    assert trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).area_faces.min() > 1e-9
    for lab in set(range(5)) - {head} - set(_arms(mesh, labels)):
        v = mesh.vertices[labels == lab].astype(np.float64)
        r = np.linalg.norm(v - v.mean(axis=0), axis=1)
        assert r.std() < 1e-5 and 0.1 < r.mean() < 0.25
        ball = trimesh.Trimesh(mesh.vertices, mesh.faces[labels[mesh.faces[:, 0]] == lab], process=False)
        assert ball.is_watertight and ball.volume > 0


def test_the_arms_are_closed_pieces_of_their_own_after_the_head_within_its_frame(mesh):
    """Catches arms joined to the head (every head vertex id would move, and the 77 face motions with
    them), arms with holes or flipped faces, arms sticking out of the bust's frame (the default camera
    would shrink the face), or arms far over their triangle budget."""
    labels = _components(mesh)
    arms = _arms(mesh, labels)
    assert len(arms) == 2
    ids = np.flatnonzero(np.isin(labels, arms))
    first = mesh.n_vertices - len(ids)  # the head and eyeballs' vertex count
    assert (ids == np.arange(first, mesh.n_vertices)).all()  # appended after the head and eyeballs
    assert first == 29_480 + len(body.eyeballs()[0])  # the head's and the eyeballs' ids unchanged by the arms
    lo, hi = mesh.vertices[:first].min(axis=0), mesh.vertices[:first].max(axis=0)
    assert (mesh.vertices[ids] >= lo).all() and (mesh.vertices[ids] <= hi).all()  # d_max and the camera as before
    faces = mesh.faces[np.isin(labels[mesh.faces[:, 0]], arms)]
    assert len(faces) <= 15_000
    for lab in arms:
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces[labels[mesh.faces[:, 0]] == lab], process=False)
        assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    head = mesh.vertices[:first]
    arm = mesh.vertices[ids]
    assert np.abs(arm[:, 0]).max() <= np.abs(head[:, 0]).max() + 0.02   # inside the bust's width
    assert arm[:, 1].min() >= head[:, 1].min()                           # above the flat cut
    assert (mesh.vertices[ids, 0] > 0).sum() == len(ids) // 2            # one each side


def test_a_software_renderer_still_draws_the_frog_at_level_1(mesh):
    """Catches arms painted with so much contrast that a level of detail keeps them whole (13,200
    triangles at every level): the Frog's level 1 then passed the software renderer's 30,000 and
    `--lod auto` fell to level 2, a coarser face. Only the eyeballs are drawn whole."""
    from runtime.lod import AUTO_TRIANGLES, kept_whole, level_triangles

    labels = _components(mesh)
    whole = kept_whole(mesh)
    assert sorted(np.flatnonzero(whole).tolist()) == sorted(set(range(5)) - {int(np.argmax(np.bincount(labels)))}
                                                              - set(_arms(mesh, labels)))
    assert level_triangles(mesh, 1) <= AUTO_TRIANGLES


def test_front_is_plus_z_and_eyes_on_top(mesh):
    """Catches a rotated or mirrored frame (+Y up, looking toward +Z)."""
    labels = _components(mesh)
    v = mesh.vertices[labels == np.argmax(np.bincount(labels))]  # the head (the hands reach further forward)
    front = v[np.argmax(v[:, 2])]
    assert abs(front[0]) < 0.3
    top = v[v[:, 1] > v[:, 1].max() - 0.02]
    assert (top[:, 0] > 0.1).any() and (top[:, 0] < -0.1).any()


def test_mirror_symmetric_vertex_for_vertex_and_edge_for_edge(mesh, twin):
    """Catches a mesh whose triangulation is not its own mirror image (marching cubes on the
    whole grid left 18,958 of 74,682 edges without a twin, so left and right lines differed)."""
    v = mesh.vertices
    assert np.array_equal(twin[twin], np.arange(mesh.n_vertices))
    on_plane = twin == np.arange(mesh.n_vertices)
    assert np.all(v[on_plane, 0] == 0.0) and not np.any(v[~on_plane, 0] == 0.0)
    edges = {tuple(e) for e in mesh.edges.tolist()}
    assert {tuple(sorted(e)) for e in twin[mesh.edges].tolist()} == edges
    faces = {tuple(np.roll(f, -int(np.argmin(f)))) for f in mesh.faces.tolist()}
    flipped = twin[mesh.faces][:, ::-1]
    assert {tuple(np.roll(f, -int(np.argmin(f)))) for f in flipped.tolist()} == faces


def test_body_and_rig_toml_are_deterministic(rig_dir, tmp_path):
    """Catches a generator whose output depends on anything but its source (set order, threads)."""
    frog_build.build(tmp_path, library=False)
    assert (tmp_path / "frog.glb").read_bytes() == (rig_dir / "frog.glb").read_bytes()
    ours = (tmp_path / "rig.toml").read_text().splitlines()
    bundled = [ln for ln in (rig_dir / "rig.toml").read_text().splitlines()
               if not ln.startswith(("library =", "mapping =", "sessions =", "take ="))]
    assert ours == bundled


def test_frog_glb_has_no_motions_and_matches_library_mesh(rig_dir, libfile):
    """Catches a library built over another mesh than the body the rig names."""
    base = load_mesh(rig_dir / "frog.glb")
    np.testing.assert_array_equal(base.vertices, libfile.mesh.vertices)
    np.testing.assert_array_equal(base.faces, libfile.mesh.faces)
    assert len(read_library_file(rig_dir / "frog.glb").library) == 0


def test_at_least_75_evolved_motions_named_as_arkit_where_one_fits(library):
    """Catches a library short of the paper's ~80 motions, provisional or linear motions left in, or
    ARKit shapes under other names (a phone's face tracker would drive nothing)."""
    from devices.decoders.osc import ARKIT52

    assert len(library) >= 75
    arkit = [n for n in library.names if n in ARKIT52]
    assert len(arkit) == 51 and "tongueOut" not in library  # the Frog has no tongue
    for m in library:
        assert m.segments == 4, m.name
        assert not m.meta.get("provisional"), m.name
        for key in ("genome", "line", "material", "session", "individual", "operator", "parents", "seed",
                    "ancestry"):
            assert key in m.meta, (m.name, key)
        assert m.meta["genome"]["samples"] == 4 and m.meta["genome"]["line"] == m.meta["line"]
        assert 0 < m.support, m.name
        assert np.abs(m.offsets).max() > 0.005, f"{m.name} barely moves"
        assert m.clamp[0] <= 0.0 and m.clamp[1] >= 1.0


def _pairs(names):
    for n in names:
        if n.endswith("Left") and n[:-4] + "Right" in names:
            yield n, n[:-4] + "Right"
        elif n.endswith("_l") and n[:-2] + "_r" in names:
            yield n, n[:-2] + "_r"


def test_left_and_right_motions_are_exact_mirrors(library, mesh, twin):
    """Catches mirrored motions that differ (the old mesh made them 2-3 % asymmetric) or a _l motion
    acting on the frog's right (+x is its left)."""
    n = mesh.n_vertices
    v = mesh.vertices
    pairs = list(_pairs(library.names))
    assert len(pairs) >= 25
    for left, right in pairs:
        scale = np.abs(library[left].offsets).max()
        for w in (0.25, 0.5, 1.0):
            dl, dr = library[left].dense(n, w), library[right].dense(n, w)
            mirrored = np.zeros_like(dl)
            mirrored[twin] = dl * FLIP
            assert np.abs(mirrored - dr).max() <= 3e-5 * scale, (left, right, w)  # float32 sums of ~200 terms
        if left.startswith(("eye", "brow", "cheek", "shrug")):
            moved = np.linalg.norm(library[left].dense(n), axis=1) > 1e-5
            assert (v[moved, 0] > 0).all(), left  # one-sided motions stay on their side
        if left.startswith(("nose", "nostril", "mouthSmile", "mouthFrown", "mouthDimple")):
            size = np.linalg.norm(library[left].dense(n), axis=1)
            assert size[v[:, 0] < 0].max() <= 0.15 * size.max(), left  # ... or barely cross the middle


def _moved(lib, name, n, tol=1e-5):
    d = lib[name].dense(n)
    return np.linalg.norm(d, axis=1) > tol, d


def test_motions_move_the_intended_regions(library, mesh):
    """Catches motions grown on the wrong line, with the wrong sign, or reaching the wrong parts."""
    v = mesh.vertices
    n = mesh.n_vertices
    labels = _components(mesh)
    head = labels == np.argmax(np.bincount(labels))
    moved, d = _moved(library, "jawOpen", n)
    assert d[moved, 1].mean() < -0.005 and d[:, 1].min() < -0.1 and head[moved].all()
    size = np.linalg.norm(d, axis=1)
    assert size[v[:, 1] > 0.2].max() < 0.02 * size.max()  # above the nose the face stays put
    moved, d = _moved(library, "eyeBlinkLeft", n)
    assert (v[moved, 1] > 0.1).all() and head[moved].all()  # the lids move, never the eyeball
    assert d[moved, 1].min() < -0.08
    moved, d = _moved(library, "brow_raise_l", n)
    assert d[moved, 1].max() > 0.03 and d[moved, 1].mean() > 0
    assert library["mouthSmileLeft"].dense(n)[:, 1].max() > 0.05
    assert library["mouthFrownLeft"].dense(n)[:, 1].min() < -0.04
    moved, d = _moved(library, "croak", n)
    assert (v[moved, 1] < 0.1).all() and d[moved, 2].max() > 0.06
    # looks turn only the eyeball: its vertices stay on its sphere (to float rounding and the
    # interpolation of the turn)
    moved, d = _moved(library, "eyeLookOutLeft", n)
    assert not head[moved].any() and d[moved, 0].max() > 0.03
    # a head turn carries the eyeballs with it
    moved, _ = _moved(library, "head_turn_l", n)
    assert (~head[moved]).sum() > 1000 and (v[moved, 1] < -0.3).any()
    # the gestures move their own arm only; the face motions never reach an arm; a shrug takes the
    # upper arm along (carried: the arm does not come off the shoulder)
    arm_l = np.isin(labels, _arms(mesh, labels)) & (v[:, 0] > 0)
    for name in ("arm_wave_l", "arm_point_l", "palm_open_l", "hand_shrug_l", "thumbs_up_l"):
        moved, d = _moved(library, name, n)
        assert arm_l[moved].all() and np.linalg.norm(d, axis=1).max() > 0.1, name
    for name in ("jawOpen", "mouthSmileLeft", "eyeBlinkLeft", "cheek_puff_l"):
        moved, _ = _moved(library, name, n)
        assert not arm_l[moved].any(), name
    moved, d = _moved(library, "shrug_l", n)
    top = arm_l & (v[:, 1] > -0.45)
    assert d[top, 1].max() > 0.05 and d[arm_l & ~top, 1].max() < d[top, 1].max()


def _edge_graph(mesh):
    e = mesh.edges
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1).astype(np.float64)
    g = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_vertices,) * 2).tocsr()
    return g + g.T


def test_lines_anchor_on_the_mesh_and_mirror(rig, mesh, twin):
    """Catches lines whose anchors jump across the face, or left/right lines that differ (vertex for
    vertex, so mirrored genomes give mirrored motions) and middle lines not symmetric."""
    from evolution.lines import line_from_rig
    from evolution.operators import LineFrame

    assert {"mouth", "brows", "eye_l", "eye_r", "gaze_h_l", "head", "throat"} <= set(rig.lines)
    v = mesh.vertices.astype(np.float64)
    for name in rig.lines:
        line = line_from_rig(rig, name)
        gaps = np.linalg.norm(np.diff(v[line.vertices], axis=0), axis=1)
        assert gaps.max() < 0.05, name  # a chain of edges
        if name.endswith("_l"):
            other = line_from_rig(rig, name[:-2] + "_r")
            assert np.array_equal(twin[line.vertices], other.vertices), name
        elif not name.endswith("_r"):
            assert set(twin[line.vertices]) == set(line.vertices), name
            assert LineFrame.of(mesh, line, 4, rig.symmetry).rig_plane, name  # main points pair up


def _read_csv(path: Path):
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


@pytest.mark.parametrize("where", ["committed", "built"])
def test_demo_timeline(where, rig_dir, library):
    """Catches a demo timeline naming motions the library lacks or leaving their clamps."""
    path = FROG_DIR / "demo.csv" if where == "committed" else rig_dir / "demo.csv"
    header, data = _read_csv(path)
    assert header[0] == "time" and len(set(header)) == len(header)
    assert all(name in library for name in header[1:])
    t = data[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and 10.0 <= t[-1] <= 15.0
    assert np.all(np.diff(t) <= 0.05) and np.isfinite(data).all()
    for k, name in enumerate(header[1:], 1):
        col = data[:, k]
        lo, hi = library[name].clamp
        assert col.max() > 0.2, name
        assert col.min() >= lo - 1e-9 and col.max() <= hi + 1e-9, name


def test_demo_csv_is_what_make_demo_writes(tmp_path):
    """Catches a committed demo.csv edited by hand or stale against make_demo.py."""
    from rigs.frog import make_demo

    make_demo.write(tmp_path / "demo.csv")
    assert (tmp_path / "demo.csv").read_bytes() == (FROG_DIR / "demo.csv").read_bytes()


def test_sessions_were_recorded_on_this_mesh_and_these_lines(rig):
    """Catches a changed body or line set whose sessions were not recorded again (the log's
    genomes would land on other vertices): the log's header holds the lines' hash and the mesh's
    signature (counts, faces, run means of the positions, which float rounding does not move)."""
    from rigs.frog.studio import check_log

    assert check_log(rig, FROG_DIR / "sessions.csv") is None, "the mesh or lines changed: python -m rigs.frog.studio"

def test_a_head_or_body_motion_carries_each_eyeball_whole(mesh, library):
    """Catches the head's and the shoulders' motions bending the eyeballs they carry (each ball vertex took
    the distances of the skin nearest to it, so a head turn moved the ball's front more than its back: the
    pupil cut in two, white streaks across it): every motion but the gaze moves each ball by one offset
    per sample (a translation with its socket), or not at all; the gaze motions, on lines on the balls,
    turn them."""
    labels = connected_components(coo_matrix((np.ones(3 * len(mesh.faces)), (np.repeat(mesh.faces[:, 0], 3),
                                                                          mesh.faces[:, [1, 2, 0]].ravel())),
                                             shape=(mesh.n_vertices,) * 2), directed=False)[1]
    v = mesh.vertices.astype(np.float64)
    balls = []
    for k in np.unique(labels):
        ids = np.flatnonzero(labels == k)
        r = np.linalg.norm(v[ids] - v[ids].mean(axis=0), axis=1)
        if r.std() < 1e-3 * r.mean():
            balls.append(ids)
    assert len(balls) == 2
    carried = 0
    for m in library:
        for ids in balls:
            at = np.searchsorted(m.indices, ids).clip(0, len(m.indices) - 1)
            inside = m.indices[at] == ids
            if not inside.any():
                continue
            if m.name.startswith("eyeLook"):
                continue  # the gaze turns the ball (tests/frog: the pupils' looks)
            off = m.offsets[:, at].astype(np.float64)
            assert inside.all(), (m.name, int(inside.sum()), len(ids))  # the whole ball or none of it
            assert np.abs(off - off[:, :1]).max() <= 1e-7 * mesh.d_max, m.name
            carried += int(np.abs(off).max() > 1e-4 * mesh.d_max)
    assert carried >= 8, carried  # the head's turns, nods and tilts and the body's moves do carry them
