"""Basic Motion library files: glTF 2.0 binary with sparse morph targets.

Layout written by ``write_library`` (format version 1):

- one mesh, one triangle primitive: POSITION (with min/max), NORMAL (``mesh.normals``),
  COLOR_0 (float RGBA, when the mesh has colors), uint32 indices;
- every increment target ``Δ_j`` of every motion (library order, j = 1..S) is a morph
  target with a *sparse* POSITION accessor over the motion's support (min/max of the
  whole accessor, zeros included) and a sparse NORMAL accessor. Every target has
  both. NORMAL is the motion's own normal increments when it has normal offsets
  (same support); otherwise it is *computed*: vertex normals of the mesh displaced
  to ``p(j/S)`` minus those at ``p((j−1)/S)``, sparse over the vertices whose normal
  changes (the support and its one-ring). Computed normals exist so that any glTF
  viewer shades the motion; reading our own file gives ``normal_offsets = None``
  back for such motions (the runtime derives normals itself);
- ``meshes[0].extras.targetNames`` (``jaw_open``, ``jaw_open#2/4``), ``meshes[0].weights``
  all zero;
- root ``extras.mimesys``: ``{version, generator, vertices, faces, targets, meta,
  extras, motions: [{name, segments, clamp, support, first_target, normals, meta,
  fixups?, normal_fixups?}], bound?}``; ``bound`` (a library with surface-bound pieces) holds
  the bindings the runtime places those vertices with each frame (`runtime.bound`): its arrays
  as bufferViews (ids uint32, barycentrics and offsets float64), its entries and its key, and
  ``rigid`` (each rigid piece's vertices and skin region).

Bit-exact round trip: sparse indices are the support as stored; the samples
``p(j/S)`` are rebuilt as the float32 running sum of the stored increments. Float32
rounding makes a few per cent of the sums miss by one ulp; those elements are listed
in ``fixups`` ({count, indices, values}: two bufferViews of flat indices into
(S, m, 3) and exact values, see ``exact_increments``), so the reader restores every
sample bit for bit while viewers see increments within two ulps of the exact ones.

Any other glTF with morph targets reads as linear motions (S = 1): the first mesh's
primitives concatenated, each target's POSITION (dense or sparse, missing = zeros) read
as the vertices whose displacement is not exactly zero, which are the support. What a
file's targets decode to is bounded by the file's size (`gltf.GltfDocument.charge`). Names come from
``mesh.extras.targetNames``, else the names of the targets' POSITION accessors (when
all are named and distinct, as Unity's exporter writes), else ``target_N``;
characters outside ``[A-Za-z0-9_.-]`` become ``_`` (the original is kept in
``meta["gltf_name"]``). Targets named
``x#j/S`` are grouped back into one motion of S segments. Their NORMAL targets are
not read (normals are recomputed by the runtime).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .errors import LibraryError, RigError
from .gltf import (
    COMPONENT_DTYPES,
    TARGET_ARRAY_BUFFER,
    TARGET_ELEMENT_ARRAY_BUFFER,
    GlbBuilder,
    GltfDocument,
    SceneMesh,
    read_gltf,
    scene_mesh,
    sparse_target,
    target_names,
    write_atomic,
)
from .bound import BOUND_VERSION, RigidBound, SurfaceBound
from .mesh import Mesh, displaced_normals, orient
from .motion import BasicMotion, Library, parse_target_name, target_name

__all__ = [
    "FORMAT_VERSION",
    "LibraryFile",
    "read_library",
    "read_library_file",
    "read_library_with_mesh",
    "write_library",
]

FORMAT_VERSION = 1


@dataclass
class LibraryFile:
    """Everything a library file holds. ``version`` is None for a glTF not written by Mimesys."""

    path: Path
    mesh: Mesh
    library: Library
    extras: dict = field(default_factory=dict)
    version: int | None = None
    generator: str = ""
    document: GltfDocument | None = field(default=None, repr=False)


# ----------------------------------------------------------------------------- writing


def write_library(path: str | os.PathLike, library: Library, mesh: Mesh, *, extras: dict | None = None) -> None:
    """Write `library` over `mesh` as a GLB, atomically (temp file + os.replace); ``library.bound`` (its
    surface bindings, `runtime.bound`), where set, as ``extras.mimesys.bound``."""
    p = Path(path)
    if library.n_vertices != mesh.n_vertices:
        raise LibraryError(
            f"{p}: the library is for {library.n_vertices} vertices but the mesh has {mesh.n_vertices}"
        )
    v = mesh.n_vertices
    b = GlbBuilder()
    attrs = {
        "POSITION": b.accessor(mesh.vertices, target=TARGET_ARRAY_BUFFER, bounds=True),
        "NORMAL": b.accessor(mesh.normals, target=TARGET_ARRAY_BUFFER),
    }
    if mesh.colors is not None:
        attrs["COLOR_0"] = b.accessor(mesh.colors, target=TARGET_ARRAY_BUFFER)
    indices = b.accessor(mesh.faces.reshape(-1).astype("<u4"), target=TARGET_ELEMENT_ARRAY_BUFFER)
    targets: list[dict] = []
    described: list[dict] = []
    for motion in library:
        desc = {
            "name": motion.name,
            "segments": motion.segments,
            "clamp": list(motion.clamp),
            "support": motion.support,
            "first_target": len(targets),
            "normals": "stored" if motion.normal_offsets is not None else "computed",
            "meta": _jsonable(p, motion.name, motion.meta),
        }
        targets.extend(_motion_targets(b, v, mesh, motion, desc))
        described.append(desc)
    prim: dict = {"attributes": attrs, "indices": indices, "mode": 4}
    gmesh: dict = {"name": Path(mesh.name).stem or "mesh", "primitives": [prim]}
    if targets:
        prim["targets"] = targets
        gmesh["weights"] = [0.0] * len(targets)
        gmesh["extras"] = {"targetNames": library.target_names()}
    block = {
        "version": FORMAT_VERSION,
        "generator": f"mimesys {__version__}",
        "vertices": v,
        "faces": mesh.n_faces,
        "targets": len(targets),
        "mesh": mesh.fingerprint,
        "meta": _jsonable(p, "<library>", library.meta),
        "extras": _jsonable(p, "<extras>", extras or {}),
        "motions": described,
    }
    bound = getattr(library, "bound", None)
    if bound is not None and not bound.empty:
        block["bound"] = _bound_block(b, bound)
    doc = {
        "asset": {"version": "2.0", "generator": f"Mimesys {__version__}"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": gmesh["name"]}],
        "meshes": [gmesh],
        "extras": {"mimesys": block},
    }
    write_atomic(p, b.glb(doc))


def _motion_targets(b: GlbBuilder, v: int, mesh: Mesh, motion: BasicMotion, desc: dict) -> list[dict]:
    """The S morph targets of one motion; records its fix-up views (if any) in `desc`."""
    inc, fix, fixv = exact_increments(motion.offsets)
    if fix.size:
        desc["fixups"] = {"count": int(fix.size), "indices": b.view(fix), "values": b.view(fixv)}
    ictype, idx = _index_array(motion.indices, v)
    iview = b.view(idx) if motion.support else None
    if motion.normal_offsets is not None:
        ninc, nfix, nfixv = exact_increments(motion.normal_offsets)
        nview, nictype = iview, ictype
        if nfix.size:
            desc["normal_fixups"] = {"count": int(nfix.size), "indices": b.view(nfix), "values": b.view(nfixv)}
    else:
        nidx, ninc = computed_normal_increments(mesh, motion)
        nictype, nidx_arr = _index_array(nidx, v)
        nview = b.view(nidx_arr) if nidx.size else None
    out = []
    for j in range(motion.segments):
        out.append({
            "POSITION": b.sparse_accessor(v, iview, ictype, inc[j], bounds=True),
            "NORMAL": b.sparse_accessor(v, nview, nictype, ninc[j]),
        })
    return out


_BOUND_VIEWS = {"vertices": "<u4", "tri_corner": "<u4", "bary": "<f8", "local": "<f8", "corners": "<u4",
                "corner_start": "<u4", "corner_faces": "<u4"}


def _bound_block(b: GlbBuilder, bound) -> dict:
    """``extras.mimesys.bound``: the surface bindings as bufferViews (no accessors: only we read them)."""
    views = {name: b.view(np.ascontiguousarray(getattr(bound, name), dtype).reshape(-1))
             for name, dtype in _BOUND_VIEWS.items()}
    out = {"version": BOUND_VERSION, "key": bound.key, "count": bound.count, "corners": int(bound.corners.size),
           "faces": int(bound.corner_faces.shape[0]), "views": views,
           "entries": [{"name": n, "first": int(f), "count": int(c)} for n, f, c in bound.entries]}
    r = bound.rigid
    if r is not None and r.entries:
        out["rigid"] = {"vertices": b.view(np.ascontiguousarray(r.vertices, "<u4")),
                        "regions": b.view(np.ascontiguousarray(r.regions, "<u4")),
                        "entries": [{"name": n, "first": int(f), "count": int(c), "region_first": int(rf),
                                     "region_count": int(rc)} for n, f, c, rf, rc in r.entries]}
    return out


def _view_array(doc: GltfDocument, view: object, dtype: str, where: str, count: int | None = None) -> np.ndarray:
    """The bufferView `view` of the bound block as int64 (float64 for a float `dtype`): `count` values of
    `dtype`, or as many as it holds whole; `doc.fail` naming `where` otherwise."""
    try:
        raw, _ = doc.view_bytes(view)
    except (KeyError, TypeError):
        raise doc.fail(f"{where} is malformed: {repr(view)[:40]}") from None
    size = np.dtype(dtype).itemsize
    want = count * size if count is not None else len(raw) - len(raw) % size
    doc.charge(2 * want, where)
    if len(raw) != want:
        raise doc.fail(f"{where}: {len(raw)} bytes, expected {want}")
    a = np.frombuffer(bytes(raw), dtype)
    return a.astype(np.float64 if a.dtype.kind == "f" else np.int64)


def _read_rigid(doc: GltfDocument, block: dict):
    """The `RigidBound` of ``extras.mimesys.bound.rigid`` (None where absent)."""
    if block is None:
        return None
    try:
        entries = [(str(e["name"]), int(e["first"]), int(e["count"]), int(e["region_first"]),
                    int(e["region_count"])) for e in block["entries"]]
        views = [block["vertices"], block["regions"]]
    except (KeyError, TypeError, ValueError):
        raise doc.fail(f"extras.mimesys.bound.rigid is malformed: {repr(block)[:80]}") from None
    vertices, regions = (_view_array(doc, v, "<u4", f"extras.mimesys.bound.rigid.{name}")
                         for v, name in zip(views, ("vertices", "regions")))
    return RigidBound(vertices, regions, entries)


def _read_bound(doc: GltfDocument, block: object, v: int):
    """The `SurfaceBound` of ``extras.mimesys.bound`` (None where absent: libraries before it)."""
    if block is None:
        return None
    try:
        version = int(block["version"])
        p, c, nf = int(block["count"]), int(block["corners"]), int(block["faces"])
        views = block["views"]
        entries = [(str(e["name"]), int(e["first"]), int(e["count"])) for e in block["entries"]]
        key = str(block["key"])
    except (KeyError, TypeError, ValueError):
        raise doc.fail(f"extras.mimesys.bound is malformed: {repr(block)[:80]}") from None
    if version > BOUND_VERSION:
        raise doc.fail(f"extras.mimesys.bound version {version} is newer than this Mimesys reads ({BOUND_VERSION})")
    sizes = {"vertices": p, "tri_corner": 3 * p, "bary": 3 * p, "local": 3 * p, "corners": c,
             "corner_start": c + 1, "corner_faces": 3 * nf}
    arrays = {}
    for name, dtype in _BOUND_VIEWS.items():
        try:
            view = views[name]
        except (KeyError, TypeError):
            raise doc.fail(f"extras.mimesys.bound.views.{name} is missing") from None
        arrays[name] = _view_array(doc, view, dtype, f"extras.mimesys.bound.views.{name}", sizes[name])
    if any(f < 0 or n < 0 or f + n > p for _, f, n in entries):
        raise doc.fail(f"extras.mimesys.bound.entries: rows beyond its {p} vertices")
    bound = SurfaceBound(arrays["vertices"], arrays["tri_corner"].reshape(p, 3), arrays["bary"].reshape(p, 3),
                         arrays["local"].reshape(p, 3), arrays["corners"], arrays["corner_start"],
                         arrays["corner_faces"].reshape(nf, 3), entries, key, _read_rigid(doc, block.get("rigid")))
    bound.check(v, doc.fail)
    return bound


def _index_array(indices: np.ndarray, v: int) -> tuple[int, np.ndarray]:
    """Sparse indices as the smallest of uint16/uint32 that holds every vertex id."""
    if v <= 0xFFFF:
        return 5123, np.ascontiguousarray(indices, "<u2")
    return 5125, np.ascontiguousarray(indices, "<u4")


def exact_increments(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Float32 increments and the few fix-ups that rebuild the samples bit for bit.

    samples : (S, m, 3) float32 p(j/S).
    Returns (increments (S, m, 3) float32, fix_index (n,) uint32, fix_value (n,) float32).
    Rebuilding is sequential: p'_1 = Δ_1, p'_j = p'_{j−1} + Δ_j in float32, then the
    elements at fix_index (flat indices into (S, m, 3)) are set to fix_value. Where
    fl(p_j − p_{j−1}) does not add back to p_j, a neighbour within two ulps (or a zero
    of the other sign) often does; the rest (typically a few per cent: sums that
    cross a power of two and land on an odd mantissa after ties-to-even) are fix-ups.
    The increments differ from ``motion.increments()`` by at most two ulps.
    """
    p = np.ascontiguousarray(samples, np.float32)
    inc = p.copy()
    bad_all = np.zeros(p.shape, bool)
    for j in range(1, p.shape[0]):
        prev, want = p[j - 1], p[j].view(np.uint32)
        d0 = p[j] - prev
        best = d0.copy()
        bad = (prev + d0).view(np.uint32) != want
        if bad.any():
            up, down = np.nextafter(d0, np.float32(np.inf)), np.nextafter(d0, np.float32(-np.inf))
            candidates = [up, down, np.nextafter(up, np.float32(np.inf)), np.nextafter(down, np.float32(-np.inf)),
                          np.where(d0 == 0, -d0, d0)]
            for c in candidates:
                ok = bad & ((prev + c).view(np.uint32) == want)
                best[ok] = c[ok]
                bad &= ~ok
            bad_all[j] = bad
        inc[j] = best
    fix = np.flatnonzero(bad_all.ravel()).astype("<u4")
    return inc, fix, p.ravel()[fix].astype("<f4")


def rebuild_samples(increments: np.ndarray, fix_index: np.ndarray, fix_value: np.ndarray) -> np.ndarray:
    """Inverse of exact_increments: (S, m, 3) float32 samples."""
    out = np.empty_like(increments, dtype=np.float32)
    flat_fix = np.asarray(fix_index, np.int64)
    per = increments[0].size
    for j in range(increments.shape[0]):
        out[j] = increments[j] if j == 0 else out[j - 1] + increments[j]
        sel = (flat_fix >= j * per) & (flat_fix < (j + 1) * per)
        if sel.any():
            out[j].reshape(-1)[flat_fix[sel] - j * per] = fix_value[sel]
    return out


def computed_normal_increments(mesh: Mesh, motion: BasicMotion) -> tuple[np.ndarray, np.ndarray]:
    """Normal increments of a motion from its displaced geometry.

    Returns (indices (n,) int32, increments (S, n, 3) float32): the vertices whose
    normal changes in any sample (the support and its one-ring) and the differences
    of vertex normals between consecutive samples (sample 0 = rest).
    """
    if motion.support == 0:
        return np.zeros(0, np.int32), np.zeros((motion.segments, 0, 3), np.float32)
    local, ring, normals = displaced_normals(mesh.vertices, mesh.faces, motion.indices, motion.offsets)
    inc = np.diff(normals, axis=0)
    keep = ring & (inc != 0).any(axis=(0, 2))
    return local[keep].astype(np.int32), np.ascontiguousarray(inc[:, keep], np.float32)


def _jsonable(path: Path, owner: str, value: dict) -> dict:
    """`value` as plain JSON (numpy scalars/arrays become numbers/lists); LibraryError otherwise."""

    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"{type(o).__name__} is not JSON-serialisable")

    try:
        return json.loads(json.dumps(value, default=default, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise LibraryError(f"{path}: metadata of {owner} cannot be stored as JSON: {exc}") from None


# ----------------------------------------------------------------------------- reading


def read_library(path: str | os.PathLike, mesh_name: str | None = None) -> Library:
    """The Library in a .glb/.gltf (ours or any glTF with morph targets)."""
    return read_library_file(path, mesh_name).library


def read_library_with_mesh(path: str | os.PathLike, mesh_name: str | None = None) -> tuple[Mesh, Library]:
    """The base mesh and the Library of a .glb/.gltf."""
    f = read_library_file(path, mesh_name)
    return f.mesh, f.library


def read_library_file(path: str | os.PathLike, mesh_name: str | None = None) -> LibraryFile:
    """Parse a library file completely; LibraryError naming the file for anything wrong.

    mesh_name : the glTF mesh (or node) to read when the file has several candidates
    """
    doc = read_gltf(path, LibraryError)
    sm = scene_mesh(doc, mesh_name)
    try:
        mesh = orient(Mesh(sm.vertices, sm.faces, colors=sm.colors, name=str(doc.path),
                           double_sided=sm.double_sided))
    except RigError as exc:
        raise LibraryError(str(exc)) from None
    block = (doc.json.get("extras") or {}).get("mimesys") if isinstance(doc.json.get("extras"), dict) else None
    generator = str(doc.json["asset"].get("generator", ""))
    if isinstance(block, dict) and "version" in block:
        library, version, extras = _read_ours(doc, sm, mesh, block)
    else:
        library, version, extras = _read_foreign(doc, sm, mesh), None, {}
    library.base_mesh = mesh
    return LibraryFile(doc.path, mesh, library, extras, version, generator, doc)


def _read_ours(doc: GltfDocument, sm: SceneMesh, mesh: Mesh, block: dict) -> tuple[Library, int, dict]:
    version = block.get("version")
    if not isinstance(version, int) or version < 1:
        raise doc.fail(f"extras.mimesys.version {version!r} is not a format version")
    if version > FORMAT_VERSION:
        raise doc.fail(f"library format version {version} is newer than this Mimesys reads ({FORMAT_VERSION})")
    prims = doc.item("meshes", sm.mesh).get("primitives")
    if len(prims) != 1:
        raise doc.fail(f"a Mimesys library has one primitive, this file has {len(prims)}")
    if not np.array_equal(sm.matrix, np.eye(4)):
        raise doc.fail("a Mimesys library's mesh node has no transform, this one has one (edited by another tool?)")
    targets = prims[0].get("targets") or []
    names = target_names(doc, sm, len(targets))
    motions_desc = block.get("motions")
    if not isinstance(motions_desc, list):
        raise doc.fail("extras.mimesys.motions is missing")
    if targets and names is None:
        raise doc.fail("meshes[0].extras.targetNames is missing or not one name per target")
    v = mesh.n_vertices
    library = Library(v, meta=_object(doc, block.get("meta"), "extras.mimesys.meta"))
    t = 0
    for k, d in enumerate(motions_desc):
        try:
            name, s, first = str(d["name"]), int(d["segments"]), int(d["first_target"])
            clamp = (float(d["clamp"][0]), float(d["clamp"][1]))
        except (KeyError, TypeError, ValueError, IndexError):
            raise doc.fail(f"extras.mimesys.motions[{k}] is malformed") from None
        if first != t or s < 1 or t + s > len(targets):
            raise doc.fail(f"motion {name!r}: targets {first}..{first + s - 1} do not match the file's "
                           f"{len(targets)} targets")
        for j in range(1, s + 1):
            if names[t + j - 1] != target_name(name, j, s):
                raise doc.fail(f"target {t + j - 1} is named {names[t + j - 1]!r}, expected "
                               f"{target_name(name, j, s)!r}")
        idx, inc = _sparse_segments(doc, targets[t : t + s], "POSITION", name, v)
        if idx.size != d.get("support", idx.size):
            raise doc.fail(f"motion {name!r}: support {idx.size} != the recorded {d.get('support')}")
        offsets = _samples(doc, d.get("fixups"), inc, name)
        normal_offsets = None
        if d.get("normals") == "stored":
            nidx, ninc = _sparse_segments(doc, targets[t : t + s], "NORMAL", name, v)
            if not np.array_equal(nidx, idx):
                raise doc.fail(f"motion {name!r}: stored normals do not share the position support")
            normal_offsets = _samples(doc, d.get("normal_fixups"), ninc, name)
        if name in library:
            raise doc.fail(f"duplicate motion name {name!r}")
        try:
            library.add(BasicMotion(name, idx, offsets, normal_offsets, clamp,
                                    _object(doc, d.get("meta"), f"extras.mimesys.motions[{k}].meta")))
        except LibraryError as exc:
            raise doc.fail(str(exc)) from None
        t += s
    if t != len(targets):
        raise doc.fail(f"extras.mimesys describes {t} targets, the mesh has {len(targets)}")
    recorded = block.get("mesh")
    if isinstance(recorded, dict) and recorded.get("sha256") not in (None, mesh.content_hash):
        raise doc.fail("the base mesh in the file is not the one its motions were made on (its fingerprint "
                       f"{str(recorded.get('sha256'))[:12]}… was recorded, the file's mesh is "
                       f"{mesh.content_hash[:12]}…): was it re-exported by another tool?")
    library.bound = _read_bound(doc, block.get("bound"), v)
    extras = block.get("extras") or {}
    return library, version, extras if isinstance(extras, dict) else {}


def _object(doc: GltfDocument, value: object, where: str) -> dict:
    """A metadata object of the file (absent: {})."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise doc.fail(f"{where} must be an object, got {type(value).__name__}")
    return dict(value)


def _sparse_segments(doc: GltfDocument, targets: list[dict], attr: str, name: str, v: int):
    """Shared support (m,) int32 and increments (S, m, 3) float32 of one motion's targets
    (what is kept is charged to the document: targets may share their bytes)."""
    idx0 = None
    values = []
    for j, tgt in enumerate(targets):
        if attr not in tgt:
            raise doc.fail(f"motion {name!r} segment {j + 1} has no {attr} target")
        ai = tgt[attr]
        acc = doc.item("accessors", ai)
        if acc.get("count") != v:
            raise doc.fail(f"motion {name!r}: target {attr} has {acc.get('count')} vertices, the mesh has {v}")
        if "bufferView" in acc:  # not how we write, but accept a densified target
            dense = doc.accessor(ai)
            idx = np.flatnonzero((dense != 0).any(axis=1)).astype(np.int32)
            doc.charge(idx.size * 16, f"motion {name!r} segment {j + 1} {attr}")
            vals = dense[idx].astype(np.float32)
        elif "sparse" in acc:
            sp = acc["sparse"]
            idx = _sparse_indices(doc, ai, sp, v)
            doc.charge(idx.size * 16, f"motion {name!r} segment {j + 1} {attr}")
            vals = doc._packed(ai, "values", sp.get("values"), np.dtype("<f4"), 3, idx.size)
        else:
            idx, vals = np.zeros(0, np.int32), np.zeros((0, 3), np.float32)
        if idx0 is None:
            idx0 = idx
        elif not np.array_equal(idx, idx0):
            raise doc.fail(f"motion {name!r}: segment {j + 1} {attr} support differs from segment 1")
        values.append(vals)
    return idx0, np.stack(values).astype(np.float32)


def _sparse_indices(doc: GltfDocument, ai: int, sp: dict, v: int) -> np.ndarray:
    try:
        m = sp["count"]
        ictype = sp["indices"]["componentType"]
    except (KeyError, TypeError):
        raise doc.fail(f"accessors[{ai}].sparse is malformed") from None
    if not isinstance(m, int) or isinstance(m, bool) or m < 0:
        raise doc.fail(f"accessors[{ai}].sparse.count is {m!r}, expected a whole number >= 0")
    if ictype not in (5121, 5123, 5125) or isinstance(ictype, bool):
        raise doc.fail(f"accessors[{ai}].sparse indices componentType {ictype!r} is not unsigned")
    idx = doc._packed(ai, "indices", sp["indices"], COMPONENT_DTYPES[ictype], 1, m)[:, 0].astype(np.int64)
    if m and (idx.max() >= v or (np.diff(idx) <= 0).any()):
        raise doc.fail(f"accessors[{ai}].sparse indices must be strictly increasing and below {v}")
    return idx.astype(np.int32)


def _samples(doc: GltfDocument, fixups: object, inc: np.ndarray, name: str) -> np.ndarray:
    """p(j/S) rebuilt from the increments and the motion's recorded fix-ups (see exact_increments)."""
    if fixups is None:
        return rebuild_samples(inc, np.zeros(0, np.uint32), np.zeros(0, np.float32))
    try:
        n = int(fixups["count"])
        idx_bytes, _ = doc.view_bytes(fixups["indices"])
        val_bytes, _ = doc.view_bytes(fixups["values"])
    except (KeyError, TypeError, ValueError):
        raise doc.fail(f"motion {name!r}: malformed fixups {repr(fixups)[:80]}") from None
    if len(idx_bytes) != 4 * n or len(val_bytes) != 4 * n:
        raise doc.fail(f"motion {name!r}: fixups need {4 * n} bytes per view, got {len(idx_bytes)}/{len(val_bytes)}")
    idx = np.frombuffer(bytes(idx_bytes), "<u4")
    if n and (idx.max() >= inc.size or (np.diff(idx.astype(np.int64)) <= 0).any()):
        raise doc.fail(f"motion {name!r}: fixup indices must be increasing and below {inc.size}")
    return rebuild_samples(inc, idx, np.frombuffer(bytes(val_bytes), "<f4"))


_BAD_CHARS = re.compile(r"[^A-Za-z0-9_.\-]")


def _read_foreign(doc: GltfDocument, sm: SceneMesh, mesh: Mesh) -> Library:
    """Linear motions from the morph targets of any glTF (see the module docstring)."""
    prims = doc.item("meshes", sm.mesh).get("primitives")
    counts = [len(pr.get("targets", []) or []) for pr in prims]
    if len(set(counts)) > 1:
        raise doc.fail(f"the primitives of meshes[{sm.mesh}] have different numbers of morph targets: {counts}")
    n = counts[0]
    raw_names = (target_names(doc, sm, n) or _accessor_names(doc, prims[0])
                 or [f"target_{i}" for i in range(n)])
    groups: dict[str, dict[int, tuple[tuple[np.ndarray, np.ndarray], str]]] = {}
    order: list[str] = []
    declared: dict[str, int] = {}
    for t, raw in enumerate(raw_names):
        base, j, s = parse_target_name(raw)
        name = _BAD_CHARS.sub("_", base) or f"target_{t}"
        if name in declared and (declared[name] != s or j in groups[name]):
            raise doc.fail(f"duplicate morph target name {raw!r} (target {t})")
        if name not in declared:
            declared[name], groups[name] = s, {}
            order.append(name)
        groups[name][j] = (sparse_target(doc, sm, t, raw), raw)
    library = Library(mesh.n_vertices, meta={"source": "gltf", "generator": doc.json["asset"].get("generator", "")})
    for name in order:
        s, parts = declared[name], groups[name]
        if sorted(parts) != list(range(1, s + 1)):
            raise doc.fail(f"motion {name!r}: targets {sorted(parts)} of {s} segments (expected 1..{s})")
        idx = np.unique(np.concatenate([parts[j][0][0] for j in range(1, s + 1)]))  # the moving vertices
        inc = np.zeros((s, idx.size, 3))
        for j in range(1, s + 1):
            rows, vals = parts[j][0]
            inc[j - 1, np.searchsorted(idx, rows)] = vals
        samples = np.cumsum(inc, axis=0)
        raw0 = parts[1][1]
        meta = {} if _BAD_CHARS.sub("_", parse_target_name(raw0)[0]) == parse_target_name(raw0)[0] else {
            "gltf_name": parse_target_name(raw0)[0]}
        library.add(BasicMotion(name, idx.astype(np.int32), samples.astype(np.float32), meta=meta))
    return library


def _accessor_names(doc: GltfDocument, prim: dict) -> list[str] | None:
    """Target names some exporters (Unity's glTF tools) put on the targets' POSITION accessors."""
    names = []
    for tgt in prim.get("targets", []) or []:
        name = doc.item("accessors", tgt["POSITION"]).get("name") if "POSITION" in tgt else None
        if not isinstance(name, str) or not name:
            return None
        names.append(name)
    return names if names and len(set(names)) == len(names) else None
