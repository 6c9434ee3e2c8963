"""Mirror: a motion's twin on the other side, through the rig's symmetry plane.

A kept left blink becomes its right twin: the genome's paths are reflected in the rig's plane
(``symmetry = { axis, center }``; `MainPath.mirrored`) and put on the twin lines — for each line
of the motion, the line through the mirror images of its anchors (a line that is its own mirror
image, a mouth, is its own twin: each main point goes to its mirror partner). A twin line the rig
already has (same anchors, or the same traced vertices) is used as it is; one it lacks is traced
and can be added to rig.toml (`twin_lines` says which).

Mirror images are vertices through `twin_map`: the vertex nearest to each vertex's mirror image.
On a mirror-symmetric mesh that is exact (every image is a vertex, the residual is 0); elsewhere
it is the nearest point, and the residual — how far the images are from the vertices that stand
for them, over the motion's region — says how far the twin can be from an exact mirror image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import EvolutionError
from ..genome import MainPath
from ..lines import ActiveLine, line_from_rig, trace_line
from ..space import Genes, MotionGenome

__all__ = ["plane", "twin_map", "twin_name", "TwinLine", "twin_lines", "mirror_genome", "residual"]

_SIDES = (("_l", "_r"), ("_L", "_R"), ("-l", "-r"), ("_left", "_right"), ("Left", "Right"), ("left", "right"))


def plane(symmetry: dict | None) -> tuple[np.ndarray, np.ndarray, int]:
    """(unit normal (3,), a point on the plane (3,), axis index) of the rig's mirror plane."""
    if not symmetry:
        raise EvolutionError("mirror: the rig has no symmetry plane (rig.toml: symmetry = { axis = \"x\", "
                             "center = 0.0 })")
    axis = "xyz".index(symmetry["axis"])
    normal = np.eye(3)[axis]
    return normal, normal * float(symmetry.get("center", 0.0)), axis


def twin_map(mesh, symmetry: dict) -> tuple[np.ndarray, np.ndarray]:
    """(twin (V,) int64, gap (V,) float64): the vertex nearest to each vertex's mirror image, and how
    far from it the image lies (mesh units; all 0 on a mirror-symmetric mesh). Cached on the mesh."""
    key = ("evolution.studio.twin", symmetry["axis"], float(symmetry.get("center", 0.0)))
    got = mesh._cache.get(key)
    if got is None:
        from scipy.spatial import cKDTree

        normal, origin, axis = plane(symmetry)
        v = mesh.vertices.astype(np.float64)
        m = v.copy()
        m[:, axis] = 2.0 * origin[axis] - m[:, axis]
        gap, twin = cKDTree(v).query(m, workers=1)
        got = mesh._cache[key] = (twin.astype(np.int64), gap.astype(np.float64))
    return got


def twin_name(name: str, taken=()) -> str:
    """The twin side's name: ``lid_l`` → ``lid_r`` (and _L/_R, -l/-r, left/right); else ``NAME_mirror``."""
    for a, b in _SIDES:
        for x, y in ((a, b), (b, a)):
            if name.endswith(x):
                return name[: -len(x)] + y
    out, n = f"{name}_mirror", 2
    while out in taken:
        out, n = f"{name}_mirror{n}", n + 1
    return out


@dataclass(frozen=True)
class TwinLine:
    """The twin of one line of a motion.

    name    : the twin's name (the line's own for a line that is its own mirror image)
    line    : the twin traced on the mesh (for a rig line: as rig.toml defines it now)
    new     : True when the rig has no such line yet (its anchors and closure are to be saved)
    same    : True for a line that is its own mirror image
    """

    name: str
    line: ActiveLine
    new: bool
    same: bool


def twin_lines(rig, lines, symmetry: dict) -> list[TwinLine]:
    """The twin of each line (`ActiveLine`s of a motion), see the module docstring."""
    mesh = rig.mesh
    twin, _ = twin_map(mesh, symmetry)
    out = []
    for ln in lines:
        mapped = twin[ln.vertices]
        if set(mapped.tolist()) == set(ln.vertices.tolist()):
            out.append(TwinLine(ln.name, ln, False, True))
            continue
        anchors = [int(twin[a]) for a in (ln.anchors or ln.vertices[ln.main].tolist())]
        found = None
        for name, spec in rig.lines.items():
            if name == ln.name:
                continue
            if list(spec.anchors) == anchors and bool(spec.closed) == ln.closed:
                found = name
                break
            try:
                other = line_from_rig(rig, name)
            except EvolutionError:
                continue
            if other.closed == ln.closed and set(other.vertices.tolist()) == set(mapped.tolist()):
                found = name
                break
        if found is not None:
            out.append(TwinLine(found, line_from_rig(rig, found), False, False))
            continue
        name = twin_name(ln.name, taken=set(rig.lines))
        if name in rig.lines:  # lid_r exists but is not lid_l's mirror image: do not replace it
            name = twin_name(ln.name + "_", taken=set(rig.lines))
        out.append(TwinLine(name, trace_line(mesh, name, anchors, ln.closed, symmetry), True, False))
    return out


def mirror_genome(genome: MotionGenome, source_slots: np.ndarray, target_slots: np.ndarray, mesh, symmetry: dict,
                  target_lines, up: int = 1) -> tuple[MotionGenome, float]:
    """`genome` (one path per slot at vertices `source_slots`) reflected onto the slots `target_slots`
    of a space of `target_lines`: each reflected path goes to the slot nearest to its main point's
    mirror image. Returns (genome, the largest distance between an image and its slot, mesh units)."""
    normal, origin, axis = plane(symmetry)
    v = mesh.vertices.astype(np.float64)
    src = v[np.asarray(source_slots)]
    images = src - 2.0 * ((src - origin) @ normal)[:, None] * normal
    dst = v[np.asarray(target_slots)]
    d = np.linalg.norm(images[:, None, :] - dst[None, :, :], axis=2)
    slot = d.argmin(axis=1)
    if len(set(slot.tolist())) != len(slot) or len(slot) != len(dst):
        raise EvolutionError("mirror: the twin lines' main points do not pair with the motion's "
                             f"({len(src)} main points onto {len(dst)}); check the twin lines' anchors")
    paths: list[MainPath | None] = [None] * len(dst)
    for j, p in enumerate(genome.paths):
        paths[slot[j]] = p.mirrored(normal, origin)
    genes = genome.genes
    if genes is not None and up == axis:  # "above" is the mirror's side: the two radii swap
        genes = Genes(genes.elasticity_below, genes.elasticity, genes.mu, genes.inner)
    moved = MotionGenome(tuple(target_lines), tuple(paths), genome.samples, genes)
    return moved, float(d[np.arange(len(slot)), slot].max())


def residual(mesh, symmetry: dict, motion) -> dict:
    """How far from an exact mirror image a twin of `motion` may be: the gaps of `twin_map` over the
    vertices the motion moves (more than 1 % of its largest move), in mesh units and of d_max."""
    _, gap = twin_map(mesh, symmetry)
    amount = np.linalg.norm(motion.offsets[-1].astype(np.float64), axis=1)
    moving = motion.indices[amount > 0.01 * max(float(amount.max(initial=0.0)), 1e-30)]
    g = gap[moving] if moving.size else np.zeros(1)
    return {"max": float(g.max()), "mean": float(g.mean()), "max_rel": float(g.max() / mesh.d_max),
            "vertices": int(moving.size)}
