"""The bundled Frog: its generator builds a clean, symmetric, deterministic rig."""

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
from scipy.sparse.csgraph import dijkstra  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from rigs.frog import build as frog_build  # noqa: E402
from runtime.library import read_library_with_mesh  # noqa: E402
from runtime.mesh import load_mesh  # noqa: E402
from runtime.rig import load_rig  # noqa: E402

FROG_DIR = Path(frog_build.__file__).resolve().parent


@pytest.fixture(scope="module")
def rig_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("frog")
    frog_build.build(out)
    return out


@pytest.fixture(scope="module")
def rig(rig_dir):
    return load_rig(rig_dir)


@pytest.fixture(scope="module")
def mesh(rig):
    return rig.mesh


@pytest.fixture(scope="module")
def library(rig_dir):
    return read_library_with_mesh(rig_dir / "motions.glb")


def test_rig_directory_is_complete(rig_dir, rig):
    for name in ("frog.glb", "motions.glb", "rig.toml", "mapping.toml", "demo.csv"):
        assert (rig_dir / name).is_file(), name
    assert rig.name == "frog"
    assert rig.symmetry == {"axis": "x", "center": 0.0}
    assert rig.material == {"elasticity": 0.3, "mu": 2.0, "inner": 0.5, "samples": 4}
    assert rig.library_path == (rig_dir / "motions.glb").resolve()


def test_vertex_count_and_colors(mesh):
    assert 10_000 <= mesh.n_vertices <= 30_000
    assert mesh.colors is not None and mesh.colors.shape == (mesh.n_vertices, 4)
    assert np.all((mesh.colors >= 0) & (mesh.colors <= 1))
    # a head width of about 1, +Y up
    lo, hi = mesh.bounds
    assert 1.0 <= hi[0] - lo[0] <= 1.6
    assert hi[1] > 0.4 and lo[1] < -0.4


def test_mesh_is_one_clean_closed_surface(mesh):
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert tm.is_watertight
    assert tm.is_winding_consistent
    assert tm.volume > 0  # outward normals
    assert len(tm.split(only_watertight=False)) == 1
    assert len(np.unique(np.sort(mesh.faces, axis=1), axis=0)) == mesh.n_faces
    # no degenerate triangles
    assert tm.area_faces.min() > 1e-9


def test_front_is_plus_z_and_eyes_on_top(mesh):
    # the face looks toward +Z: the nose/snout is the front-most part near x = 0
    v = mesh.vertices
    front = v[np.argmax(v[:, 2])]
    assert abs(front[0]) < 0.3
    # the highest points are the eyes, one on each side
    top = v[v[:, 1] > v[:, 1].max() - 0.02]
    assert (top[:, 0] > 0.1).any() and (top[:, 0] < -0.1).any()


def test_symmetric_about_x(mesh):
    v = mesh.vertices.astype(np.float64)
    mirrored = v * np.array([-1.0, 1.0, 1.0])
    d, _ = cKDTree(v).query(mirrored)
    assert d.max() < 1e-3 * mesh.d_max


def test_mirror_symmetric_vertex_for_vertex_and_edge_for_edge(mesh):
    """Catches a mesh whose triangulation is not its own mirror image (marching cubes on the
    whole grid left 18,958 of 74,682 edges without a twin, so left and right lines differed)."""
    v = mesh.vertices
    twin_pos = v * np.array([-1.0, 1.0, 1.0], np.float32)
    d, twin = cKDTree(v).query(twin_pos)
    assert d.max() == 0.0  # every vertex has a twin at exactly the mirrored position
    assert np.array_equal(twin[twin], np.arange(mesh.n_vertices))
    on_plane = twin == np.arange(mesh.n_vertices)
    assert np.all(v[on_plane, 0] == 0.0) and not np.any(v[~on_plane, 0] == 0.0)
    edges = {tuple(e) for e in mesh.edges.tolist()}
    mirrored_edges = {tuple(sorted(e)) for e in twin[mesh.edges].tolist()}
    assert mirrored_edges == edges
    # faces too, with the winding reversed by the reflection
    faces = {tuple(np.roll(f, -int(np.argmin(f)))) for f in mesh.faces.tolist()}
    flipped = twin[mesh.faces][:, ::-1]
    assert {tuple(np.roll(f, -int(np.argmin(f)))) for f in flipped.tolist()} == faces


def test_deterministic(rig_dir, tmp_path):
    frog_build.build(tmp_path)
    for name in ("frog.glb", "motions.glb", "rig.toml", "demo.csv", "mapping.toml"):
        assert (tmp_path / name).read_bytes() == (rig_dir / name).read_bytes(), name


def test_frog_glb_has_no_motions_and_matches_library_mesh(rig_dir, library):
    base = load_mesh(rig_dir / "frog.glb")
    lib_mesh, _ = library
    np.testing.assert_array_equal(base.vertices, lib_mesh.vertices)
    np.testing.assert_array_equal(base.faces, lib_mesh.faces)
    assert len(read_library_with_mesh(rig_dir / "frog.glb")[1]) == 0


EXPECTED_MOTIONS = {
    "jaw_open", "smile_l", "smile_r", "frown_l", "frown_r", "mouth_narrow",
    "brow_raise_l", "brow_raise_r", "brow_frown", "blink_l", "blink_r",
    "look_l", "look_r", "cheek_puff", "throat_pulse",
}


def test_motions_are_sparse_linear_and_named(library, mesh):
    _, lib = library
    assert EXPECTED_MOTIONS <= set(lib.names)
    for m in lib:
        assert m.segments == 1, m.name
        assert 0 < m.support < 0.5 * mesh.n_vertices, m.name
        assert np.abs(m.offsets).max() > 0.01, f"{m.name} barely moves"
        assert m.clamp[0] <= 0.0 and m.clamp[1] >= 1.0


def _moved(lib, name, n, tol=1e-5):
    d = lib[name].dense(n)
    return np.linalg.norm(d, axis=1) > tol, d


def test_left_right_motions_stay_on_their_side(library, mesh):
    _, lib = library
    v = mesh.vertices
    n = mesh.n_vertices
    for base in ("blink", "smile", "frown", "brow_raise"):
        left, _ = _moved(lib, f"{base}_l", n)
        right, _ = _moved(lib, f"{base}_r", n)
        assert (v[left, 0] > 0).all(), base
        assert (v[right, 0] < 0).all(), base
        # mirror images of each other: same support size within a few per cent
        assert abs(left.sum() - right.sum()) <= 0.05 * left.sum()


def test_motions_move_the_intended_regions(library, mesh):
    _, lib = library
    v = mesh.vertices
    n = mesh.n_vertices
    top = v[:, 1].max()
    # jaw: the lower jaw goes down, nothing above the eyes moves
    moved, d = _moved(lib, "jaw_open", n)
    assert d[moved, 1].mean() < -0.02
    assert v[moved, 1].max() < 0.15
    # blink: the upper lid comes down, only around the left eye (top of the head)
    moved, d = _moved(lib, "blink_l", n)
    assert (v[moved, 1] > 0.1).all()
    assert d[moved, 1].min() < -0.1
    # brow raise goes up, on the top of the head
    moved, d = _moved(lib, "brow_raise_l", n)
    assert (v[moved, 1] > top - 0.35).all()
    assert d[moved, 1].max() > 0.02 and d[moved, 1].mean() > 0
    # smiles lift the mouth corners, frowns drop them
    _, d = _moved(lib, "smile_l", n)
    assert d[:, 1].max() > 0.04
    _, d = _moved(lib, "frown_l", n)
    assert d[:, 1].min() < -0.04
    # the vocal sac inflates below the mouth
    moved, d = _moved(lib, "throat_pulse", n)
    assert (v[moved, 1] < 0.0).all()
    # looks: pupils move sideways on both eyes, toward +x for look_l
    moved, d = _moved(lib, "look_l", n)
    assert d[moved, 0].mean() > 0
    assert (v[moved, 0] > 0).any() and (v[moved, 0] < 0).any()
    # cheek puff pushes outward
    moved, d = _moved(lib, "cheek_puff", n)
    normals = mesh.normals[moved]
    assert np.einsum("ij,ij->i", d[moved], normals).mean() > 0


def _edge_graph(mesh):
    e = mesh.edges
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1).astype(np.float64)
    g = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_vertices,) * 2).tocsr()
    return g + g.T


def _path(graph, a, b):
    _, pred = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    out = [b]
    while out[-1] != a:
        out.append(int(pred[out[-1]]))
        assert out[-1] >= 0, "no path"
    return out[::-1]


def test_lines_anchor_on_the_mesh_and_follow_their_features(rig, mesh):
    names = {"upper_lip", "lower_lip", "brow_l", "brow_r", "upper_lid_l", "upper_lid_r", "cheek_l", "cheek_r"}
    assert names <= set(rig.lines)
    assert any(line.closed for line in rig.lines.values())
    graph = _edge_graph(mesh)
    v = mesh.vertices.astype(np.float64)
    for line in rig.lines.values():
        a = line.anchors
        assert len(a) >= 3, line.name
        assert all(0 <= i < mesh.n_vertices for i in a), line.name
        assert len(set(a)) == len(a), line.name
        # the shortest edge path through the anchors stays near the anchor polyline
        seq = a + [a[0]] if line.closed else a
        for p, q in zip(seq, seq[1:]):
            path = _path(graph, p, q)
            seg = v[q] - v[p]
            t = np.clip(((v[path] - v[p]) @ seg) / max(seg @ seg, 1e-12), 0, 1)
            off = np.linalg.norm(v[path] - (v[p] + t[:, None] * seg), axis=1)
            assert off.max() < max(0.35 * np.linalg.norm(seg), 0.02), (line.name, p, q)
        # and the anchors themselves are a chain of near neighbours (no jumps across the face)
        gaps = np.linalg.norm(np.diff(v[seq], axis=0), axis=1)
        assert gaps.max() < 0.12, line.name


def test_lines_are_mirror_pairs(rig, mesh):
    v = mesh.vertices
    for base in ("brow", "upper_lid", "cheek"):
        left = v[rig.lines[f"{base}_l"].anchors]
        right = v[rig.lines[f"{base}_r"].anchors]
        assert (left[:, 0] > 0).all() and (right[:, 0] < 0).all()
        assert np.abs(left * [-1, 1, 1] - right).max() < 0.02


def _read_csv(path: Path):
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


@pytest.mark.parametrize("where", ["committed", "built"])
def test_demo_timeline(where, rig_dir, library):
    path = FROG_DIR / "demo.csv" if where == "committed" else rig_dir / "demo.csv"
    header, data = _read_csv(path)
    _, lib = library
    assert header[0] == "time"
    assert len(set(header)) == len(header)
    assert all(name in lib for name in header[1:])
    t = data[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert 10.0 <= t[-1] <= 15.0
    assert np.all(np.diff(t) <= 0.05)  # dense enough for linear interpolation
    assert np.isfinite(data).all()
    # every column is used and the weights stay inside the clamps
    for k, name in enumerate(header[1:], 1):
        col = data[:, k]
        lo, hi = lib[name].clamp
        assert col.max() > 0.2, name
        assert col.min() >= lo - 1e-9 and col.max() <= hi + 1e-9, name


def test_demo_csv_is_what_make_demo_writes(tmp_path):
    from rigs.frog import make_demo

    make_demo.write(tmp_path / "demo.csv")
    assert (tmp_path / "demo.csv").read_bytes() == (FROG_DIR / "demo.csv").read_bytes()


def test_mapping_template(rig_dir, library):
    _, lib = library
    raw = tomllib.loads((rig_dir / "mapping.toml").read_text(encoding="utf-8"))
    assert raw["devices"] == {"glove": "sim://glove?seed=1", "face": "sim://face?seed=2"}
    names = [m["name"] for m in raw["motion"]]
    assert len(names) == len(set(names))
    assert set(names) <= set(lib.names)
    assert {"jaw_open", "smile_l", "blink_l", "brow_raise_l", "cheek_puff"} <= set(names)
    for m in raw["motion"]:
        assert isinstance(m["input"], str) and m["input"]
        lo, hi = m.get("range", [0.0, 1.0])
        assert 0.0 <= lo < hi <= 1.0
    for e in raw.get("expression", []):
        assert set(e["weights"]) <= set(lib.names)
