"""The modeller's journey (issue 20): a head of several pieces, from a mesh to a performed library, in the studio
— as real `mimesys` processes: the studio played from scripts under the test display (clicks, drags, keys at
window coordinates), the CLI for export, merge and render. What is read back is what a modeller sees: the
studio's log and layout.json, rig.toml, the library files, the rendered positions.

The head is `evolution.multipiece`'s (skin, four lash strips, two eyeballs, two rows of teeth; the lashes
bound to the skin, the eyeballs and upper teeth rigid to the skull line, the lower teeth to the jaw line), its
lid lines taken out of rig.toml so the modeller draws one. The steps: pick a lid line on the mesh (the lashes
and eyeballs over it hidden), evolve a blink with a drag at t = 0.5 (the handle moves, the camera does not),
mirror it onto the other lid, redefine the lid line and reopen the old session (it opens, the old blink
exports byte for byte), evolve a jaw over two lines with a material gene, merge the libraries and perform them
with `render --weights`. In the rendered frames, computed here in float64 from the head's geometry (not by
`evolution.attach`): the lashes keep their distance to the skin point each is bound to (its nearest skin
triangle at rest, the same barycentric point on the moved skin) at every weight, the eyeballs are
still through the blinks, every rigid piece stays rigid (through nine weights of the jaw too), and no lid
vertex or edge enters an eyeball at nine weights of each blink.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.journeys.journey import ROOT, mimesys

pytestmark = [pytest.mark.slow, pytest.mark.gl]

LASHES = ("lashes_upper_l", "lashes_lower_l", "lashes_upper_r", "lashes_lower_r")
RIGID = ("eyeball_l", "eyeball_r", "teeth_upper", "teeth_lower")


def _run(argv, cwd, display=None, timeout=300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if display:
        env["DISPLAY"] = display
    r = subprocess.run(mimesys() + [str(a) for a in argv], cwd=str(cwd), env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, f"mimesys {' '.join(map(str, argv))}: {r.stderr[-3000:]}"
    return r


class Studio:
    """`mimesys evolve RIG --session DIR --script ...` runs, one per script, as the modeller's sittings."""

    def __init__(self, rig: Path, work: Path, display: str):
        self.rig, self.work, self.display, self.n = rig, work, display, 0

    def play(self, session: str, events: list[dict]) -> tuple[list[dict], Path]:
        self.n += 1
        shots = self.work / f"sitting{self.n}"
        shots.mkdir()
        script = shots / "events.jsonl"
        script.write_text("".join(json.dumps(e) + "\n" for e in events))
        r = _run(["evolve", self.rig, "--session", self.work / session, "--script", script, "--screenshot-dir",
                  shots], self.work, self.display)
        log = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
        assert not [e for e in log if "refused" in e], r.stdout[-3000:]
        return log, shots


def _layout(shots: Path, name: str) -> dict:
    return json.loads((shots / f"{name}.layout.json").read_text())


def _clicks(lay: dict, ids, mesh, centre, out_px: float) -> list[dict]:
    """Clicks `out_px` pixels outside the vertices `ids` (away from `centre` on the screen: on the lid, off
    the rim of the eye opening), through the view's camera in layout `lay`."""
    from evolution.studio.pick import project
    from runtime.render import Camera

    c = lay["camera"]
    cam = Camera(np.asarray(c["target"]), c["distance"], c["yaw"], c["pitch"], radius=0.5 * mesh.d_max)
    x0, y0, x1, y1 = lay["widgets"]["view"]
    rect = (x0, y0, x1 - x0, y1 - y0)
    px, _ = project(cam, rect, mesh.vertices[list(ids)].astype(np.float64))
    mid, _ = project(cam, rect, np.asarray(centre, np.float64)[None])
    away = (px - mid) / np.linalg.norm(px - mid, axis=1, keepdims=True)
    return [{"click": [float(x), float(y)]} for x, y in px + out_px * away]


def _bare_lids(rig: Path) -> None:
    """The head's rig.toml without its four lid lines: the modeller draws the lid (the skull, jaw and lip lines
    stay, [[attach]] binds pieces to two of them)."""
    toml = rig / "rig.toml"
    text, n = re.subn(r"\n\[lines\.lid_\w+\]\nanchors = \[[^\]]*\]\nclosed = \w+\n", "\n", toml.read_text())
    assert n == 4
    toml.write_text(text)


def _closest(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance (T,), barycentrics (T, 3)) of the point p (3,) to each triangle (a, b, c) (T, 3) in float64:
    the plane's foot where it is inside, else the nearest point of the three edges (clamped segments)."""
    e1, e2 = b - a, c - a
    g = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2), np.einsum("ij,ij->i", e2, e2)], 1)
    r1, r2 = np.einsum("ij,ij->i", p - a, e1), np.einsum("ij,ij->i", p - a, e2)
    det = g[:, 0] * g[:, 2] - g[:, 1] ** 2
    u = (g[:, 2] * r1 - g[:, 1] * r2) / det
    v = (g[:, 0] * r2 - g[:, 1] * r1) / det
    bary = np.stack([1.0 - u - v, u, v], 1)
    best = np.where((bary >= 0).all(axis=1), np.linalg.norm(a + u[:, None] * e1 + v[:, None] * e2 - p, axis=1),
                    np.inf)
    corners = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        s, d = corners[i], corners[j] - corners[i]
        t = np.clip(np.einsum("ij,ij->i", p - s, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        dist = np.linalg.norm(s + t[:, None] * d - p, axis=1)
        edge = np.zeros_like(bary)
        edge[:, i], edge[:, j] = 1.0 - t, t
        better = dist < best
        best = np.where(better, dist, best)
        bary = np.where(better[:, None], edge, bary)
    return best, bary


def _lash_binding(geo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lash vertex ids (L,), their skin triangles (L, 3), barycentrics (L, 3)): each lash vertex's closest point
    on the skin at rest (skin faces of positive area), found over every skin triangle."""
    v = geo.mesh.vertices.astype(np.float64)
    faces = geo.faces_of["skin"].astype(np.int64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    faces = faces[np.linalg.norm(np.cross(b - a, c - a), axis=1) > 0]
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    ids = np.concatenate([geo.parts[p] for p in LASHES])
    tris, barys = [], []
    for i in ids:
        dist, bary = _closest(v[i], a, b, c)
        k = int(np.argmin(dist))
        tris.append(faces[k])
        barys.append(bary[k])
    return ids, np.asarray(tris), np.asarray(barys)


def _bound_gap(x: np.ndarray, ids, tris, barys) -> np.ndarray:
    """(L,) distance of each lash vertex to its bound skin point in positions x (V, 3) float64."""
    q = np.einsum("lk,lkj->lj", barys, x[tris])
    return np.linalg.norm(x[ids] - q, axis=1)


def _lash_place(geo, x: np.ndarray, ids, tris, barys) -> np.ndarray:
    """(L, 3) float64 the lash vertices placed on the skin in positions x (V, 3), the surface binding's rule
    from its definition: q = Σ β_k x_k on the vertex's triangle (a, b, c), n the unit β-blend of the corners'
    area-weighted normals over the skin faces (positive area at rest), e1 the unit part of b − a across n,
    e2 = n × e1, and the vertex's rest offset p − q in that frame at rest carried to the frame in x."""
    rest = geo.mesh.vertices.astype(np.float64)
    faces = geo.faces_of["skin"].astype(np.int64)
    faces = faces[np.linalg.norm(np.cross(rest[faces[:, 1]] - rest[faces[:, 0]], rest[faces[:, 2]] - rest[faces[:, 0]]),
                                 axis=1) > 0]

    def frame(y):
        fn = np.cross(y[faces[:, 1]] - y[faces[:, 0]], y[faces[:, 2]] - y[faces[:, 0]])
        corner = np.zeros_like(y)
        for k in range(3):
            np.add.at(corner, faces[:, k], fn)
        unit = lambda a: a / np.linalg.norm(a, axis=1, keepdims=True)  # noqa: E731
        n = unit(np.einsum("lk,lkj->lj", barys, corner[tris]))
        edge = y[tris[:, 1]] - y[tris[:, 0]]
        e1 = unit(edge - np.einsum("lj,lj->l", edge, n)[:, None] * n)
        return np.einsum("lk,lkj->lj", barys, y[tris]), e1, np.cross(n, e1), n

    q0, *axes0 = frame(rest)
    o = np.stack([np.einsum("lj,lj->l", rest[ids] - q0, e) for e in axes0], axis=1)
    q, *axes = frame(x)
    return q + sum(o[:, k : k + 1] * axes[k] for k in range(3))


def _rigidly(rest: np.ndarray, x: np.ndarray, region, piece) -> np.ndarray:
    """(k, 3) float64 the piece's rest positions under the rotation and translation that best map its region's
    rest positions onto x (least squares: the SVD of the centred cross-covariance, reflection removed)."""
    a, b = rest[region], x[region]
    u, _, vt = np.linalg.svd((a - a.mean(axis=0)).T @ (b - b.mean(axis=0)))
    r = vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T
    return (rest[piece] - a.mean(axis=0)) @ r.T + b.mean(axis=0)


def _pairwise(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x[:, None] - x[None], axis=2)


def _take(path: Path, steps: list[dict], names) -> list[dict]:
    """A weight timeline with one step per 0.1 s, each held from 0.04 s before to 0.04 s after its time (a frame
    at 10 fps gets the step's exact weights however its time rounds)."""
    rows = ["time," + ",".join(names)]
    for k, w in enumerate(steps):
        for t in (0.1 * k - 0.04, 0.1 * k + 0.04):
            rows.append(f"{max(t, 0.0):.3f}," + ",".join(repr(float(w.get(n, 0.0))) for n in names))
    path.write_text("\n".join(rows) + "\n")
    return steps


def test_the_modeller_evolves_mirrors_redefines_and_performs_a_head_of_several_pieces(tmp_path, display):
    from evolution.multipiece import head_geometry, make_multipiece_head
    from runtime.library import read_library
    from runtime.rig import load_rig

    geo = head_geometry()
    mesh = geo.mesh
    rig = make_multipiece_head(tmp_path / "head")
    _bare_lids(rig)
    skin = set(geo.parts["skin"].tolist())
    eye_l = geo.eyes["l"][0]
    studio = Studio(rig, tmp_path, display)

    # 1. pick a lid line on the mesh, the lashes and eyeballs over it hidden
    _, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2},
                                 {"screenshot": "editor.png"}])
    at = _layout(shots, "editor")
    rim = geo.lines["lid_upper_l"][0]  # the rim of the left eye opening: inner corner, top, outer corner
    hide = [{"click": "pieces"}] + [{"click": f"piece.{k}"} for k in range(6)]  # four lash strips, two eyeballs
    name = [{"click": "line.name"}, {"key": "a", "mods": ["ctrl"]}]
    log, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2}, *hide,
                                   *name, {"text": "lid_l"}, *_clicks(at, rim, mesh, eye_l, 2.0),
                                   {"click": "line.save"}])
    saved = [e for e in log if e.get("done") == "save line"]
    assert [e["line"] for e in saved] == ["lid_l"] and _layout(shots, "final")["hidden"] == list(range(6))
    anchors = saved[0]["anchors"]
    assert set(anchors) <= skin  # every anchor on the skin, none on a lash or an eyeball
    v64 = mesh.vertices.astype(np.float64)
    assert np.linalg.norm(v64[anchors] - v64[rim], axis=1).max() < 0.02 * mesh.d_max  # where the clicks were
    assert load_rig(rig).lines["lid_l"].anchors == anchors

    # 2. a blink, corrected by a drag at t = 0.5: the handle follows the pointer, the camera stays
    half = [{"click": "time", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "0.5"}, {"key": "enter"},
            {"frames": 2}]
    log, shots = studio.play("s", [{"click": "line"}, {"click": "line.lid_l"}, {"click": "op.random"},
                                   {"settle": 60}, {"screenshot": "grid.png", "crop": "grid"}, {"click": "grid.0"},
                                   *half, {"screenshot": "before.png"},
                                   {"drag": ["point.1", {"by": [0, 28]}], "steps": 8},
                                   {"screenshot": "dragged.png"},
                                   {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "blink_l"},
                                   {"click": "keep"}, {"click": "tab.kept"}, {"click": "kept.blink_l.mirror"},
                                   {"settle": 60}, {"screenshot": "mirror.png"}, {"click": "export"}])
    grab = next(e for e in log if "grab" in e)
    drag = next(e for e in log if e.get("event") == "drag")
    before, after = _layout(shots, "before"), _layout(shots, "dragged")
    assert grab["weight"] == pytest.approx(0.5) and after["camera"] == before["camera"]
    # the handle follows the pointer; where the lid would enter the eyeball it slides over it instead (the
    # collision puts the point back out), so it ends near the pointer, not on it
    move = np.subtract(drag["to"], drag["at"])
    went = np.subtract(after["handles"]["1"], grab["handle"])
    assert np.dot(went, move) >= 0.8 * np.dot(move, move)
    assert np.linalg.norm(went - move) <= 0.25 * np.linalg.norm(move), (went, move)
    assert _layout(shots, "mirror")["lines"] == ["lid_r"] and "lid_r" in load_rig(rig).lines
    first_export = (rig / "motions.glb").read_bytes()
    assert read_library(rig / "motions.glb").names == ["blink_l", "blink_r"]
    assert load_rig(rig).library_path == (rig / "motions.glb").resolve()  # the first export became the library

    # 3. the lid line redefined (asked first: Replace); the old session still opens and exports the same bytes
    log, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2}, *hide,
                                   {"click": "line.edit"}, {"click": "line.edit.lid_l"}, {"click": "line.clear"},
                                   *_clicks(at, rim, mesh, eye_l, 7.0), {"click": "line.save"}, {"frames": 2},
                                   {"screenshot": "asked.png"}, {"click": "line.replace"}])
    replaced = [e for e in log if e.get("done") == "save line"]
    assert len(replaced) == 1 and replaced[0]["replaced"] and replaced[0]["anchors"] != anchors
    assert load_rig(rig).lines["lid_l"].anchors == replaced[0]["anchors"]
    _run(["evolve", rig, "--session", tmp_path / "s", "--export", tmp_path / "reopened.glb"], tmp_path)
    assert (tmp_path / "reopened.glb").read_bytes() == first_export

    # 4. a jaw over two lines with a material gene (the lower lip and the jaw), in a session of its own
    log, shots = studio.play("jaw", [{"click": "line"}, {"click": "line.lip_lower"}, {"click": "line"},
                                     {"click": "line.jaw", "mods": ["ctrl"]}, {"click": "line"},
                                     {"click": "genes.on"}, {"click": "op.random"}, {"click": "grid.3"},
                                     {"click": "gene.mu@0.95,0.5"}, {"screenshot": "jaw.png"},
                                     {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "jaw_open"},
                                     {"click": "keep"}, {"click": "export.path"}, {"key": "a", "mods": ["ctrl"]},
                                     {"text": str(tmp_path / "jaw.glb")}, {"click": "export"}])
    assert [d for d in (e.get("done") for e in log) if d in ("random", "genes", "keep", "export")] == \
        ["random", "genes", "keep", "export"]
    jaw = read_library(tmp_path / "jaw.glb")["jaw_open"]
    assert jaw.meta["lines"] == ["lip_lower", "jaw"] and jaw.meta["genome"]["genes"] is not None
    assert jaw.meta["operator"] == "genes" and jaw.meta["genome"]["genes"]["mu"] > 2.0

    # 5. merged into the rig's library, and performed from a weight timeline: each blink over nine weights,
    # then the jaw, then all three
    _run(["library", "merge", rig / "motions.glb", tmp_path / "jaw.glb", "-o", rig / "motions.glb"], tmp_path)
    lib = read_library(rig / "motions.glb")
    names = ["blink_l", "blink_r", "jaw_open"]
    assert lib.names == names
    nine = [k / 8 for k in range(9)]
    steps = _take(tmp_path / "take.csv", [{"blink_l": w} for w in nine] + [{"blink_r": w} for w in nine]
                  + [{"jaw_open": w} for w in nine] + [{"blink_l": 1.0, "blink_r": 1.0, "jaw_open": 1.0}],
                  names)
    _run(["render", rig, "--weights", tmp_path / "take.csv", "--output", f"png://{tmp_path / 'frames'}/",
          "--positions", tmp_path / "pos.npz", "--fps", "10", "--blend", "cpu"], tmp_path)
    with np.load(tmp_path / "pos.npz") as z:
        positions = z["positions"].astype(np.float64)
    assert positions.shape[0] >= len(steps) and len(list((tmp_path / "frames").glob("*.png"))) == positions.shape[0]
    rest, n, d_max = v64, mesh.n_vertices, mesh.d_max
    # the lashes' binding, from the head's geometry in float64; the library carries the same one (merged too)
    ids, tris, barys = _lash_binding(geo)
    gap0 = _bound_gap(rest, ids, tris, barys)
    bound = lib.bound
    assert bound is not None and np.array_equal(np.sort(bound.vertices), np.sort(ids))
    row = np.argsort(bound.vertices)[np.searchsorted(np.sort(bound.vertices), ids)]
    lib_q = np.einsum("lk,lkj->lj", bound.bary[row], rest[bound.triangles[row]])
    assert np.abs(lib_q - np.einsum("lk,lkj->lj", barys, rest[tris])).max() <= 1e-9 * d_max  # the same points
    # where two triangles are equally near (q on their shared edge or corner) the frame is the library's one's
    tie = ~(bound.triangles[row] == tris).all(axis=1)
    assert tie.sum() <= 0.05 * len(ids)
    tris, barys = np.where(tie[:, None], bound.triangles[row], tris), np.where(tie[:, None], bound.bary[row], barys)
    placed0 = _lash_place(geo, rest, ids, tris, barys)
    # the rigid pieces' regions: the traced skull line (eyeballs, upper teeth) and jaw line (lower teeth)
    from evolution.lines import line_from_rig

    head = load_rig(rig)
    regions = {p: line_from_rig(head, "jaw" if p == "teeth_lower" else "skull").vertices for p in RIGID}
    for name_, first, count, rf, rc in bound.rigid.entries:
        assert np.array_equal(np.sort(bound.rigid.regions[rf : rf + rc]), np.sort(regions[name_]))
    for frame, w in enumerate(steps):
        expected = rest + sum(lib[m].dense(n, w.get(m, 0.0)) for m in names)
        skin_x = expected.copy()
        # the lashes are placed on the blended skin each frame, not blended between the motion's samples, and
        # each rigid piece follows its region's best rigid motion
        expected[ids] = rest[ids] + _lash_place(geo, skin_x, ids, tris, barys) - placed0
        for part, region in regions.items():
            if np.abs(skin_x[region] - rest[region]).max() > 0:
                expected[geo.parts[part]] = _rigidly(rest, skin_x, region, geo.parts[part])
        np.testing.assert_allclose(positions[frame], expected, atol=1e-5 * d_max)

    # the pieces
    eyes = {s: (geo.parts[f"eyeball_{s}"], np.linalg.norm(rest[geo.parts[f"eyeball_{s}"]] - geo.eyes[s][0],
                                                            axis=1).max()) for s in "lr"}
    skin_ids = geo.parts["skin"]
    edges = np.concatenate([geo.faces_of["skin"][:, [0, 1]], geo.faces_of["skin"][:, [1, 2]],
                            geo.faces_of["skin"][:, [2, 0]]])
    moved = 0.0
    for frame, w in enumerate(steps):
        x = positions[frame]
        for part in RIGID:  # rigid in every frame, whatever moves it
            p = geo.parts[part]
            assert np.abs(_pairwise(x[p]) - _pairwise(rest[p])).max() <= 1e-6 * d_max, (frame, part)
        if "jaw_open" in w:
            continue
        (side,) = [m[-1] for m in w]
        weight = w[f"blink_{side}"]
        # at every weight, not only at the motion's samples: the lashes follow the lid
        assert np.abs(_bound_gap(x, ids, tris, barys) - gap0).max() <= 1e-6 * d_max, (frame, weight)
        for s, (ball, radius) in eyes.items():
            assert np.abs(x[ball] - rest[ball]).max() <= 1e-6 * d_max, (frame, s)  # the eyeballs are still
            centre = geo.eyes[s][0]
            lid = np.concatenate([x[skin_ids], 0.5 * (x[edges[:, 0]] + x[edges[:, 1]])])
            assert np.linalg.norm(lid - centre, axis=1).min() >= radius, (frame, s)  # never inside the ball
        moved = max(moved, float(np.abs(x[ids] - rest[ids]).max()))
    assert moved > 1e-3 * d_max  # the lashes did move with the lids
    jaw_frame = positions[len(nine) * 3 - 1]
    teeth = geo.parts["teeth_lower"]
    assert np.abs(jaw_frame[teeth] - rest[teeth]).max() > 1e-4 * d_max  # the jaw takes the lower teeth along
