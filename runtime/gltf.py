"""Low-level glTF 2.0 reading and writing: the GLB container, buffers and accessors.

The container and accessors are handled here with numpy and ``json`` rather than
through pygltflib, because library files must round-trip bit-exact and every
failure must name the file and the byte range at fault: owning the byte layout
(4-byte alignment, sparse accessors, exact float32 min/max) makes both direct,
and reading never materialises more than the accessors asked for.

Reading accepts ``.glb`` (buffer 0 = the BIN chunk) and ``.gltf`` (buffers as
``data:`` URIs or files next to the JSON). Errors raise the exception class the
caller passes (``RigError`` for meshes, ``LibraryError`` for libraries).
"""

from __future__ import annotations

import base64
import json
import os
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MimesysError, RigError
from .limits import MAX_NESTING, check_nesting

__all__ = [
    "COMPONENT_DTYPES",
    "GlbBuilder",
    "GltfDocument",
    "SceneMesh",
    "read_base_mesh",
    "sparse_target",
    "read_gltf",
    "scene_mesh",
    "write_atomic",
]

GLB_MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
MODE_TRIANGLES = 4
TARGET_ARRAY_BUFFER = 34962
TARGET_ELEMENT_ARRAY_BUFFER = 34963

COMPONENT_DTYPES: dict[int, np.dtype] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
DTYPE_COMPONENTS = {v: k for k, v in COMPONENT_DTYPES.items()}
TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


# ----------------------------------------------------------------------------- reading


DECODE_FLOOR = 64 * 2**20
"""Bytes of decoded arrays any glTF may ask for, whatever its size."""
DECODE_RATIO = 16
"""...and beyond that, at most this many times the file's size: an accessor with no
bufferView, a sparse one, and one named by a thousand morph targets all decode to far
more than the file holds; data that is really in the file decodes to about its size."""


@dataclass
class GltfDocument:
    """A parsed glTF: its JSON and its loaded buffers (bytes), with the file name for messages.

    size : bytes of the file and its buffers; decoded : bytes of arrays decoded so far,
    bounded by `decode_limit` (see `charge`). Decoded accessors are cached, read-only.
    """

    path: Path
    json: dict
    buffers: list[bytes]
    error: type[MimesysError] = RigError
    size: int = 0
    decoded: int = 0
    _accessors: dict = field(default_factory=dict, repr=False)

    def fail(self, problem: str) -> MimesysError:
        return self.error(f"{self.path}: {problem}")

    @property
    def decode_limit(self) -> int:
        return max(DECODE_FLOOR, DECODE_RATIO * self.size)

    def charge(self, nbytes: int, what: str) -> None:
        """Count `nbytes` about to be decoded (or kept) for `what`; fail, before allocating,
        when the file's total would pass `decode_limit`."""
        if self.decoded + nbytes > self.decode_limit:
            raise self.fail(f"{what} would bring the decoded data to {_size(self.decoded + nbytes)}, more than "
                            f"{DECODE_RATIO} times the file's {_size(self.size)} (at most {_size(self.decode_limit)}): "
                            "the file names more data than it holds")
        self.decoded += nbytes

    def item(self, kind: str, index: object) -> dict:
        """``json[kind][index]`` checked, e.g. item("accessors", 3)."""
        items = self.json.get(kind)
        if not isinstance(index, int) or isinstance(index, bool) or not isinstance(items, list):
            raise self.fail(f"{kind} index {index!r} is invalid")
        if not 0 <= index < len(items) or not isinstance(items[index], dict):
            raise self.fail(f"{kind}[{index}] does not exist (the file has {len(items)} {kind})")
        return items[index]

    def whole(self, obj: dict, key: str, where: str, default: int | None = None) -> int:
        """``obj[key]`` as a whole number >= 0 (`default` when absent; required when None)."""
        value = obj.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise self.fail(f"{where}.{key} is {value!r}, expected a whole number >= 0")
        return value

    def view_bytes(self, index: int) -> tuple[memoryview, int]:
        """The bytes of bufferView `index` and its byteStride (0 = tightly packed)."""
        view = self.item("bufferViews", index)
        where = f"bufferViews[{index}]"
        buf = view.get("buffer")
        if not isinstance(buf, int) or isinstance(buf, bool) or not 0 <= buf < len(self.buffers):
            raise self.fail(f"{where} names buffer {buf!r}, the file has {len(self.buffers)}")
        off = self.whole(view, "byteOffset", where, 0)
        length = self.whole(view, "byteLength", where)
        stride = self.whole(view, "byteStride", where, 0)
        if stride and not 4 <= stride <= 252:
            raise self.fail(f"{where}.byteStride is {stride}, expected 4 to 252 (glTF 2.0)")
        data = self.buffers[buf]
        if off + length > len(data):
            raise self.fail(
                f"{where} spans bytes {off}..{off + length} of buffer {buf}, "
                f"which has {len(data)} bytes (truncated file?)"
            )
        return memoryview(data)[off : off + length], stride

    def accessor(self, index: int) -> np.ndarray:
        """Accessor `index` as stored: (count, n) array of its component dtype, sparse applied.

        Normalized integer accessors are returned as float32 in [0, 1] / [-1, 1]. The array
        is read-only and shared by every caller that asks for the same accessor.
        """
        cached = self._accessors.get(index) if isinstance(index, int) else None
        if cached is not None:
            return cached
        acc = self.item("accessors", index)
        ctype = acc.get("componentType")
        if not isinstance(ctype, int) or isinstance(ctype, bool) or ctype not in COMPONENT_DTYPES:
            raise self.fail(f"accessors[{index}] has unknown componentType {ctype!r}")
        dtype = COMPONENT_DTYPES[ctype]
        kind = acc.get("type")
        if not isinstance(kind, str) or kind not in TYPE_SIZES:
            raise self.fail(f"accessors[{index}] has unknown type {kind!r}")
        n = TYPE_SIZES[kind]
        if kind.startswith("MAT") and dtype.itemsize < 4:
            raise self.fail(f"accessors[{index}]: matrices of 1- or 2-byte components are not supported")
        count = acc.get("count")
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise self.fail(f"accessors[{index}] has invalid count {count!r}")
        out_size = 4 if acc.get("normalized") else dtype.itemsize
        self.charge(count * n * out_size, f"accessors[{index}] ({count} x {kind})")
        if "bufferView" in acc:
            out = self._strided(index, acc, dtype, n, count)
        else:  # no bufferView: starts as zeros (glTF 2.0 §3.6.2.3)
            out = np.zeros((count, n), dtype)
        if "sparse" in acc:
            self._apply_sparse(index, acc, out, dtype, n)
        if acc.get("normalized"):
            out = _normalize(out)
        out.setflags(write=False)
        self._accessors[index] = out
        return out

    def _strided(self, index: int, acc: dict, dtype: np.dtype, n: int, count: int) -> np.ndarray:
        data, stride = self.view_bytes(acc["bufferView"])
        elem = dtype.itemsize * n
        if stride and stride < elem:
            raise self.fail(f"accessors[{index}]: bufferViews[{acc['bufferView']}].byteStride {stride} is less "
                            f"than its elements' {elem} bytes (the rows would overlap)")
        stride = stride or elem
        off = self.whole(acc, "byteOffset", f"accessors[{index}]", 0)
        need = off + (stride * (count - 1) + elem if count else 0)
        if need > len(data):
            raise self.fail(
                f"accessors[{index}] needs {need} bytes of bufferViews[{acc['bufferView']}], "
                f"which has {len(data)} (accessor out of bounds)"
            )
        if count == 0:
            return np.zeros((0, n), dtype)
        if off % dtype.itemsize or stride % dtype.itemsize:
            # misaligned data is invalid glTF, but copy it out rather than crash.
            raw = np.frombuffer(bytes(data[off:need]) + b"\0" * (stride - elem), np.uint8)
            rows = raw.reshape(count, stride)[:, :elem].copy()
            return rows.view(dtype).reshape(count, n)
        # stride >= elem > 0 and the last row ends inside the view: every row is in the buffer
        arr = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, dtype, count=(len(data) - off) // dtype.itemsize, offset=off),
            shape=(count, n),
            strides=(stride, dtype.itemsize),
        )
        return arr.copy()

    def _apply_sparse(self, index: int, acc: dict, out: np.ndarray, dtype: np.dtype, n: int) -> None:
        sp = acc["sparse"]
        try:
            m = sp["count"]
            ind, val = sp["indices"], sp["values"]
            ictype = ind.get("componentType")
        except (KeyError, TypeError, AttributeError):
            raise self.fail(f"accessors[{index}].sparse is malformed") from None
        if ictype not in (5121, 5123, 5125) or not isinstance(m, int) or isinstance(m, bool) or m < 0:
            raise self.fail(f"accessors[{index}].sparse has bad indices componentType {ictype!r} or count {m!r}")
        idx = self._packed(index, "indices", ind, COMPONENT_DTYPES[ictype], 1, m)[:, 0].astype(np.int64)
        values = self._packed(index, "values", val, dtype, n, m)
        if m and (idx.max() >= out.shape[0] or (np.diff(idx) <= 0).any()):
            raise self.fail(
                f"accessors[{index}].sparse indices must be strictly increasing and below {out.shape[0]}"
            )
        out[idx] = values

    def _packed(self, index: int, what: str, ref: object, dtype: np.dtype, n: int, m: int) -> np.ndarray:
        if not isinstance(ref, dict):
            raise self.fail(f"accessors[{index}].sparse.{what} must be an object, got {ref!r}")
        data, _ = self.view_bytes(ref.get("bufferView"))
        off = self.whole(ref, "byteOffset", f"accessors[{index}].sparse.{what}", 0)
        need = off + m * n * dtype.itemsize
        if need > len(data):
            raise self.fail(f"accessors[{index}].sparse.{what} needs {need} bytes, its bufferView has {len(data)}")
        return np.frombuffer(bytes(data[off:need]), dtype).reshape(m, n).copy()


def _size(nbytes: int) -> str:
    if nbytes >= 2**30:
        return f"{nbytes / 2**30:.1f} GiB"
    if nbytes >= 2**20:
        return f"{nbytes / 2**20:.1f} MB"
    return f"{nbytes / 1024:.0f} KB" if nbytes >= 1024 else f"{nbytes} bytes"


def _normalize(a: np.ndarray) -> np.ndarray:
    """glTF normalized integers → float32 (unsigned: c / max; signed: max(c / max, -1))."""
    info = np.iinfo(a.dtype)
    f = a.astype(np.float32) / np.float32(info.max)
    return np.maximum(f, np.float32(-1.0)) if info.min < 0 else f


def read_gltf(path: str | os.PathLike, error: type[MimesysError] = RigError) -> GltfDocument:
    """Parse a .glb or .gltf file; `error` (RigError or LibraryError) for anything unusable."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from exc
    if not raw:
        raise error(f"{p}: the file is empty")
    if raw[:4] == b"glTF":
        doc_json, bin_chunk = _parse_glb(p, raw, error)
    elif p.suffix.lower() == ".glb":
        raise error(f"{p}: not a GLB file (magic {raw[:4]!r}, expected b'glTF')")
    else:
        doc_json, bin_chunk = _parse_json(p, raw, error), None
    _check_structure(p, doc_json, error)
    buffers = []
    for i, b in enumerate(doc_json.get("buffers") or []):
        buffers.append(_load_buffer(p, i, b, bin_chunk, error))
    specs = doc_json.get("buffers") or []
    files = sum(len(data) for data, b in zip(buffers, specs) if not str(b.get("uri", "data:")).startswith("data:"))
    doc = GltfDocument(p, doc_json, buffers, error, size=len(raw) + files)  # the bytes that hold the data
    for k in range(len(doc_json.get("bufferViews") or [])):
        doc.view_bytes(k)  # every view inside its buffer, used or not: a cut file fails here
    return doc


def _parse_glb(p: Path, raw: bytes, error: type[MimesysError]) -> tuple[dict, bytes | None]:
    if len(raw) < 20:
        raise error(f"{p}: truncated GLB ({len(raw)} bytes, the header alone is 20)")
    _magic, version, length = struct.unpack_from("<III", raw, 0)
    if version != 2:
        raise error(f"{p}: GLB version {version}, only glTF 2.0 is supported")
    if length > len(raw):
        raise error(f"{p}: truncated GLB: the header says {length} bytes, the file has {len(raw)}")
    chunks: list[tuple[int, bytes]] = []
    pos = 12
    while pos < length:
        if pos + 8 > length:
            raise error(f"{p}: truncated GLB chunk header at byte {pos}")
        clen, ctype = struct.unpack_from("<II", raw, pos)
        if pos + 8 + clen > length:
            raise error(f"{p}: truncated GLB: chunk at byte {pos} needs {clen} bytes, {length - pos - 8} remain")
        chunks.append((ctype, raw[pos + 8 : pos + 8 + clen]))
        pos += 8 + clen
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise error(f"{p}: the first GLB chunk is not JSON")
    doc = _parse_json(p, chunks[0][1], error)
    bin_chunk = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN else None
    return doc, bin_chunk


def _parse_json(p: Path, data: bytes, error: type[MimesysError]) -> dict:
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{p}: not glTF: the JSON does not parse ({exc})") from None
    except RecursionError:
        raise error(f"{p}: the glTF JSON is nested too deeply to parse (more than {MAX_NESTING} levels)") from None
    check_nesting(doc, f"{p}: the glTF JSON", error)
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise error(f"{p}: not glTF: no 'asset' object in the JSON")
    if not str(doc["asset"].get("version", "")).startswith("2."):
        raise error(f"{p}: glTF version {doc['asset'].get('version')!r}, only 2.x is supported")
    return doc


_ARRAYS_OF_OBJECTS = ("accessors", "bufferViews", "buffers", "meshes", "nodes", "scenes", "materials")


def _check_structure(p: Path, doc: dict, error: type[MimesysError]) -> None:
    """The shapes the readers walk: arrays of objects, primitives with attribute indices, node
    children, objects where extras and extensions are read. Values are checked where used."""

    def fail(where: str, expected: str):
        raise error(f"{p}: {where} must be {expected}")

    def index_map(value: object, where: str) -> None:
        if not isinstance(value, dict) or not all(isinstance(v, int) and not isinstance(v, bool)
                                                  for v in value.values()):
            fail(where, "an object of accessor indices")

    for kind in _ARRAYS_OF_OBJECTS:
        items = doc.get(kind)
        if items is not None and (not isinstance(items, list) or not all(isinstance(x, dict) for x in items)):
            fail(kind, "an array of objects")
    for key in ("extras", "extensions"):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            fail(key, "an object")
    for m, mesh in enumerate(doc.get("meshes") or []):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not all(isinstance(x, dict) for x in prims):
            fail(f"meshes[{m}].primitives", "an array of objects")
        if mesh.get("extras") is not None and not isinstance(mesh["extras"], dict):
            fail(f"meshes[{m}].extras", "an object")
        for k, prim in enumerate(prims):
            where = f"meshes[{m}].primitives[{k}]"
            index_map(prim.get("attributes"), f"{where}.attributes")
            targets = prim.get("targets")
            if targets is not None:
                if not isinstance(targets, list):
                    fail(f"{where}.targets", "an array of objects")
                for t, tgt in enumerate(targets):
                    index_map(tgt, f"{where}.targets[{t}]")
            ext = prim.get("extensions")
            if ext is not None and (not isinstance(ext, dict) or not all(isinstance(v, dict) for v in ext.values())):
                fail(f"{where}.extensions", "an object of objects")
    for n, node in enumerate(doc.get("nodes") or []):
        children = node.get("children")
        if children is not None and (not isinstance(children, list) or not all(
                isinstance(c, int) and not isinstance(c, bool) for c in children)):
            fail(f"nodes[{n}].children", "an array of node indices")
    for n, scene in enumerate(doc.get("scenes") or []):
        nodes = scene.get("nodes")
        if nodes is not None and (not isinstance(nodes, list) or not all(
                isinstance(c, int) and not isinstance(c, bool) for c in nodes)):
            fail(f"scenes[{n}].nodes", "an array of node indices")


def _load_buffer(p: Path, i: int, b: dict, bin_chunk: bytes | None, error: type[MimesysError]) -> bytes:
    length = b.get("byteLength", 0)
    if not isinstance(length, int) or isinstance(length, bool) or length < 0:
        raise error(f"{p}: buffers[{i}].byteLength is {length!r}, expected a whole number >= 0")
    uri = b.get("uri")
    if uri is None:
        if i != 0 or bin_chunk is None:
            raise error(f"{p}: buffers[{i}] has no uri and there is no GLB BIN chunk for it")
        data = bin_chunk
    elif not isinstance(uri, str):
        raise error(f"{p}: buffers[{i}].uri must be a string, got {uri!r}")
    elif uri.startswith("data:"):
        try:
            data = base64.b64decode(uri.split(",", 1)[1], validate=True)
        except (IndexError, ValueError):
            raise error(f"{p}: buffers[{i}] has a malformed data: URI") from None
    else:
        try:
            target = (p.parent / uri).resolve()
        except (OSError, ValueError) as exc:  # a NUL in the name, a loop of links
            raise error(f"{p}: buffers[{i}] uri {uri!r} cannot be resolved ({exc})") from None
        if p.parent.resolve() not in target.parents:  # a library never reaches outside its folder
            raise error(f"{p}: buffers[{i}] uri {uri!r} points outside the file's directory")
        try:
            data = target.read_bytes()
        except OSError as exc:
            raise error(f"{p}: buffers[{i}] file {uri!r} cannot be read: {exc.strerror or exc}") from None
    if len(data) < length:
        raise error(f"{p}: buffers[{i}] should have {length} bytes but has {len(data)} (truncated file?)")
    return data[:length]


# ----------------------------------------------------------------------------- the scene's mesh

# Extensions a file may *require* that change nothing we read (materials, textures,
# lights). Anything else required changes geometry or how to read it: we decode what
# we can and name the rest.
HARMLESS_EXTENSIONS = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_punctual")
DRACO = "KHR_draco_mesh_compression"


def _draco():
    try:
        import DracoPy
    except ImportError:
        return None
    return DracoPy


def check_extensions(doc: GltfDocument) -> None:
    """Fail naming every required extension this reader cannot honour."""
    required = doc.json.get("extensionsRequired") or []
    if not isinstance(required, list):
        raise doc.fail(f"extensionsRequired must be a list, got {required!r}")
    bad = []
    for ext in required:
        if str(ext).startswith(HARMLESS_EXTENSIONS):
            continue
        if ext == DRACO:
            if _draco() is None:
                bad.append(f"{DRACO} (Draco-compressed meshes: pip install 'mimesys[draco]' to read them)")
            continue
        bad.append(str(ext))
    if bad:
        raise doc.fail(f"the file requires glTF extension(s) this reader does not support: {', '.join(bad)}")


def _node_matrix(doc: GltfDocument, k: int) -> np.ndarray:
    """(4, 4) float64 local transform of nodes[k]: its matrix, or T·R·S (glTF 2.0 §3.5.3)."""
    node = doc.item("nodes", k)
    if "matrix" in node:
        m = _numbers(node["matrix"], 16)
        if m is None:
            raise doc.fail(f"nodes[{k}].matrix must be 16 finite numbers")
        return m.reshape(4, 4).T  # stored column-major
    t = _numbers(node.get("translation", [0, 0, 0]), 3)
    q = _numbers(node.get("rotation", [0, 0, 0, 1]), 4)
    s = _numbers(node.get("scale", [1, 1, 1]), 3)
    if t is None or q is None or s is None:
        raise doc.fail(f"nodes[{k}] has a malformed translation, rotation or scale")
    x, y, z, w = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def _numbers(value: object, n: int) -> np.ndarray | None:
    """`value` as (n,) finite float64, or None when it is not a list of n finite numbers."""
    if not isinstance(value, list) or len(value) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        return None
    a = np.asarray(value, np.float64)
    return a if np.isfinite(a).all() else None


def _mesh_nodes(doc: GltfDocument) -> list[tuple[int, int, np.ndarray]]:
    """(node, mesh, world matrix) for every node of the default scene that has a mesh."""
    nodes = doc.json.get("nodes") or []
    scenes = doc.json.get("scenes") or []
    if scenes:
        scene = doc.item("scenes", doc.json.get("scene", 0))
        roots = list(scene.get("nodes") or [])
    else:  # no scene: every node that is nobody's child is a root
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children", []) or []}
        roots = [k for k in range(len(nodes)) if k not in children]
    out, seen = [], set()
    stack = [(k, np.eye(4)) for k in reversed(roots)]
    while stack:
        k, parent = stack.pop()
        if k in seen:
            raise doc.fail(f"nodes[{k}] is reached twice: the node hierarchy is not a tree")
        seen.add(k)
        world = parent @ _node_matrix(doc, k)
        node = doc.item("nodes", k)
        if "mesh" in node:
            doc.item("meshes", node["mesh"])  # an index of a mesh, or an error naming it
            out.append((k, node["mesh"], world))
        for c in reversed(node.get("children", []) or []):
            stack.append((c, world))
    return out


def _targets_of(doc: GltfDocument, mesh_index: int) -> int:
    prims = doc.item("meshes", mesh_index).get("primitives") or []
    return max((len(p.get("targets") or []) for p in prims if isinstance(p, dict)), default=0)


def select_mesh(doc: GltfDocument, name: str | None = None) -> tuple[int, int | None, np.ndarray]:
    """(mesh, node or None, world matrix (4, 4)) of the mesh a Mimesys rig uses.

    `name` picks a mesh (or the node holding it) by name. Otherwise: the one mesh with
    morph targets; else the only mesh. Several candidates, a skinned mesh or a mesh drawn
    by several nodes are errors that say which and why.
    """
    meshes = doc.json.get("meshes")
    if not meshes:
        raise doc.fail("the file has no meshes")
    placed = _mesh_nodes(doc)
    if not placed:  # meshes but no nodes that place them: the mesh as stored
        placed = [(None, 0, np.eye(4))]
    if name is not None:
        hits = [p for p in placed if doc.item("meshes", p[1]).get("name") == name
                or (p[0] is not None and doc.item("nodes", p[0]).get("name") == name)]
        if not hits:
            names = sorted({str(doc.item("meshes", m).get("name", f"meshes[{m}]")) for _, m, _ in placed})
            raise doc.fail(f"no mesh or node named {name!r} (meshes: {', '.join(names)})")
        candidates = hits
    else:
        with_targets = [p for p in placed if _targets_of(doc, p[1])]
        candidates = with_targets or placed
    distinct = sorted({m for _, m, _ in candidates})
    if len(distinct) > 1:
        names = [str(doc.item("meshes", m).get("name", f"meshes[{m}]")) for m in distinct]
        what = "have morph targets" if name is None and any(_targets_of(doc, m) for m in distinct) else "are in the scene"
        raise doc.fail(f"{len(distinct)} meshes {what} ({', '.join(names)}): pick one by name "
                       f"(rig.toml: gltf_mesh = \"{names[0]}\")")
    uses = [p for p in candidates if p[1] == distinct[0]]
    if len(uses) > 1:
        raise doc.fail(f"meshes[{distinct[0]}] is drawn by {len(uses)} nodes "
                       f"({', '.join(f'nodes[{p[0]}]' for p in uses)}): which copy is the character is ambiguous")
    node, mesh, world = uses[0]
    if node is not None and "skin" in doc.item("nodes", node):
        raise doc.fail(f"nodes[{node}] (meshes[{mesh}]) is skinned: skins (joints, bind poses) are not "
                       "supported; export the mesh without its armature")
    return int(mesh), node, world


@dataclass
class SceneMesh:
    """The rig's mesh out of a glTF, in scene space, primitives merged.

    vertices (V, 3) float32, faces (F, 3) int32 (counter-clockwise after the transform),
    colors (V, 4) float32 linear or None, double_sided (any primitive's material says so),
    mesh / node indices, matrix (4, 4) world transform applied, blocks: per vertex block
    (primitives sharing their vertices), its first primitive's dict, vertex count and index;
    primitive_faces: (primitive index, first face, end face) of every primitive's rows of `faces`
    (what ``[[attach]] parts`` names by material: runtime.parts).
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None
    double_sided: bool
    mesh: int
    node: int | None
    matrix: np.ndarray
    blocks: list[tuple[dict, int, int]]
    primitive_faces: list[tuple[int, int, int]] = field(default_factory=list)

    @property
    def linear(self) -> np.ndarray:
        """(3, 3) linear part of the transform: how displacements (morph targets) map."""
        return self.matrix[:3, :3]


def _block_key(prim: dict) -> tuple:
    """Primitives with the same vertex data share a key (exporters split one vertex buffer into
    one primitive per material): merged, their vertices are one set, not duplicates."""
    draco = (prim.get("extensions") or {}).get(DRACO)
    if draco is not None:
        return ("draco", draco.get("bufferView"))
    return ("accessor", prim["attributes"]["POSITION"])


def _vertex_signature(prim: dict) -> tuple:
    attrs = prim.get("attributes", {})
    targets = tuple(tuple(sorted(t.items())) for t in prim.get("targets") or [])
    return attrs.get("COLOR_0"), targets


def scene_mesh(doc: GltfDocument, name: str | None = None) -> SceneMesh:
    """The mesh `select_mesh` picks, read and placed: see SceneMesh."""
    check_extensions(doc)
    mesh_index, node, world = select_mesh(doc, name)
    label = f"meshes[{mesh_index}]"
    prims = doc.item("meshes", mesh_index).get("primitives")
    if not isinstance(prims, list) or not prims:
        raise doc.fail(f"{label} has no primitives")
    blocks: dict[tuple, dict] = {}
    for k, prim in enumerate(prims):
        mode = prim.get("mode", MODE_TRIANGLES)
        if mode != MODE_TRIANGLES:
            raise doc.fail(f"{label}.primitives[{k}] has mode {mode}; only triangles (4) are supported")
        if "POSITION" not in prim.get("attributes", {}):
            raise doc.fail(f"{label}.primitives[{k}] has no POSITION attribute")
        key = _block_key(prim)
        if key in blocks:
            first = blocks[key]
            if _vertex_signature(first["prim"]) != _vertex_signature(prim):
                raise doc.fail(f"{label}.primitives[{first['k']}] and [{k}] share POSITION but not their colours "
                               "or morph targets: their shared vertices would have two values")
            first["indices"].append((k, prim))
        else:
            blocks[key] = {"k": k, "prim": prim, "indices": [(k, prim)]}
    double_sided = False
    for prim in prims:
        if "material" in prim:
            double_sided |= bool(doc.item("materials", prim["material"]).get("doubleSided", False))
    verts, faces, colors, out_blocks, prim_faces = [], [], [], [], []
    offset = n_faces = 0
    any_color = False
    for b in blocks.values():
        k, prim = b["k"], b["prim"]
        pos, decoded_faces = _positions(doc, label, k, prim)
        v = pos.shape[0]
        for kk, pr in b["indices"]:
            idx = decoded_faces if decoded_faces is not None else _indices(doc, label, kk, pr, v)
            faces.append(idx.reshape(-1, 3) + offset)
            prim_faces.append((kk, n_faces, n_faces + len(faces[-1])))
            n_faces += len(faces[-1])
        col = _colors(doc, label, k, prim, v)
        any_color |= col is not None
        verts.append(pos)
        colors.append(col if col is not None else np.ones((v, 4), np.float32))
        out_blocks.append((prim, v, k))
        offset += v
    faces_all = np.concatenate(faces)
    if faces_all.size and faces_all.max() > np.iinfo(np.int32).max:
        raise doc.fail("too many vertices for int32 faces")
    vertices = np.concatenate(verts)
    if not np.array_equal(world, np.eye(4)):  # untouched otherwise: files round-trip bit for bit
        vertices = (vertices.astype(np.float64) @ world[:3, :3].T + world[:3, 3]).astype(np.float32)
    faces_all = faces_all.astype(np.int32)
    if np.linalg.det(world[:3, :3]) < 0:  # a mirroring transform turns the winding around
        faces_all = faces_all[:, [0, 2, 1]]
    return SceneMesh(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces_all),
                     np.concatenate(colors) if any_color else None, double_sided, mesh_index, node, world,
                     out_blocks, prim_faces)


def _positions(doc: GltfDocument, label: str, k: int, prim: dict) -> tuple[np.ndarray, np.ndarray | None]:
    """POSITION (n, 3) float32 of a primitive, and its faces when Draco decoded them."""
    draco = (prim.get("extensions") or {}).get(DRACO)
    acc = doc.item("accessors", prim["attributes"]["POSITION"])
    if draco is not None:
        lib = _draco()
        if lib is None:
            raise doc.fail(f"{label}.primitives[{k}] is Draco-compressed: pip install 'mimesys[draco]' to read it")
        data, _ = doc.view_bytes(draco.get("bufferView"))
        try:
            decoded = lib.decode(bytes(data))
            pid = (draco.get("attributes") or {})["POSITION"]
            att = decoded.get_attribute_by_unique_id(pid)
            pos = np.asarray(att["data"] if isinstance(att, dict) else decoded.points, np.float32).reshape(-1, 3)
            tri = np.asarray(decoded.faces, np.int64).reshape(-1, 3)
        except Exception as exc:  # DracoPy raises several types for bad streams
            raise doc.fail(f"{label}.primitives[{k}]: the Draco data does not decode ({exc})") from None
        if pos.shape[0] != acc.get("count"):
            raise doc.fail(f"{label}.primitives[{k}]: Draco decoded {pos.shape[0]} vertices, "
                           f"the POSITION accessor says {acc.get('count')}")
        return pos, tri
    pos = doc.accessor(prim["attributes"]["POSITION"])
    if pos.shape[1] != 3:
        raise doc.fail(f"{label}.primitives[{k}] POSITION must be VEC3")
    if acc.get("componentType") != 5126 and not acc.get("normalized"):
        pos = pos.astype(np.float32)  # KHR_mesh_quantization: integers, scaled by the node
    return pos.astype(np.float32), None


def _indices(doc: GltfDocument, label: str, k: int, prim: dict, v: int) -> np.ndarray:
    if "indices" in prim:
        idx = doc.accessor(prim["indices"])
        if idx.shape[1] != 1 or idx.dtype.kind != "u":
            raise doc.fail(f"{label}.primitives[{k}] indices must be unsigned SCALAR")
        idx = idx[:, 0].astype(np.int64)
    else:  # non-indexed triangles: consecutive vertex triples
        idx = np.arange(v, dtype=np.int64)
    if idx.size % 3:
        raise doc.fail(f"{label}.primitives[{k}] has {idx.size} indices, not a multiple of 3")
    if idx.size and idx.max() >= v:
        raise doc.fail(f"{label}.primitives[{k}] index {int(idx.max())} out of range for {v} vertices")
    return idx


def _colors(doc: GltfDocument, label: str, k: int, prim: dict, v: int) -> np.ndarray | None:
    """COLOR_0 (v, 4) float32, linear as glTF defines it (VEC3 gets alpha 1)."""
    if "COLOR_0" not in prim.get("attributes", {}):
        return None
    col = doc.accessor(prim["attributes"]["COLOR_0"]).astype(np.float32)
    if col.shape != (v, 3) and col.shape != (v, 4):
        raise doc.fail(f"{label}.primitives[{k}] COLOR_0 has shape {col.shape}, expected ({v}, 3|4)")
    if col.shape[1] == 3:
        col = np.concatenate([col, np.ones((v, 1), np.float32)], axis=1)
    return col


def target_names(doc: GltfDocument, sm: SceneMesh, n: int) -> list[str] | None:
    """``extras.targetNames`` of the selected mesh: None when absent; an error when it is
    not one string per target (names would land on the wrong targets)."""
    names = (doc.item("meshes", sm.mesh).get("extras") or {}).get("targetNames")
    if names is None:
        return None
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise doc.fail(f"meshes[{sm.mesh}].extras.targetNames must be a list of strings")
    if len(names) != n:
        raise doc.fail(f"meshes[{sm.mesh}].extras.targetNames has {len(names)} names for {n} morph targets")
    return names


def sparse_target(doc: GltfDocument, sm: SceneMesh, t: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Morph target t's POSITION displacement over all vertex blocks, in scene space (the
    transform's linear part applied), as the rows that move: indices (m,) int32 into the
    scene mesh's vertices, increasing, and values (m, 3) float32. A missing POSITION moves
    nothing. What is kept is charged to the document (`GltfDocument.charge`): a thousand
    targets naming one accessor cost a thousand copies of it, and must fit the file's budget."""
    rows, values = [], []
    offset = 0
    for prim, v, k in sm.blocks:
        targets = prim.get("targets") or []
        if t >= len(targets):
            raise doc.fail(f"the primitives of meshes[{sm.mesh}] have different numbers of morph targets")
        if "POSITION" in targets[t]:
            d = doc.accessor(targets[t]["POSITION"])
            if d.shape != (v, 3):
                raise doc.fail(f"morph target {name!r} (targets[{t}] of primitive {k}) has {d.shape[0]} "
                               f"vertices, the base mesh primitive has {v}")
            moved = np.flatnonzero((d != 0).any(axis=1))
            doc.charge(moved.size * 16, f"morph target {name!r} (targets[{t}])")
            vals = d[moved].astype(np.float32)
            if not np.isfinite(vals).all():
                raise doc.fail(f"morph target {name!r} contains NaN or inf")
            rows.append(moved + offset)
            values.append(vals)
        offset += v
    idx = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    vals = np.concatenate(values) if values else np.zeros((0, 3), np.float32)
    if not np.array_equal(sm.linear, np.eye(3)):
        vals = (vals.astype(np.float64) @ sm.linear.T).astype(np.float32)
        keep = (vals != 0).any(axis=1)
        idx, vals = idx[keep], vals[keep]
    return idx.astype(np.int32), vals


def primitives(doc: GltfDocument) -> list[dict]:
    """The selected mesh's primitives (see select_mesh)."""
    return doc.item("meshes", select_mesh(doc)[0]).get("primitives")


def read_base_mesh(path: str | os.PathLike, error: type[MimesysError] = RigError, name: str | None = None):
    """The rig's mesh of a glTF/GLB (see scene_mesh): ``(vertices, faces, colors)``."""
    sm = scene_mesh(read_gltf(path, error), name)
    return sm.vertices, sm.faces, sm.colors


def base_mesh(doc: GltfDocument, name: str | None = None):
    """As read_base_mesh, for an already parsed document."""
    sm = scene_mesh(doc, name)
    return sm.vertices, sm.faces, sm.colors


# ----------------------------------------------------------------------------- writing


@dataclass
class GlbBuilder:
    """Accumulates one binary buffer, its bufferViews and accessors; 4-byte aligned throughout."""

    chunks: list[bytes] = field(default_factory=list)
    size: int = 0
    buffer_views: list[dict] = field(default_factory=list)
    accessors: list[dict] = field(default_factory=list)

    def view(self, data: np.ndarray | bytes, target: int | None = None) -> int:
        """Append bytes as a new bufferView; returns its index."""
        raw = data.tobytes() if isinstance(data, np.ndarray) else bytes(data)
        bv = {"buffer": 0, "byteOffset": self.size, "byteLength": len(raw)}
        if target is not None:
            bv["target"] = target
        self.chunks.append(raw)
        pad = (-len(raw)) % 4
        if pad:
            self.chunks.append(b"\0" * pad)
        self.size += len(raw) + pad
        self.buffer_views.append(bv)
        return len(self.buffer_views) - 1

    def accessor(self, array: np.ndarray, *, target: int | None = None, bounds: bool = False, **extra) -> int:
        """A dense accessor over a new bufferView. array: (count,) or (count, n) of a glTF dtype."""
        a = np.ascontiguousarray(array)
        n = 1 if a.ndim == 1 else a.shape[1]
        acc = {
            "bufferView": self.view(a, target),
            "componentType": DTYPE_COMPONENTS[a.dtype.newbyteorder("<")],
            "count": int(a.shape[0]),
            "type": _type_name(n),
            **extra,
        }
        if bounds:
            acc.update(_bounds(a.reshape(a.shape[0], n)))
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def sparse_accessor(self, count: int, indices_view: int | None, ictype: int, values: np.ndarray,
                        *, bounds: bool = False) -> int:
        """A float accessor of `count` VEC3 zeros with `values` (m, 3) at a sparse index bufferView."""
        m = int(values.shape[0])
        acc: dict = {"componentType": 5126, "count": int(count), "type": _type_name(values.shape[1])}
        if m:
            acc["sparse"] = {
                "count": m,
                "indices": {"bufferView": indices_view, "componentType": ictype},
                "values": {"bufferView": self.view(np.ascontiguousarray(values, "<f4"))},
            }
        if bounds:
            b = _bounds(values)
            if m < count:  # the elements not listed are zeros and count towards min/max
                b = {"min": [min(x, 0.0) for x in b["min"]], "max": [max(x, 0.0) for x in b["max"]]}
            acc.update(b)
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def glb(self, doc: dict) -> bytes:
        """The GLB bytes of `doc` (its buffers/bufferViews/accessors are filled in here)."""
        doc = dict(doc)
        if self.size:
            doc["buffers"] = [{"byteLength": self.size}]
            doc["bufferViews"] = self.buffer_views
        if self.accessors:
            doc["accessors"] = self.accessors
        js = json.dumps(doc, separators=(",", ":"), allow_nan=False, ensure_ascii=False).encode("utf-8")
        js += b" " * ((-len(js)) % 4)
        body = struct.pack("<II", len(js), CHUNK_JSON) + js
        if self.size:
            body += struct.pack("<II", self.size, CHUNK_BIN) + b"".join(self.chunks)
        return struct.pack("<III", GLB_MAGIC, 2, 12 + len(body)) + body


def _type_name(n: int) -> str:
    return {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}[n]


def _bounds(a: np.ndarray) -> dict:
    """Exact min/max per component (float32 values are exactly representable as JSON doubles)."""
    if a.shape[0] == 0:
        return {"min": [0.0] * a.shape[1], "max": [0.0] * a.shape[1]}
    cast = float if a.dtype.kind == "f" else int
    return {"min": [cast(x) for x in a.min(axis=0)], "max": [cast(x) for x in a.max(axis=0)]}


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` through a temp file in the same directory and os.replace."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes 0600 files; a library is an ordinary file (0666 less the umask)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old
