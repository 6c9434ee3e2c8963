"""glTF files written by other tools (built here with pygltflib, no Mimesys extras) read as libraries."""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest

from runtime.errors import LibraryError
from runtime.library import read_library_file, write_library

# two primitives (a quad and a triangle), 7 vertices in all, written the way exporters do
P0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
I0 = np.array([0, 1, 2, 0, 2, 3], np.uint16)
P1 = np.array([[2, 0, 0], [3, 0, 0], [2, 1, 0]], np.float32)
I1 = np.array([0, 1, 2], np.uint16)


def build_gltf(path, targets0, targets1, names=None, sparse_first=False, colors=None):
    """A GLB with dense morph targets (lists of (V_k, 3) arrays per primitive).

    sparse_first: target 0 of primitive 0 is written as a sparse accessor instead.
    colors: optional (4, 4) uint8 COLOR_0 (normalized) for primitive 0.
    """
    blob = bytearray()
    views, accessors = [], []

    def add(arr, acc_type, ctype, bounds=False, normalized=False):
        while len(blob) % 4:
            blob.append(0)
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=arr.nbytes))
        blob.extend(arr.tobytes())
        a = pygltflib.Accessor(bufferView=len(views) - 1, componentType=ctype, count=len(arr), type=acc_type,
                               normalized=normalized or None)
        if bounds:
            a.min, a.max = arr.min(axis=0).tolist(), arr.max(axis=0).tolist()
        accessors.append(a)
        return len(accessors) - 1

    def add_sparse(arr):
        nz = np.flatnonzero((arr != 0).any(axis=1)).astype(np.uint16)
        while len(blob) % 4:
            blob.append(0)
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=nz.nbytes))
        blob.extend(nz.tobytes())
        iv = len(views) - 1
        while len(blob) % 4:
            blob.append(0)
        vals = arr[nz.astype(int)]
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=vals.nbytes))
        blob.extend(vals.tobytes())
        sp = pygltflib.Sparse(count=len(nz), indices=pygltflib.AccessorSparseIndices(bufferView=iv, componentType=5123),
                              values=pygltflib.AccessorSparseValues(bufferView=len(views) - 1))
        accessors.append(pygltflib.Accessor(byteOffset=None, componentType=5126, count=len(arr), type="VEC3", sparse=sp,
                                            min=np.minimum(arr.min(0), 0).tolist(), max=np.maximum(arr.max(0), 0).tolist()))
        return len(accessors) - 1

    prims = []
    for k, (p, i, tg) in enumerate(((P0, I0, targets0), (P1, I1, targets1))):
        attrs = pygltflib.Attributes(POSITION=add(p, "VEC3", 5126, bounds=True))
        if k == 0 and colors is not None:
            attrs.COLOR_0 = add(colors, "VEC4", 5121, normalized=True)
        tlist = []
        for t, d in enumerate(tg):
            d = np.asarray(d, np.float32)
            acc = add_sparse(d) if (sparse_first and k == 0 and t == 0) else add(d, "VEC3", 5126, bounds=True)
            tlist.append({"POSITION": acc})
        prims.append(pygltflib.Primitive(attributes=attrs, indices=add(i, "SCALAR", 5123), targets=tlist or None))
    mesh = pygltflib.Mesh(primitives=prims, weights=[0.0] * len(targets0) or None)
    if names is not None:
        mesh.extras = {"targetNames": names}
    g = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator="hand-made test exporter"),
        scene=0, scenes=[pygltflib.Scene(nodes=[0])], nodes=[pygltflib.Node(mesh=0)], meshes=[mesh],
        buffers=[pygltflib.Buffer(byteLength=len(blob))], bufferViews=views, accessors=accessors,
    )
    g.set_binary_blob(bytes(blob))
    g.save_binary(str(path))


def dense(v, rows: dict) -> np.ndarray:
    d = np.zeros((v, 3), np.float32)
    for i, x in rows.items():
        d[i] = x
    return d


def test_dense_targets_without_names_become_linear_motions(tmp_path):
    a0, a1 = dense(4, {1: (0, 0, 0.5)}), dense(3, {2: (0.25, 0, 0)})
    b0, b1 = dense(4, {0: (0, -1, 0), 3: (0, 0, 2)}), dense(3, {})
    build_gltf(tmp_path / "f.glb", [a0, b0], [a1, b1])
    f = read_library_file(tmp_path / "f.glb")
    assert f.version is None and f.generator == "hand-made test exporter"
    assert f.mesh.n_vertices == 7 and f.mesh.n_faces == 3
    np.testing.assert_array_equal(f.mesh.vertices, np.concatenate([P0, P1]))
    np.testing.assert_array_equal(f.mesh.faces, [[0, 1, 2], [0, 2, 3], [4, 5, 6]])  # primitive 1 offset by 4
    lib = f.library
    assert lib.names == ["target_0", "target_1"]
    assert [m.segments for m in lib] == [1, 1]
    np.testing.assert_array_equal(lib["target_0"].indices, [1, 6])
    np.testing.assert_array_equal(lib["target_0"].offsets[0], [[0, 0, 0.5], [0.25, 0, 0]])
    np.testing.assert_array_equal(lib["target_1"].indices, [0, 3])
    np.testing.assert_array_equal(lib.displacement([1.0, 0.5]), np.concatenate([a0 + 0.5 * b0, a1 + 0.5 * b1]))


def test_sparse_targets_and_target_names(tmp_path):
    a0, a1 = dense(4, {2: (1, 2, 3)}), dense(3, {0: (0, 0, -1)})
    b0, b1 = dense(4, {1: (0.5, 0, 0)}), dense(3, {})
    build_gltf(tmp_path / "f.glb", [a0, b0], [a1, b1], names=["mouthSmile_L", "Key 1"], sparse_first=True)
    lib = read_library_file(tmp_path / "f.glb").library
    assert lib.names == ["mouthSmile_L", "Key_1"]
    assert lib["Key_1"].meta == {"gltf_name": "Key 1"}
    np.testing.assert_array_equal(lib["mouthSmile_L"].indices, [2, 4])
    np.testing.assert_array_equal(lib["mouthSmile_L"].offsets[0], [[1, 2, 3], [0, 0, -1]])


def test_segment_targets_are_grouped_into_one_polyline_motion(tmp_path):
    inc1, inc2 = dense(4, {0: (1, 0, 0)}), dense(4, {0: (0, 1, 0), 1: (0, 0, 1)})
    z = dense(3, {})
    build_gltf(tmp_path / "f.glb", [dense(4, {3: (1, 1, 1)}), inc1, inc2], [z, z, z],
               names=["blink", "jaw#1/2", "jaw#2/2"])
    lib = read_library_file(tmp_path / "f.glb").library
    assert lib.names == ["blink", "jaw"]
    jaw = lib["jaw"]
    assert jaw.segments == 2
    np.testing.assert_array_equal(jaw.indices, [0, 1])
    np.testing.assert_array_equal(jaw.offsets, [[[1, 0, 0], [0, 0, 0]], [[1, 1, 0], [0, 0, 1]]])  # cumulative
    np.testing.assert_allclose(jaw.evaluate(0.75), [[1, 0.5, 0], [0, 0, 0.5]])


def test_foreign_library_rewritten_by_us_round_trips(tmp_path):
    build_gltf(tmp_path / "f.glb", [dense(4, {1: (0, 0, 0.5)})], [dense(3, {2: (0.25, 0, 0)})], names=["a"])
    f = read_library_file(tmp_path / "f.glb")
    write_library(tmp_path / "ours.glb", f.library, f.mesh)
    g = read_library_file(tmp_path / "ours.glb")
    assert g.version == 1
    assert g.library["a"].offsets.tobytes() == f.library["a"].offsets.tobytes()


def test_normalized_uint8_colors(tmp_path):
    col = np.array([[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 0], [51, 102, 153, 204]], np.uint8)
    build_gltf(tmp_path / "c.glb", [], [], colors=col)
    f = read_library_file(tmp_path / "c.glb")
    assert len(f.library) == 0
    np.testing.assert_allclose(f.mesh.colors[:4], col / 255.0, atol=1e-7)
    np.testing.assert_array_equal(f.mesh.colors[4:], np.ones((3, 4)))  # primitive without colors: white


def test_duplicate_target_names(tmp_path):
    build_gltf(tmp_path / "d.glb", [dense(4, {0: (1, 0, 0)}), dense(4, {1: (1, 0, 0)})],
               [dense(3, {}), dense(3, {})], names=["smile", "smile"])
    with pytest.raises(LibraryError, match=r"d.glb: duplicate morph target name 'smile' \(target 1\)"):
        read_library_file(tmp_path / "d.glb")


def test_target_vertex_count_differs_from_the_base_mesh(tmp_path):
    build_gltf(tmp_path / "n.glb", [np.zeros((5, 3), np.float32)], [dense(3, {})], names=["big"])
    with pytest.raises(LibraryError, match=r"n.glb: morph target 'big' \(targets\[0\] of primitive 0\) has 5 "
                                           r"vertices, the base mesh primitive has 4"):
        read_library_file(tmp_path / "n.glb")


def test_primitives_with_different_target_counts(tmp_path):
    build_gltf(tmp_path / "u.glb", [dense(4, {0: (1, 0, 0)})], [], names=None)
    with pytest.raises(LibraryError, match=r"different numbers of morph targets: \[1, 0\]"):
        read_library_file(tmp_path / "u.glb")


def test_incomplete_segment_group(tmp_path):
    build_gltf(tmp_path / "g.glb", [dense(4, {0: (1, 0, 0)})], [dense(3, {})], names=["jaw#2/3"])
    with pytest.raises(LibraryError, match=r"motion 'jaw': targets \[2\] of 3 segments"):
        read_library_file(tmp_path / "g.glb")
