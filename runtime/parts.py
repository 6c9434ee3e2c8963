"""Named parts of a rig's mesh and the ``[[attach]]`` entries that bind them to the skin.

Real heads come in pieces: skin, eyeballs, teeth, lashes, tear lines. A rig names the pieces
that ride on the skin::

    [[attach]]
    parts = ["lashes_upper_l", "lashes_lower_l"]   # what the piece is (see below)
    mode = "surface"        # each vertex follows the skin under it (lashes, tear lines, brow cards)

    [[attach]]
    parts = ["teeth_lower"]
    mode = "rigid"          # the best rigid motion of its skin region (teeth, tongue, eyeballs)
    to = "jaw"              # its region: lines, parts or vertex ranges (default: skin near it)

**Parts** are names of the mesh file or vertex ranges:

- OBJ: every ``o``, ``g`` (each of its names) and ``usemtl`` name; a part is the vertices of the
  faces written under that name (a name used by several of those statements is their union);
- glTF: the material name of a primitive of the rig's mesh, the primitive's ``extras.name``, and
  the mesh's (or its node's) own name (every vertex);
- any file: ``"1200-1450"`` (vertex ids, both ends included) or ``"1200"``.

Keys of an entry: ``parts`` (required), ``mode`` (``surface`` | ``rigid``, required), ``to``
(a name or a list: for rigid, lines, parts or ranges whose vertices are the region; for
surface, parts or ranges whose faces it may bind to; default: every skin face / the skin
within ``radius``), ``radius`` (rigid without ``to``: skin vertices within radius · d_max of
the piece, default 0.03), ``collide`` (rigid: keep the skin outside the piece, for round pieces
like eyeballs; default: on for a piece that is a sphere). The skin is every vertex no entry
names. How the binding moves the pieces: `evolution.attach`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RigError

__all__ = ["AttachSpec", "attach_specs", "mesh_parts", "obj_parts", "gltf_parts", "resolve_names",
           "parse_range", "components", "MODES", "DEFAULT_RADIUS"]

MODES = ("surface", "rigid")
DEFAULT_RADIUS = 0.03  # rigid pieces without `to`: their region is the skin within this · d_max
_RANGE = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")
_KEYS = {"parts", "mode", "to", "radius", "collide"}


@dataclass(frozen=True)
class AttachSpec:
    """One ``[[attach]]`` entry of rig.toml, checked for its types (not yet against the mesh).

    index   : its position among the entries (0-based)
    parts   : the names or ranges of the piece
    mode    : "surface" or "rigid"
    to      : names or ranges of what it binds to (empty: the default, see the module)
    radius  : rigid without `to`: the region's reach in units of d_max
    collide : rigid: push the skin out of the piece; None = when the piece is a sphere
    """

    index: int
    parts: tuple[str, ...]
    mode: str
    to: tuple[str, ...] = ()
    radius: float = DEFAULT_RADIUS
    collide: bool | None = None

    @property
    def name(self) -> str:
        """The entry's parts as one name, for messages and records."""
        return "+".join(self.parts)

    def to_json(self) -> dict:
        out: dict = {"parts": list(self.parts), "mode": self.mode}
        if self.to:
            out["to"] = list(self.to)
        elif self.mode == "rigid":
            out["radius"] = self.radius
        if self.collide is not None:
            out["collide"] = self.collide
        return out


def _names(value, key: str, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(x, str) and x.strip() for x in value):
        raise RigError(f"{where}: {key} must be a name or a non-empty list of names (mesh parts, lines or vertex "
                       f"ranges like \"1200-1450\"), got {value!r}")
    return tuple(x.strip() for x in value)


def attach_specs(raw: dict, where: str) -> list[AttachSpec]:
    """The ``[[attach]]`` entries of a parsed rig.toml (`where` names it in errors)."""
    entries = raw.get("attach")
    if entries is None:
        return []
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise RigError(f"{where}: attach must be an array of tables ([[attach]] entries), got {entries!r}"[:300])
    out = []
    for i, e in enumerate(entries):
        at = f"{where} [[attach]] #{i + 1}"
        unknown = sorted(set(e) - _KEYS)
        if unknown:
            raise RigError(f"{at}: unknown key {unknown[0]!r} (expected {sorted(_KEYS)})")
        if "parts" not in e:
            raise RigError(f"{at}: 'parts' is required (the piece's mesh parts or vertex ranges)")
        parts = _names(e["parts"], "parts", at)
        mode = e.get("mode")
        if mode not in MODES:
            raise RigError(f"{at}: mode must be \"surface\" (follow the skin under it) or \"rigid\" (the best rigid "
                           f"motion of its region), got {mode!r}")
        to = _names(e["to"], "to", at) if "to" in e else ()
        radius = e.get("radius", DEFAULT_RADIUS)
        if "radius" in e and (mode != "rigid" or to):
            raise RigError(f"{at}: radius is the region of a rigid piece without 'to'; remove it")
        if not isinstance(radius, (int, float)) or isinstance(radius, bool) or not 0.0 < radius <= 1.0:
            raise RigError(f"{at}: radius must be a number in (0, 1] (units of d_max), got {radius!r}")
        collide = e.get("collide")
        if collide is not None and (not isinstance(collide, bool) or mode != "rigid"):
            raise RigError(f"{at}: collide must be true or false, on a rigid piece, got {collide!r} ({mode})")
        out.append(AttachSpec(i, parts, mode, to, float(radius), collide))
    return out


def parse_range(name: str) -> tuple[int, int] | None:
    """(first, last) vertex ids of a range name ("1200-1450", both included; "7"), or None."""
    m = _RANGE.match(name)
    if not m:
        return None
    lo = int(m.group(1))
    hi = int(m.group(2)) if m.group(2) is not None else lo
    return lo, hi


def resolve_names(names, parts: dict[str, np.ndarray], n_vertices: int, where: str,
                  extra: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """(k,) int64 sorted vertex ids of part names and ranges; RigError naming an unknown one.

    extra : more names to look up first (the rig's lines, for ``to``)"""
    out = []
    for name in names:
        rng = parse_range(name)
        if rng is not None:
            lo, hi = rng
            if not lo <= hi < n_vertices:
                raise RigError(f"{where}: vertex range {name!r} is not inside the mesh's vertices 0..{n_vertices - 1}")
            out.append(np.arange(lo, hi + 1, dtype=np.int64))
        elif extra and name in extra:
            out.append(np.asarray(extra[name], np.int64))
        elif name in parts:
            out.append(np.asarray(parts[name], np.int64))
        else:
            known = sorted(set(parts) | set(extra or {}))
            listed = ", ".join(known[:20]) + (" …" if len(known) > 20 else "")
            raise RigError(f"{where}: no part named {name!r} in the mesh (parts: {listed or 'none'}; or a vertex "
                           "range like \"1200-1450\")")
    return np.unique(np.concatenate(out)) if out else np.zeros(0, np.int64)


def mesh_parts(path: str | Path, gltf_mesh: str | None = None) -> dict[str, np.ndarray]:
    """{name: (k,) int64 sorted vertex ids} of a mesh file's named parts (OBJ or glTF; {} for others)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".obj":
        return obj_parts(p)
    if ext in (".glb", ".gltf"):
        return gltf_parts(p, gltf_mesh)
    return {}


def obj_parts(path: Path) -> dict[str, np.ndarray]:
    """Parts of an OBJ: the vertices of the faces under each ``o``, ``g`` and ``usemtl`` name.

    Vertex indices are read exactly as `runtime.mesh.read_obj` reads them (1-based, negative
    ones counting back from the vertices read so far)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RigError(f"{path}: cannot read: {exc}") from exc
    current = {"o": (), "g": (), "usemtl": ()}
    found: dict[str, list[int]] = {}
    n_verts = 0
    for line in text.splitlines():
        if line.startswith("v "):
            n_verts += 1
        elif line.startswith("f "):
            ids = []
            for tok in line.split()[1:]:
                try:
                    i = int(tok.split("/", 1)[0])
                except ValueError:
                    continue  # read_obj reports bad faces
                ids.append(i - 1 if i > 0 else n_verts + i)
            for names in current.values():
                for name in names:
                    found.setdefault(name, []).extend(ids)
        else:
            word, _, rest = line.strip().partition(" ")
            if word in ("o", "usemtl"):
                current[word] = (rest.strip(),) if rest.strip() else ()
            elif word == "g":
                current["g"] = tuple(rest.split())
    return {name: np.unique(np.asarray(ids, np.int64)) for name, ids in found.items() if ids}


def gltf_parts(path: Path, gltf_mesh: str | None = None) -> dict[str, np.ndarray]:
    """Parts of the rig's glTF mesh: each primitive's material name and ``extras.name``, and the
    mesh's and its node's names (every vertex)."""
    from .gltf import read_gltf, scene_mesh

    doc = read_gltf(path)
    sm = scene_mesh(doc, gltf_mesh)
    found: dict[str, list[np.ndarray]] = {}
    prims = doc.item("meshes", sm.mesh).get("primitives") or []
    for k, f0, f1 in sm.primitive_faces:
        prim = prims[k]
        names = []
        if isinstance(prim.get("material"), int):
            mname = doc.item("materials", prim["material"]).get("name")
            if isinstance(mname, str) and mname:
                names.append(mname)
        extras = prim.get("extras")
        if isinstance(extras, dict) and isinstance(extras.get("name"), str) and extras["name"]:
            names.append(extras["name"])
        for name in names:
            found.setdefault(name, []).append(sm.faces[f0:f1].reshape(-1))
    every = np.arange(sm.vertices.shape[0], dtype=np.int64)
    for owner in (doc.item("meshes", sm.mesh), doc.item("nodes", sm.node) if sm.node is not None else {}):
        name = owner.get("name")
        if isinstance(name, str) and name and name not in found:
            found[name] = [every]
    return {name: np.unique(np.concatenate(v).astype(np.int64)) for name, v in found.items()}


def components(mesh) -> np.ndarray:
    """(V,) int64 connected-component label of every vertex (along the faces' edges), cached on the mesh;
    labels are numbered in the order of each component's first vertex."""
    labels = mesh._cache.get("runtime.components")
    if labels is None:
        import scipy.sparse
        from scipy.sparse.csgraph import connected_components

        e = mesh.edges.astype(np.int64)
        n = mesh.n_vertices
        g = scipy.sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
        raw = connected_components(g, directed=False)[1]
        first = np.full(raw.max() + 1, n, np.int64)
        np.minimum.at(first, raw, np.arange(n))
        rank = np.argsort(np.argsort(first, kind="stable"), kind="stable")
        labels = rank[raw].astype(np.int64)
        mesh._cache["runtime.components"] = labels
    return labels
