"""Mesh loading keeps the file's vertex order; every bad mesh raises RigError naming file and problem."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from runtime.errors import RigError
from runtime.gltf import read_base_mesh
from runtime.mesh import load_mesh, read_obj_positions

MIXED_OBJ = """# a quad, a triangle and a pentagon, with uv/normal references
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vn 0 0 1
v 2 0 0
v 2 1 0
v 3 0.5 0
f 1/1/1 2/2/1 3/3/1 4/1/1
f 2//1 5//1 6//1
f 5/1 7/2 6/3 3/1 2/2
f -1 -2 -3
"""


def test_obj_keeps_vertex_order_and_fan_triangulates(tmp_path):
    p = tmp_path / "mixed.obj"
    p.write_text(MIXED_OBJ)
    m = load_mesh(p)
    np.testing.assert_array_equal(
        m.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0.5, 0]]
    )
    np.testing.assert_array_equal(
        m.faces,
        [[0, 1, 2], [0, 2, 3],  # quad 1 2 3 4
         [1, 4, 5],  # triangle with v//vn
         [4, 6, 5], [4, 5, 2], [4, 2, 1],  # pentagon 5 7 6 3 2
         [6, 5, 4]],  # negative indices count back from the last vertex
    )
    assert m.d_max == pytest.approx(np.sqrt(9 + 1))
    np.testing.assert_array_equal(read_obj_positions(p), m.vertices)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", r"the mesh file is empty"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"the mesh has no faces"),
        ("# nothing\nf 1 2 3\n", r"no vertices \('v' lines\)"),
        ("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", r"vertex 1 is not finite"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", r":4: face index 9 names no vertex \(the file has 3 vertices\)"),
        ("v 0 0\nf 1 2 3\n", r":1: bad vertex line 'v 0 0'"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n", r":4: bad face index 'x'"),
    ],
    ids=["empty", "no-faces", "no-vertices", "nan", "index-out-of-range", "bad-vertex", "bad-index"],
)
def test_bad_obj(tmp_path, text, message):
    p = tmp_path / "bad.obj"
    p.write_text(text)
    with pytest.raises(RigError, match=message) as exc:
        load_mesh(p)
    assert str(p) in str(exc.value)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(RigError, match="mesh file not found"):
        load_mesh(tmp_path / "none.obj")
    (tmp_path / "m.stl").write_text("solid")
    with pytest.raises(RigError, match=r"unknown mesh format '.stl'"):
        load_mesh(tmp_path / "m.stl")


def test_ply_keeps_vertex_order(tmp_path):
    p = tmp_path / "m.ply"
    # vertex 2 duplicates vertex 0's position: a merging loader would drop it
    p.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
                 "0 0 0\n1 0 0\n0 0 0\n0 1 0\n3 0 1 3\n3 1 2 3\n")
    m = load_mesh(p)
    np.testing.assert_array_equal(m.vertices, [[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(m.faces, [[0, 1, 3], [1, 2, 3]])


# ----------------------------------------------------------------------------- glTF


def make_glb(primitives: list[dict], arrays: list[np.ndarray], extra_json: dict | None = None) -> bytes:
    """A GLB whose accessor i is arrays[i] (tightly packed, one bufferView each)."""
    blob, views, accs = b"", [], []
    ctypes = {np.dtype("float32"): 5126, np.dtype("uint8"): 5121, np.dtype("uint16"): 5123, np.dtype("uint32"): 5125}
    for a in arrays:
        blob += b"\0" * ((-len(blob)) % 4)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes})
        blob += a.tobytes()
        n = 1 if a.ndim == 1 else a.shape[1]
        acc = {"bufferView": len(views) - 1, "componentType": ctypes[a.dtype], "count": len(a),
               "type": {1: "SCALAR", 3: "VEC3", 4: "VEC4"}[n]}
        if a.dtype != np.float32 and n > 1:
            acc["normalized"] = True
        if n == 3 and a.dtype == np.float32:
            acc["min"], acc["max"] = a.min(0).tolist(), a.max(0).tolist()
        accs.append(acc)
    blob += b"\0" * ((-len(blob)) % 4)
    doc = {"asset": {"version": "2.0"}, "meshes": [{"primitives": primitives}], "accessors": accs,
           "bufferViews": views, "buffers": [{"byteLength": len(blob)}], **(extra_json or {})}
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)


def test_gltf_primitives_concatenate_in_order_with_colors(tmp_path):
    quad = np.array([[5, 5, 5], [6, 5, 5], [6, 6, 5], [5, 6, 5]], np.float32)
    c16 = np.array([[65535, 0, 0, 65535]] * 4, np.uint16)
    c8 = np.array([[255, 128, 0]] * 3, np.uint8)  # VEC3: alpha becomes 1
    glb = make_glb(
        [{"attributes": {"POSITION": 0, "COLOR_0": 2}, "indices": 1},
         {"attributes": {"POSITION": 3, "COLOR_0": 4}, "indices": 5, "mode": 4}],
        [quad, np.array([0, 1, 2, 0, 2, 3], np.uint16), c16, TRI, c8, np.array([2, 1, 0], np.uint32)],
    )
    (tmp_path / "m.glb").write_bytes(glb)
    v, f, c = read_base_mesh(tmp_path / "m.glb")
    np.testing.assert_array_equal(v, np.concatenate([quad, TRI]))
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [6, 5, 4]])
    np.testing.assert_allclose(c[:4], [[1, 0, 0, 1]] * 4)
    np.testing.assert_allclose(c[4:], [[1, 128 / 255, 0, 1]] * 3, atol=1e-7)
    m = load_mesh(tmp_path / "m.glb")
    assert m.n_vertices == 7 and m.colors.shape == (7, 4)


def test_gltf_non_indexed_triangles(tmp_path):
    (tmp_path / "m.glb").write_bytes(make_glb([{"attributes": {"POSITION": 0}}], [TRI]))
    _, f, c = read_base_mesh(tmp_path / "m.glb")
    np.testing.assert_array_equal(f, [[0, 1, 2]])
    assert c is None


@pytest.mark.parametrize(
    "prims, arrays, message",
    [
        ([{"attributes": {"POSITION": 0}, "mode": 1}], [TRI], r"primitives\[0\] has mode 1; only triangles"),
        ([{"attributes": {"POSITION": 0}, "indices": 1}], [TRI, np.array([0, 1, 5], np.uint16)],
         r"index 5 out of range for 3 vertices"),
        ([{"attributes": {"NORMAL": 0}}], [TRI], r"has no POSITION attribute"),
        ([], [TRI], r"meshes\[0\] has no primitives"),
    ],
    ids=["lines", "index-out-of-range", "no-position", "no-primitives"],
)
def test_bad_gltf(tmp_path, prims, arrays, message):
    p = tmp_path / "bad.glb"
    p.write_bytes(make_glb(prims, arrays))
    with pytest.raises(RigError, match=message) as exc:
        load_mesh(p)
    assert str(p) in str(exc.value)


def test_truncated_and_foreign_bytes(tmp_path):
    good = make_glb([{"attributes": {"POSITION": 0}}], [TRI])
    p = tmp_path / "t.glb"
    p.write_bytes(good[:-8])
    with pytest.raises(RigError, match=r"t.glb: truncated GLB"):
        load_mesh(p)
    p.write_bytes(b"PK\x03\x04" + good[4:])
    with pytest.raises(RigError, match=r"t.glb: not a GLB file \(magic b'PK\\x03\\x04'"):
        load_mesh(p)


def test_gltf_json_with_data_uri_and_nan(tmp_path):
    import base64

    bad = TRI.copy()
    bad[1, 0] = np.nan
    doc = {"asset": {"version": "2.0"},
           "buffers": [{"byteLength": bad.nbytes,
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(bad.tobytes()).decode()}],
           "bufferViews": [{"buffer": 0, "byteLength": bad.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]}
    p = tmp_path / "m.gltf"
    p.write_text(json.dumps(doc))
    with pytest.raises(RigError, match=r"m.gltf: vertex 1 is not finite"):
        load_mesh(p)


def test_external_buffer_may_not_escape_the_directory(tmp_path):
    doc = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": 36, "uri": "../secret.bin"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]}
    p = tmp_path / "m.gltf"
    p.write_text(json.dumps(doc))
    with pytest.raises(RigError, match=r"points outside the file's directory"):
        load_mesh(p)


def _glb_from(doc: dict, blob: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    blob += b"\0" * ((-len(blob)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def test_interleaved_attributes_and_sparse_over_dense(tmp_path):
    # POSITION and NORMAL interleaved with byteStride 24; a morph target that is a dense
    # accessor with a sparse override on top (both allowed by glTF 2.0)
    normals = np.tile(np.array([[0, 0, 1]], np.float32), (3, 1))
    inter = np.concatenate([TRI, normals], axis=1).astype(np.float32)  # (3, 6)
    dense = np.full((3, 3), 0.5, np.float32)
    idx = np.array([2], np.uint32)
    val = np.array([[9, 8, 7]], np.float32)
    blob = inter.tobytes() + dense.tobytes() + idx.tobytes() + val.tobytes()
    o1, o2, o3 = inter.nbytes, inter.nbytes + dense.nbytes, inter.nbytes + dense.nbytes + 4
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob) + (-len(blob)) % 4}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": inter.nbytes, "byteStride": 24},
                        {"buffer": 0, "byteOffset": o1, "byteLength": dense.nbytes},
                        {"buffer": 0, "byteOffset": o2, "byteLength": 4},
                        {"buffer": 0, "byteOffset": o3, "byteLength": 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 0, "byteOffset": 12, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3",
                       "sparse": {"count": 1, "indices": {"bufferView": 2, "componentType": 5125},
                                  "values": {"bufferView": 3}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "targets": [{"POSITION": 2}]}],
                    "extras": {"targetNames": ["t"]}}],
    }
    (tmp_path / "i.glb").write_bytes(_glb_from(doc, blob))
    v, _, _ = read_base_mesh(tmp_path / "i.glb")
    np.testing.assert_array_equal(v, TRI)
    from runtime.library import read_library

    t = read_library(tmp_path / "i.glb")["t"]
    np.testing.assert_array_equal(t.indices, [0, 1, 2])
    np.testing.assert_array_equal(t.offsets[0], [[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [9, 8, 7]])
