"""A small head of several pieces for the studio's tests: skin, lash strips over both lids, eyeballs behind
them, a row of teeth — each its own connected component, the whole exactly mirror-symmetric in x (every
right piece is its left piece reflected, vertex for vertex), as a production head is built.

A stand-in until the bound-pieces work (issue 20, point 1) lands its own generator: the studio's tests need
pieces to hide, frame and mirror; they do not bind them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evolution.lines import trace_line
from evolution.synthetic import geodesic_sphere, head, nearest_vertex, write_obj
from runtime.mesh import Mesh

__all__ = ["piece_head", "write_piece_rig", "LID_L", "LID_L_LOW", "LIP_LOWER", "CHIN", "PIECES"]

LID_L = [(0.2, 0.33, 0.78), (0.3, 0.37, 0.73), (0.42, 0.32, 0.65)]  # the upper lid of the character's left eye
LID_L_LOW = [(0.2, 0.3, 0.8), (0.3, 0.33, 0.75), (0.42, 0.29, 0.67)]  # the same lid traced a little lower
LIP_LOWER = [(-0.4, -0.4, 0.68), (0.0, -0.45, 0.8), (0.4, -0.4, 0.68)]
CHIN = [(-0.3, -0.62, 0.62), (0.0, -0.68, 0.66), (0.3, -0.62, 0.62)]
PIECES = ("skin", "lashes_l", "lashes_r", "eye_l", "eye_r", "teeth")


def _mirror(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = v.copy()
    m[:, 0] = -m[:, 0]
    return m, f[:, ::-1].copy()  # reflected: the winding turns over


def _strip(skin: Mesh, anchors) -> tuple[np.ndarray, np.ndarray]:
    """A lash strip along the lid line: two rows of vertices just off the skin, rising towards the brow."""
    line = trace_line(skin, "lid", [nearest_vertex(skin, p) for p in anchors])
    p = skin.vertices[line.vertices].astype(np.float64)
    n = skin.normals[line.vertices].astype(np.float64)
    low = p + 0.012 * n
    high = low + np.array([0.0, 0.035, 0.012])
    v = np.concatenate([low, high])
    k = len(p)
    faces = [(i, i + 1, k + i) for i in range(k - 1)] + [(i + 1, k + i + 1, k + i) for i in range(k - 1)]
    return v, np.asarray(faces, np.int64)


def piece_head() -> tuple[Mesh, dict[str, np.ndarray]]:
    """(mesh, piece name → its vertex ids): skin first, then the left and right lashes, eyes, teeth."""
    skin = head(16)
    parts = [("skin", skin.vertices.astype(np.float64), skin.faces.astype(np.int64))]
    lash = _strip(skin, LID_L)
    parts += [("lashes_l", *lash), ("lashes_r", *_mirror(*lash))]
    ball = geodesic_sphere(3)
    eye = (ball.vertices.astype(np.float64) * 0.1 + np.array([0.3, 0.3, 0.66]), ball.faces.astype(np.int64))
    parts += [("eye_l", *eye), ("eye_r", *_mirror(*eye))]
    box = np.array([[x, y, z] for x in (-0.18, 0.18) for y in (-0.42, -0.36) for z in (0.6, 0.7)], np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    teeth_f = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)
    parts.append(("teeth", box, teeth_f))
    verts, faces, ids, start = [], [], {}, 0
    for name, v, f in parts:
        verts.append(v)
        faces.append(f + start)
        ids[name] = np.arange(start, start + len(v))
        start += len(v)
    mesh = Mesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32), name="piece_head")
    return mesh, ids


def write_piece_rig(directory: Path, lines: dict | None = None, name: str = "piecehead") -> Path:
    """A rig directory (rig.toml + head.obj, mirror plane x = 0) of `piece_head`; `lines` as in write_rig."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    mesh, _ = piece_head()
    write_obj(directory / "head.obj", mesh.vertices, mesh.faces)
    toml = [f'name = "{name}"', 'mesh = "head.obj"', 'symmetry = { axis = "x", center = 0.0 }', "",
            "[material]", "elasticity = 0.12"]
    for lname, (anchors, closed) in (lines or {}).items():
        toml += ["", f"[lines.{lname}]", f"anchors = {list(map(int, anchors))}",
                 f"closed = {'true' if closed else 'false'}"]
    (directory / "rig.toml").write_text("\n".join(toml) + "\n", encoding="utf-8")
    return directory
