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

__all__ = [
    "COMPONENT_DTYPES",
    "GlbBuilder",
    "GltfDocument",
    "read_base_mesh",
    "read_gltf",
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


@dataclass
class GltfDocument:
    """A parsed glTF: its JSON and its loaded buffers (bytes), with the file name for messages."""

    path: Path
    json: dict
    buffers: list[bytes]
    error: type[MimesysError] = RigError

    def fail(self, problem: str) -> MimesysError:
        return self.error(f"{self.path}: {problem}")

    def item(self, kind: str, index: object) -> dict:
        """``json[kind][index]`` checked, e.g. item("accessors", 3)."""
        items = self.json.get(kind)
        if not isinstance(index, int) or isinstance(index, bool) or not isinstance(items, list):
            raise self.fail(f"{kind} index {index!r} is invalid")
        if not 0 <= index < len(items) or not isinstance(items[index], dict):
            raise self.fail(f"{kind}[{index}] does not exist (the file has {len(items)} {kind})")
        return items[index]

    def view_bytes(self, index: int) -> tuple[memoryview, int]:
        """The bytes of bufferView `index` and its byteStride (0 = tightly packed)."""
        view = self.item("bufferViews", index)
        buf = view.get("buffer")
        if not isinstance(buf, int) or not 0 <= buf < len(self.buffers):
            raise self.fail(f"bufferViews[{index}] names buffer {buf!r}, the file has {len(self.buffers)}")
        off = int(view.get("byteOffset", 0))
        length = int(view.get("byteLength", -1))
        data = self.buffers[buf]
        if off < 0 or length < 0 or off + length > len(data):
            raise self.fail(
                f"bufferViews[{index}] spans bytes {off}..{off + length} of buffer {buf}, "
                f"which has {len(data)} bytes (truncated file?)"
            )
        return memoryview(data)[off : off + length], int(view.get("byteStride", 0))

    def accessor(self, index: int) -> np.ndarray:
        """Accessor `index` as stored: (count, n) array of its component dtype, sparse applied.

        Normalized integer accessors are returned as float32 in [0, 1] / [-1, 1].
        """
        acc = self.item("accessors", index)
        ctype = acc.get("componentType")
        if ctype not in COMPONENT_DTYPES:
            raise self.fail(f"accessors[{index}] has unknown componentType {ctype!r}")
        dtype = COMPONENT_DTYPES[ctype]
        if acc.get("type") not in TYPE_SIZES:
            raise self.fail(f"accessors[{index}] has unknown type {acc.get('type')!r}")
        n = TYPE_SIZES[acc["type"]]
        if acc["type"].startswith("MAT") and dtype.itemsize < 4:
            raise self.fail(f"accessors[{index}]: matrices of 1- or 2-byte components are not supported")
        count = acc.get("count")
        if not isinstance(count, int) or count < 0:
            raise self.fail(f"accessors[{index}] has invalid count {count!r}")
        if "bufferView" in acc:
            out = self._strided(index, acc, dtype, n, count)
        else:  # no bufferView: starts as zeros (glTF 2.0 §3.6.2.3)
            out = np.zeros((count, n), dtype)
        if "sparse" in acc:
            self._apply_sparse(index, acc, out, dtype, n)
        if acc.get("normalized"):
            out = _normalize(out)
        return out

    def _strided(self, index: int, acc: dict, dtype: np.dtype, n: int, count: int) -> np.ndarray:
        data, stride = self.view_bytes(acc["bufferView"])
        elem = dtype.itemsize * n
        stride = stride or elem
        off = int(acc.get("byteOffset", 0))
        need = off + (stride * (count - 1) + elem if count else 0)
        if off < 0 or need > len(data):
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
        arr = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, dtype, count=(len(data) - off) // dtype.itemsize, offset=off),
            shape=(count, n),
            strides=(stride, dtype.itemsize),
        )
        return arr.copy()

    def _apply_sparse(self, index: int, acc: dict, out: np.ndarray, dtype: np.dtype, n: int) -> None:
        sp = acc["sparse"]
        try:
            m = int(sp["count"])
            ind, val = sp["indices"], sp["values"]
            ictype = ind.get("componentType")
        except (KeyError, TypeError, AttributeError, ValueError):
            raise self.fail(f"accessors[{index}].sparse is malformed") from None
        if ictype not in (5121, 5123, 5125) or m < 0:
            raise self.fail(f"accessors[{index}].sparse has bad indices componentType {ictype!r} or count {m}")
        idx = self._packed(index, "indices", ind, COMPONENT_DTYPES[ictype], 1, m)[:, 0].astype(np.int64)
        values = self._packed(index, "values", val, dtype, n, m)
        if m and (idx.max() >= out.shape[0] or (np.diff(idx) <= 0).any()):
            raise self.fail(
                f"accessors[{index}].sparse indices must be strictly increasing and below {out.shape[0]}"
            )
        out[idx] = values

    def _packed(self, index: int, what: str, ref: dict, dtype: np.dtype, n: int, m: int) -> np.ndarray:
        data, _ = self.view_bytes(ref.get("bufferView"))
        off = int(ref.get("byteOffset", 0))
        need = off + m * n * dtype.itemsize
        if off < 0 or need > len(data):
            raise self.fail(f"accessors[{index}].sparse.{what} needs {need} bytes, its bufferView has {len(data)}")
        return np.frombuffer(bytes(data[off:need]), dtype).reshape(m, n).copy()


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
    buffers = []
    for i, b in enumerate(doc_json.get("buffers", []) or []):
        buffers.append(_load_buffer(p, i, b, bin_chunk, error))
    doc = GltfDocument(p, doc_json, buffers, error)
    for k in range(len(doc_json.get("bufferViews", []) or [])):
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
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise error(f"{p}: not glTF: no 'asset' object in the JSON")
    if not str(doc["asset"].get("version", "")).startswith("2."):
        raise error(f"{p}: glTF version {doc['asset'].get('version')!r}, only 2.x is supported")
    return doc


def _load_buffer(p: Path, i: int, b: dict, bin_chunk: bytes | None, error: type[MimesysError]) -> bytes:
    length = int(b.get("byteLength", 0)) if isinstance(b, dict) else -1
    uri = b.get("uri") if isinstance(b, dict) else None
    if uri is None:
        if i != 0 or bin_chunk is None:
            raise error(f"{p}: buffers[{i}] has no uri and there is no GLB BIN chunk for it")
        data = bin_chunk
    elif uri.startswith("data:"):
        try:
            data = base64.b64decode(uri.split(",", 1)[1], validate=True)
        except (IndexError, ValueError):
            raise error(f"{p}: buffers[{i}] has a malformed data: URI") from None
    else:
        target = (p.parent / uri).resolve()
        if p.parent.resolve() not in target.parents:  # a library never reaches outside its folder
            raise error(f"{p}: buffers[{i}] uri {uri!r} points outside the file's directory")
        try:
            data = target.read_bytes()
        except OSError as exc:
            raise error(f"{p}: buffers[{i}] file {uri!r} cannot be read: {exc.strerror or exc}") from None
    if length < 0 or len(data) < length:
        raise error(f"{p}: buffers[{i}] should have {length} bytes but has {len(data)} (truncated file?)")
    return data[:length]


# ----------------------------------------------------------------------------- base mesh


def primitives(doc: GltfDocument) -> list[dict]:
    """The first mesh's primitives, checked to be triangle lists with POSITION."""
    meshes = doc.json.get("meshes")
    if not meshes:
        raise doc.fail("the file has no meshes")
    prims = doc.item("meshes", 0).get("primitives")
    if not isinstance(prims, list) or not prims:
        raise doc.fail("meshes[0] has no primitives")
    for k, prim in enumerate(prims):
        mode = prim.get("mode", MODE_TRIANGLES)
        if mode != MODE_TRIANGLES:
            raise doc.fail(f"meshes[0].primitives[{k}] has mode {mode}; only triangles (4) are supported")
        if "POSITION" not in prim.get("attributes", {}):
            raise doc.fail(f"meshes[0].primitives[{k}] has no POSITION attribute")
    return prims


def read_base_mesh(path: str | os.PathLike, error: type[MimesysError] = RigError):
    """The first mesh of a glTF/GLB: its primitives' accessors as stored, concatenated in order.

    Returns ``(vertices (V,3) float32, faces (F,3) int32, colors (V,4) float32 | None)``.
    Node transforms are not applied (targets are defined in the mesh's own space).
    Colors: COLOR_0 of any primitive (VEC3 gets alpha 1; primitives without it are white).
    """
    doc = read_gltf(path, error)
    return base_mesh(doc)


def base_mesh(doc: GltfDocument):
    """As read_base_mesh, for an already parsed document."""
    verts, faces, colors = [], [], []
    offset = 0
    any_color = False
    for k, prim in enumerate(primitives(doc)):
        attrs = prim["attributes"]
        pos = doc.accessor(attrs["POSITION"])
        if pos.shape[1] != 3 or doc.item("accessors", attrs["POSITION"]).get("componentType") != 5126:
            raise doc.fail(f"meshes[0].primitives[{k}] POSITION must be float VEC3")
        v = pos.shape[0]
        if "indices" in prim:
            idx = doc.accessor(prim["indices"])
            if idx.shape[1] != 1 or idx.dtype.kind != "u":
                raise doc.fail(f"meshes[0].primitives[{k}] indices must be unsigned SCALAR")
            idx = idx[:, 0].astype(np.int64)
        else:  # non-indexed triangles: consecutive vertex triples
            idx = np.arange(v, dtype=np.int64)
        if idx.size % 3:
            raise doc.fail(f"meshes[0].primitives[{k}] has {idx.size} indices, not a multiple of 3")
        if idx.size and idx.max() >= v:
            raise doc.fail(f"meshes[0].primitives[{k}] index {int(idx.max())} out of range for {v} vertices")
        col = None
        if "COLOR_0" in attrs:
            col = doc.accessor(attrs["COLOR_0"]).astype(np.float32)
            if col.shape != (v, 3) and col.shape != (v, 4):
                raise doc.fail(f"meshes[0].primitives[{k}] COLOR_0 has shape {col.shape}, expected ({v}, 3|4)")
            if col.shape[1] == 3:
                col = np.concatenate([col, np.ones((v, 1), np.float32)], axis=1)
            any_color = True
        verts.append(pos.astype(np.float32))
        faces.append(idx.reshape(-1, 3) + offset)
        colors.append(col if col is not None else np.ones((v, 4), np.float32))
        offset += v
    faces_all = np.concatenate(faces)
    if faces_all.size and faces_all.max() > np.iinfo(np.int32).max:
        raise doc.fail("too many vertices for int32 faces")
    return (
        np.concatenate(verts),
        faces_all.astype(np.int32),
        np.concatenate(colors) if any_color else None,
    )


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
