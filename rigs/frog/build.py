"""Build the bundled Frog rig: ``build(out_dir)`` writes a complete rig directory.

    frog.glb      the body (one watertight triangle mesh with vertex colours)
    motions.glb   provisional linear Basic Motions over it (S = 1)
    rig.toml      name, files, symmetry, material defaults, Active Lines
    mapping.toml  the default performance mapping (copied from this folder)
    demo.csv      the bundled performance timeline (copied from this folder)

Deterministic: the same source writes the same bytes. Run by ``runtime.rig`` once
into the user's cache (keyed by a hash of this folder's sources); by hand:

    python -m rigs.frog.build OUT_DIR
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from . import body as B
from .motions import build_motions

__all__ = ["build", "build_body", "line_anchors", "LINE_NAMES"]

HERE = Path(__file__).resolve().parent
LINE_NAMES = [
    "upper_lip", "lower_lip", "mouth",
    "brow_l", "brow_r", "upper_lid_l", "upper_lid_r",
    "cheek_l", "cheek_r", "eye_l", "eye_r",
]


def build_body() -> B.FrogBody:
    return B.make_body()


# ----------------------------------------------------------------------------- Active Lines


def _cast(sdf, starts: np.ndarray, ends: np.ndarray, step: float = 0.003) -> np.ndarray:
    """Where segments from `starts` (outside the solid) toward `ends` first enter it."""
    starts, ends = (np.array(a, np.float64) for a in np.broadcast_arrays(starts, ends))
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    d = d / length[:, None]
    t = np.zeros(len(d))
    found = np.zeros(len(d), bool)
    for _ in range(int(np.ceil(length.max() / step)) + 1):
        nxt = np.minimum(t + step, length)
        hit = sdf(starts + nxt[:, None] * d) < 0
        t = np.where(found | hit, t, nxt)
        found |= hit
        if found.all():
            break
    if not found.all():
        raise RuntimeError("frog lines: a landmark ray missed the body")
    lo, hi = t, t + step
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        ins = sdf(starts + mid[:, None] * d) < 0
        hi = np.where(ins, mid, hi)
        lo = np.where(ins, lo, mid)
    return starts + (0.5 * (lo + hi))[:, None] * d


def _left_line_points(body: B.FrogBody) -> dict[str, np.ndarray]:
    """Landmark polylines on the frog's left (x >= 0) or across the middle."""
    model = body.model
    sdf = model.sdf
    e = B.EYE
    c = np.asarray(e.center)
    pts: dict[str, np.ndarray] = {}

    # lips: the crest of each lip roll, corner to corner
    t_all = model.mouth_t
    idx = np.searchsorted(t_all, np.linspace(-0.96, 0.96, 17))
    mp, mo, mt = model.mouth_pts[idx], model.mouth_out[idx], np.abs(t_all[idx])
    taper = 1.0 - 0.55 * mt ** 3
    up = mp + np.stack([np.zeros_like(mt), B.LIP_OFFSET[0] * taper, np.zeros_like(mt)], 1) + mo * 0.02
    lo = mp + np.stack([np.zeros_like(mt), -B.LIP_OFFSET[1] * taper, np.zeros_like(mt)], 1) + mo * 0.02
    pts["upper_lip"] = _cast(sdf, up + mo * 0.1, up - mo * 0.1)
    pts["lower_lip"] = _cast(sdf, lo + mo * 0.1, lo - mo * 0.1)
    # the mouth corners, just beyond the end of the groove (the closed mouth line goes round them)
    ends = model.mouth_pts[[0, -1]] + model.mouth_tan[[0, -1]] * np.array([[-1.0], [1.0]]) * 0.018
    pts["mouth_corners"] = _cast(sdf, ends + model.mouth_out[[0, -1]] * 0.1, ends - model.mouth_out[[0, -1]] * 0.1)

    # brow ridge crest: from the eye centre out through the ridge
    bp = model.brow_pts[np.linspace(0, len(model.brow_pts) - 1, 9).round().astype(int)]
    pts["brow_l"] = _cast(sdf, c + (bp - c) * 2.0, c)

    # upper lid margin, front half: just above the margin on the lid sphere
    pole = e.pole
    front = B._unit(np.cross(np.cross(pole, e.gaze_dir), pole))
    side = np.cross(pole, front)
    th = np.radians(e.lid_edge_deg - 4.0)
    az = np.radians(np.linspace(-75.0, 75.0, 11))
    dirs = np.cos(th) * pole + np.sin(th) * (np.cos(az)[:, None] * front + np.sin(az)[:, None] * side)
    lid = _cast(sdf, c + 0.4 * dirs, c)
    if lid[0, 0] > lid[-1, 0]:
        lid = lid[::-1]
    pts["upper_lid_l"] = lid

    # cheek: over the cheek from below the eye's outer corner to above the mouth corner
    corner = model.mouth_pts[-1]
    a = c + np.array([0.1, -0.16, 0.12])
    b = corner + np.array([-0.02, 0.07, 0.0])
    s = np.linspace(0.0, 1.0, 7)[:, None]
    targets = a * (1 - s) + b * s
    inner = np.array([0.15, 0.0, 0.0])
    pts["cheek_l"] = _cast(sdf, inner + (targets - inner) * 2.0, inner)

    # closed ring round the eye opening: an ellipse in (azimuth about the lid pole, angle from
    # the pole) just outside the upper lid margin, the lower lid and the eye's corners
    sw = np.radians(np.arange(0.0, 360.0, 360.0 / 28))
    az = np.radians(80.0) * np.cos(sw)
    th = np.radians(0.5 * (e.lid_edge_deg + e.low_edge_deg) + (0.5 * (e.low_edge_deg - e.lid_edge_deg) + 4.0) * np.sin(sw))
    rd = np.cos(th)[:, None] * pole + np.sin(th)[:, None] * (np.cos(az)[:, None] * front + np.sin(az)[:, None] * side)
    # on the model's spheres (the lower lid blends into the face, so rays would miss it)
    rad = np.where(np.sin(sw) < 0, e.lid_radius, e.low_radius)
    pts["eye_l"] = c + rd * rad[:, None]
    return pts


def line_anchors(body: B.FrogBody) -> dict[str, tuple[list[int], bool]]:
    """Active Lines as (anchor vertex ids, closed): nearest vertices to the landmarks, in order."""
    tree = cKDTree(body.vertices.astype(np.float64))
    left = _left_line_points(body)
    flip = np.array([-1.0, 1.0, 1.0])

    def ids(p: np.ndarray) -> list[int]:
        _, i = tree.query(p, workers=1)
        out: list[int] = []
        for k in i.tolist():
            if k not in out:
                out.append(int(k))
        return out

    lines: dict[str, tuple[list[int], bool]] = {}
    lines["upper_lip"] = (ids(left["upper_lip"]), False)
    lines["lower_lip"] = (ids(left["lower_lip"]), False)
    c0, c1 = left["mouth_corners"]
    ring = np.concatenate([[c0], left["upper_lip"], [c1], left["lower_lip"][::-1]])
    lines["mouth"] = (ids(ring), True)
    for name in ("brow", "upper_lid", "cheek", "eye"):
        p = left[f"{name}_l"]
        closed = name == "eye"
        lines[f"{name}_l"] = (ids(p), closed)
        lines[f"{name}_r"] = (ids(p * flip), closed)
    return {k: lines[k] for k in LINE_NAMES}


# ----------------------------------------------------------------------------- files


def _rig_toml(lines: dict[str, tuple[list[int], bool]], n_vertices: int, n_faces: int) -> str:
    out = [
        "# The Frog: generated by rigs/frog/build.py (do not edit; change the generator)",
        f"# {n_vertices} vertices, {n_faces} triangles; +Y up, looking toward +Z, the frog's left is +x",
        'name = "frog"',
        'mesh = "frog.glb"',
        'library = "motions.glb"',
        'mapping = "mapping.toml"',
        'symmetry = { axis = "x", center = 0.0 }',
        "",
        "[material]",
        "elasticity = 0.3",
        "mu = 2.0",
        "inner = 0.5",
        "samples = 4",
    ]
    for name, (anchors, closed) in lines.items():
        out += ["", f"[lines.{name}]", f"anchors = [{', '.join(str(a) for a in anchors)}]",
                f"closed = {'true' if closed else 'false'}"]
    return "\n".join(out) + "\n"


def build(out_dir: Path) -> None:
    """Write the complete Frog rig directory into `out_dir` (created if missing)."""
    from runtime.library import write_library
    from runtime.mesh import Mesh
    from runtime.motion import Library

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    body = build_body()
    mesh = Mesh(body.vertices, body.faces, colors=body.colors, name="frog")
    meta = {"character": "frog", "generator": "rigs/frog/build.py", "provisional": True}
    write_library(out / "frog.glb", Library(mesh.n_vertices, [], meta=meta), mesh)
    motions = build_motions(body)
    write_library(out / "motions.glb", Library(mesh.n_vertices, motions, meta=meta), mesh)
    lines = line_anchors(body)
    (out / "rig.toml").write_text(_rig_toml(lines, mesh.n_vertices, mesh.n_faces), encoding="utf-8")
    for name in ("mapping.toml", "demo.csv"):
        shutil.copyfile(HERE / name, out / name)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m rigs.frog.build OUT_DIR", file=sys.stderr)
        return 2
    build(Path(args[0]))
    print(args[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
