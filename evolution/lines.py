"""Active Lines (paper §5, §6.1): edge chains on the mesh and their main points.

A rig declares a line by anchors (``[lines.NAME] anchors = [...]``). The line is the
shortest edge path (edge lengths in space, Dijkstra) from each anchor to the next;
``closed = true`` adds the path from the last anchor back to the first. The paper's
conditions are checked: consecutive vertices share an edge, no vertex repeats (the
closing vertex is stored once, ``closed`` says the line returns to it), and a line has
at least 3 vertices (closed lines at least 4, one per main point).

Main points (§6.1): an open line has 3 — both ends and the vertex nearest to the
arc-length middle; a closed line has 4 — the vertices nearest to arc lengths 0, L/4,
L/2, 3L/4 measured from the first anchor. "Nearest" breaks a tie towards the start of
the line, so a mirror-symmetric open line needs an odd number of vertices (or an
unambiguous middle) for its middle main point to lie on the mirror plane.

**Closed lines across the mirror plane** (``symmetry=`` from the rig; ``line_from_rig``
passes it). Quarter arcs from the first anchor put the main points symmetrically about
the rig's plane only when that anchor lies on the plane: a mouth traced from a corner
gets main points at the corner, the middle of a lip, the other corner and the other lip
— no mirror pairs, so the operators' mirror prior falls back to the line's own plane
(top↔bottom). The paper is silent; we choose: a closed line that is its own mirror image
(every vertex's mirror image is a vertex of the line) measures its quarter arcs from the
point where it crosses the plane nearest to its first anchor (along the line). When the
line crosses the plane at two vertices, those are main points 0 and 2 and main points 1
and 3 are mirror images (the vertex nearest L/4, and its mirror); when it crosses through
an edge (no vertex on the plane there), the quarter arcs are turned by L/8 so that the
main points form two mirror pairs (0↔3, 1↔2). The line's vertices then start at main
point 0 (so ``vertices[0]`` need not be the first anchor). A line that starts on the
plane keeps exactly the main points of the plain rule.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra

from runtime.mesh import Mesh

from .errors import EvolutionError

__all__ = ["ActiveLine", "trace_line", "line_from_rig", "edge_graph", "stored_line"]


@dataclass(frozen=True, eq=False)
class ActiveLine:
    """One Active Line of a mesh.

    name     : the line's name in rig.toml
    vertices : (n,) int64 mesh vertex ids in line order (a closed line's first vertex is not repeated;
               a closed line across the mirror plane starts at its main point 0, see above)
    closed   : whether the line returns from its last vertex to its first
    arc      : (n,) float64 arc length (mesh units) from vertices[0] to each vertex along the line
    length   : total length; for a closed line including the closing edge
    main     : (k,) int64 positions in `vertices` of the main points (k = 3 open, 4 closed)
    anchors  : the anchors it was traced from
    """

    name: str
    vertices: np.ndarray
    closed: bool
    arc: np.ndarray
    length: float
    main: np.ndarray
    anchors: tuple[int, ...]

    @property
    def n(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_main(self) -> int:
        return int(self.main.shape[0])

    @property
    def main_vertices(self) -> np.ndarray:
        """(k,) int64 mesh vertex ids of the main points."""
        return self.vertices[self.main]

    @property
    def key(self) -> str:
        """A short hash of the traced vertices and closure: the line part of every cache key."""
        h = hashlib.sha256(np.asarray(self.vertices, np.int64).tobytes())
        h.update(b"closed" if self.closed else b"open")
        return h.hexdigest()[:16]

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "vertices": self.vertices.tolist(),
            "closed": self.closed,
            "main": self.main_vertices.tolist(),
            "anchors": list(self.anchors),
        }


def edge_graph(mesh: Mesh) -> scipy.sparse.csr_matrix:
    """(V, V) symmetric CSR matrix of edge lengths (float64, mesh units), cached on the mesh."""
    g = mesh._cache.get("evolution.edge_graph")
    if g is None:
        e = mesh.edges.astype(np.int64)
        v = mesh.vertices.astype(np.float64)
        w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
        # a zero-length edge would vanish from a sparse matrix: keep it as a tiny positive length
        w = np.maximum(w, 1e-12 * max(mesh.d_max, 1e-30))
        n = mesh.n_vertices
        g = scipy.sparse.coo_matrix(
            (np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
            shape=(n, n),
        ).tocsr()
        mesh._cache["evolution.edge_graph"] = g
    return g


def _shortest_path(graph, src: int, dst: int) -> list[int] | None:
    _, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    if dst != src and pred[dst] < 0:
        return None
    path = [dst]
    while path[-1] != src:
        path.append(int(pred[path[-1]]))
    return path[::-1]


def _mirror_main(mesh: Mesh, verts: np.ndarray, symmetry: dict, plain: np.ndarray) -> tuple[int, np.ndarray] | None:
    """(shift, main) for a closed line that is its own mirror image in the rig's plane, else None
    (also None when the plain rule's main points `plain` (4,) are already in mirror pairs: kept).

    shift: the position (in `verts`) of main point 0, where the line is to start; main: (4,)
    positions of the main points in the rolled line (increasing, main[0] = 0), in mirror pairs
    (crossing vertices 0 and 2 self-paired, 1↔3; or, through edges, 0↔3 and 1↔2).
    """
    axis = "xyz".index(symmetry["axis"])
    centre = float(symmetry.get("center", 0.0))
    p = mesh.vertices[verts].astype(np.float64)
    n = len(verts)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)  # seg[i]: from vertex i to i+1 (closing edge last)
    m = p.copy()
    m[:, axis] = 2.0 * centre - m[:, axis]
    from scipy.spatial import cKDTree

    dist, sigma = cKDTree(p).query(m)  # the line vertex nearest to each vertex's mirror image
    tol = min(1e-3 * float(mesh.d_max), 0.25 * float(seg.min()))
    if dist.max() > tol:
        return None  # not its own mirror image
    c = int(sigma[0])
    if not np.array_equal(sigma, (c - np.arange(n)) % n):
        return None  # the mirror does not reverse the loop (cannot happen for a simple loop across the plane)
    if set(sigma[plain].tolist()) == set(plain.tolist()):
        return None  # the quarter arcs from the first anchor already pair up (it lies on the plane, or L/8 off)
    arc = np.concatenate([[0.0], np.cumsum(seg[:-1])])
    length = float(seg.sum())
    # the mirror maps arc u to 2A − u: its fixed points (the crossings) are A and A + L/2, with 2A = arc[c]
    crossings = np.array([0.5 * arc[c], 0.5 * arc[c] + 0.5 * length]) % length
    gap = np.minimum(crossings, length - crossings)  # along the line from the first anchor
    a = float(crossings[int(np.argmin(gap))])
    fixed = [i for i in range(n) if (2 * i - c) % n == 0]
    near = lambda t: int(np.argmin(np.abs((arc - t + 0.5 * length) % length - 0.5 * length)))  # noqa: E731
    if len(fixed) == 2:  # crosses at two vertices: they are main points 0 and 2
        m0 = min(fixed, key=lambda i: abs((arc[i] - a + 0.5 * length) % length - 0.5 * length))
        m2 = fixed[1] if m0 == fixed[0] else fixed[0]
        m1 = near(a + 0.25 * length)
        main = [m0, m1, m2, int(sigma[m1])]
    else:  # crosses through an edge: quarter arcs turned by L/8, two mirror pairs
        m0, m1 = near(a + 0.125 * length), near(a + 0.375 * length)
        main = [m0, m1, int(sigma[m1]), int(sigma[m0])]
    rolled = np.array([(j - main[0]) % n for j in main], dtype=np.int64)
    if not np.all(np.diff(rolled) > 0):
        return None  # too few vertices for four distinct main points in order
    return main[0], rolled


def _check_edges(mesh: Mesh, verts: np.ndarray, closed: bool, where: str) -> None:
    graph = edge_graph(mesh)
    for i in range(len(verts) - 1 + int(closed)):
        a, b = int(verts[i]), int(verts[(i + 1) % len(verts)])
        if graph[a, b] == 0:  # cannot happen for traced paths; guards hand-made and stored lines
            raise EvolutionError(f"{where}: vertices {a} and {b} are consecutive but share no edge")


def _place(mesh: Mesh, verts: np.ndarray, closed: bool) -> tuple[np.ndarray, float, np.ndarray]:
    """(arc (n,), length, main (k,)) of a vertex chain: arc lengths along it and the plain rule's main points."""
    v = mesh.vertices.astype(np.float64)
    seg = np.linalg.norm(np.diff(v[verts], axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(arc[-1] + (np.sqrt(np.sum((v[verts[0]] - v[verts[-1]]) ** 2)) if closed else 0.0))  # not BLAS
    targets = length * (np.array([0.0, 0.25, 0.5, 0.75]) if closed else np.array([0.0, 0.5, 1.0]))
    return arc, length, np.array([int(np.argmin(np.abs(arc - t))) for t in targets], dtype=np.int64)


def stored_line(mesh: Mesh, definition: dict) -> ActiveLine:
    """The Active Line of a stored definition (``ActiveLine.to_json()``: a session's line version),
    without tracing again: the same vertices, closure and main points, so the same motions, whatever
    the rig's rig.toml says now. EvolutionError when it does not fit `mesh`."""
    try:
        name = str(definition["name"])
        verts = np.asarray(definition["vertices"], np.int64).reshape(-1)
        closed = bool(definition["closed"])
        main_ids = [int(x) for x in definition["main"]]
        anchors = tuple(int(a) for a in definition.get("anchors", ()))
    except (KeyError, TypeError, ValueError):
        raise EvolutionError(f"a stored line definition is malformed: {str(definition)[:80]!r}") from None
    where = f"stored line '{name}' on {mesh.name}"
    if verts.size < (4 if closed else 3) or verts.min() < 0 or verts.max() >= mesh.n_vertices:
        raise EvolutionError(f"{where}: its {verts.size} vertices do not fit this mesh ({mesh.n_vertices} vertices)")
    if len(set(verts.tolist())) != verts.size:
        raise EvolutionError(f"{where}: a vertex repeats")
    _check_edges(mesh, verts, closed, where)
    position = {int(v): i for i, v in enumerate(verts.tolist())}
    if len(main_ids) != (4 if closed else 3) or any(m not in position for m in main_ids):
        raise EvolutionError(f"{where}: its main points {main_ids} are not {4 if closed else 3} of its vertices")
    arc, length, _ = _place(mesh, verts, closed)
    main = np.array([position[m] for m in main_ids], np.int64)
    return ActiveLine(name, verts, closed, arc, length, main, anchors)


def trace_line(mesh: Mesh, name: str, anchors: list[int] | tuple[int, ...], closed: bool = False,
               symmetry: dict | None = None) -> ActiveLine:
    """The Active Line through `anchors` in order; EvolutionError naming the line and the failing anchor.

    symmetry: the rig's ``{"axis": "x", "center": 0.0}``; a closed line that is its own mirror image
    then gets its main points in mirror pairs (the module's docstring)."""
    anchors = [int(a) for a in anchors]
    where = f"line '{name}' on {mesh.name}"
    if len(anchors) >= 2 and anchors[-1] == anchors[0]:
        anchors, closed = anchors[:-1], True  # the paper's definition: v_1 = v_n means closed
    if len(anchors) < 2:
        raise EvolutionError(f"{where}: needs at least 2 anchors, got {anchors}")
    for i, a in enumerate(anchors):
        if not 0 <= a < mesh.n_vertices:
            raise EvolutionError(f"{where}: anchor {i} (vertex {a}) is not a vertex of the mesh ({mesh.n_vertices} vertices)")
    graph = edge_graph(mesh)
    legs = list(zip(anchors[:-1], anchors[1:])) + ([(anchors[-1], anchors[0])] if closed else [])
    chain: list[int] = [anchors[0]]
    chain_leg: list[int] = [0]  # the anchor index each chain position leads to
    for leg, (a, b) in enumerate(legs):
        j = (leg + 1) % len(anchors)
        if a == b:
            raise EvolutionError(f"{where}: anchor {j} (vertex {b}) repeats the anchor before it")
        path = _shortest_path(graph, a, b)
        if path is None:
            raise EvolutionError(
                f"{where}: anchor {j} (vertex {b}) cannot be reached from vertex {a} along edges "
                "(they lie on different connected components of the mesh)"
            )
        chain.extend(path[1:])
        chain_leg.extend([j] * (len(path) - 1))
    verts = np.asarray(chain[:-1] if closed else chain, dtype=np.int64)
    # the paper's conditions [i]-[ii]; repeated vertices would make the line cross itself
    seen: dict[int, int] = {}
    for pos, v in enumerate(verts.tolist()):
        if v in seen:
            leg = chain_leg[pos]
            raise EvolutionError(
                f"{where}: vertex {v} is visited twice (positions {seen[v]} and {pos}); the path to anchor "
                f"{leg} (vertex {anchors[leg]}) runs back over the line — move that anchor"
            )
        seen[v] = pos
    minimum = 4 if closed else 3
    if len(verts) < minimum:
        raise EvolutionError(
            f"{where}: traces only {len(verts)} vertices from anchors {anchors}; a{' closed' if closed else 'n open'} "
            f"Active Line needs at least {minimum} (one more anchor or anchors further apart)"
        )
    _check_edges(mesh, verts, closed, where)
    arc, length, main = _place(mesh, verts, closed)
    mirror = _mirror_main(mesh, verts, symmetry, main) if closed and symmetry else None
    if mirror is not None:  # a closed line across the mirror plane: main points in mirror pairs
        verts = np.roll(verts, -mirror[0])
        arc, length, _ = _place(mesh, verts, closed)
        main = mirror[1]
    if not closed:
        main[0], main[-1] = 0, len(verts) - 1
    if len(set(main.tolist())) != len(main):
        raise EvolutionError(f"{where}: too few vertices ({len(verts)}) to place {len(main)} distinct main points")
    return ActiveLine(name, verts, bool(closed), arc, length, main, tuple(anchors))


def line_from_rig(rig, name: str) -> ActiveLine:
    """The rig's line `name` traced on its mesh (cached on the mesh object)."""
    if name not in rig.lines:
        known = ", ".join(sorted(rig.lines)) or "none"
        raise EvolutionError(f"{rig.directory / 'rig.toml'}: no line named {name!r} (lines: {known})")
    spec = rig.lines[name]
    mesh = rig.mesh
    cache = mesh._cache.setdefault("evolution.lines", {})
    symmetry = getattr(rig, "symmetry", None) or None
    key = (name, tuple(spec.anchors), bool(spec.closed), tuple(sorted((symmetry or {}).items())))
    if key not in cache:
        try:
            cache[key] = trace_line(mesh, name, spec.anchors, spec.closed, symmetry)
        except EvolutionError as exc:
            raise EvolutionError(f"{rig.directory / 'rig.toml'} [lines.{name}]: {exc}") from None
    return cache[key]
