"""Library files: bit-exact round trips, what a glTF viewer sees, foreign files, bad input.

The viewer check reads our GLB with pygltflib (not our reader) and applies the glTF
morph rule ``POSITION + Σ weight_i · target_i`` with segment weights computed here
from docs/architecture.md ("Merging"), against a float64 evaluation of the polyline written here from the
definition: so neither the writer nor runtime.motion checks itself.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from runtime.errors import LibraryError
from runtime.library import read_library, read_library_file, read_library_with_mesh, write_library
from runtime.mesh import Mesh
from runtime.motion import BasicMotion, Library

# ----------------------------------------------------------------------------- fixtures


def grid_mesh(n: int = 12, colors: bool = False, seed: int = 0) -> Mesh:
    """An n×n vertex height-field grid, rows in file order, two triangles per cell."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    z = 0.1 * np.sin(x) * np.cos(y)
    verts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    col = rng.random((n * n, 4)).astype(np.float32) if colors else None
    return Mesh(verts, faces, colors=col, name="grid")


def random_motion(rng, name, v, m, s, normals=False, clamp=(0.0, 1.0), meta=None) -> BasicMotion:
    idx = np.sort(rng.choice(v, m, replace=False))
    off = rng.normal(scale=0.3, size=(s, m, 3))
    nrm = rng.normal(scale=0.1, size=(s, m, 3)) if normals else None
    return BasicMotion(name, idx, off, nrm, clamp=clamp, meta=meta or {})


def sample_library(mesh: Mesh, seed: int = 1) -> Library:
    rng = np.random.default_rng(seed)
    v = mesh.n_vertices
    lib = Library(v, meta={"rig": "grid", "note": "ünïcode"})
    lib.add(random_motion(rng, "jaw_open", v, 30, 1))
    lib.add(random_motion(rng, "brow_raise_l", v, 17, 4, clamp=(-0.5, 1.5),
                          meta={"genome": [[0.1, 0.2, 0.3]], "line": "brow_l", "material": {"mu": 2.0}}))
    lib.add(random_motion(rng, "smile", v, 40, 4, normals=True))
    lib.add(random_motion(rng, "all", v, v, 2))  # support = every vertex
    lib.add(BasicMotion("rest", np.zeros(0, np.int32), np.zeros((3, 0, 3))))  # empty support
    return lib


def assert_same_motion(a: BasicMotion, b: BasicMotion) -> None:
    assert a.name == b.name
    assert a.indices.dtype == b.indices.dtype == np.int32
    assert np.array_equal(a.indices, b.indices)
    assert a.offsets.dtype == b.offsets.dtype == np.float32
    assert a.offsets.tobytes() == b.offsets.tobytes()  # bit-exact, -0.0 included
    assert (a.normal_offsets is None) == (b.normal_offsets is None)
    if a.normal_offsets is not None:
        assert a.normal_offsets.tobytes() == b.normal_offsets.tobytes()
    assert a.clamp == b.clamp
    assert a.meta == b.meta


def reference_evaluate(samples: np.ndarray, w: float, clamp: tuple[float, float]) -> np.ndarray:
    """(m, 3) float64 p(w) straight from docs/architecture.md: clamp, then piecewise-linear through
    0, p(1/S), ..., p(1), with the first/last segment extended outside [0, 1]."""
    s = samples.shape[0]
    pts = np.concatenate([np.zeros((1,) + samples.shape[1:]), samples.astype(np.float64)])
    w = min(max(w, clamp[0]), clamp[1])
    k = min(max(int(np.floor(w * s)), 0), s - 1)
    t = w * s - k
    return pts[k] + t * (pts[k + 1] - pts[k])


# ----------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("colors", [False, True])
def test_round_trip_is_bit_exact(tmp_path, colors):
    mesh = grid_mesh(colors=colors)
    lib = sample_library(mesh)
    out = tmp_path / "lib.glb"
    write_library(out, lib, mesh, extras={"take": "t1", "n": 3})
    f = read_library_file(out)
    assert f.version == 1 and f.extras == {"take": "t1", "n": 3}
    assert f.library.meta == lib.meta
    assert f.library.names == lib.names
    for a, b in zip(lib, f.library):
        assert_same_motion(a, b)
    assert f.mesh.vertices.tobytes() == mesh.vertices.tobytes()
    assert np.array_equal(f.mesh.faces, mesh.faces)
    if colors:
        assert f.mesh.colors.tobytes() == mesh.colors.tobytes()
    else:
        assert f.mesh.colors is None


def test_round_trip_survives_float32_rounding_of_increments(tmp_path):
    # 1e8 then 1.0: the float32 increment 1 - 1e8 does not add back to 1.0 exactly,
    # so the writer must keep the samples themselves.
    mesh = grid_mesh(4)
    off = np.array([[[1e8, 3.0, -0.0]], [[1.0, 3.0, 0.0]]], np.float32)
    assert np.float32(off[0, 0, 0]) + (off[1, 0, 0] - off[0, 0, 0]) != off[1, 0, 0]
    lib = Library(mesh.n_vertices, [BasicMotion("big", [5], off)])
    write_library(tmp_path / "l.glb", lib, mesh)
    assert_same_motion(lib["big"], read_library(tmp_path / "l.glb")["big"])


def test_large_mesh_uses_32bit_sparse_indices(tmp_path):
    mesh = grid_mesh(260)  # 67600 vertices > 65535
    rng = np.random.default_rng(3)
    lib = Library(mesh.n_vertices, [random_motion(rng, "far", mesh.n_vertices, 500, 2)])
    lib["far"].indices[-1] = mesh.n_vertices - 1  # still sorted: the last vertex id needs 32 bits
    write_library(tmp_path / "big.glb", lib, mesh)
    assert_same_motion(lib["far"], read_library(tmp_path / "big.glb")["far"])


def test_empty_library_is_a_plain_mesh(tmp_path):
    mesh = grid_mesh(colors=True)
    write_library(tmp_path / "mesh.glb", Library(mesh.n_vertices), mesh)
    got_mesh, got = read_library_with_mesh(tmp_path / "mesh.glb")
    assert len(got) == 0
    doc = read_library_file(tmp_path / "mesh.glb").document.json
    assert "targets" not in doc["meshes"][0]["primitives"][0]
    assert got_mesh.vertices.tobytes() == mesh.vertices.tobytes()
    from runtime.mesh import load_mesh

    loaded = load_mesh(tmp_path / "mesh.glb")  # the rig's mesh loader reads it too
    assert np.array_equal(loaded.faces, mesh.faces) and loaded.colors.tobytes() == mesh.colors.tobytes()


def test_write_is_atomic_and_leaves_no_temp_files(tmp_path):
    mesh = grid_mesh()
    out = tmp_path / "lib.glb"
    write_library(out, sample_library(mesh), mesh)
    before = out.read_bytes()
    bad = Library(mesh.n_vertices, [BasicMotion("x", [1], [[0.0, 1.0, 0.0]], meta={"f": object()})])
    with pytest.raises(LibraryError, match="JSON"):
        write_library(out, bad, mesh)
    assert out.read_bytes() == before  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.glb"]


def test_write_rejects_a_library_for_another_mesh(tmp_path):
    mesh = grid_mesh()
    with pytest.raises(LibraryError, match=r"library is for 10 vertices but the mesh has 144"):
        write_library(tmp_path / "x.glb", Library(10), mesh)


# ----------------------------------------------------------------------------- what a viewer sees


def _viewer_positions(path, weights: np.ndarray) -> np.ndarray:
    """POSITION + Σ weights[i]·target_i, read with pygltflib (dense and sparse accessors)."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()

    def view(bv_index, dtype, count, ncomp, offset=0):
        bv = g.bufferViews[bv_index]
        start = (bv.byteOffset or 0) + offset
        return np.frombuffer(blob, dtype, count * ncomp, start).reshape(count, ncomp).astype(np.float64)

    def accessor(i):
        a = g.accessors[i]
        out = np.zeros((a.count, 3)) if a.bufferView is None else view(a.bufferView, "<f4", a.count, 3, a.byteOffset or 0)
        if a.sparse is not None:
            it = {5121: "<u1", 5123: "<u2", 5125: "<u4"}[a.sparse.indices.componentType]
            idx = view(a.sparse.indices.bufferView, it, a.sparse.count, 1, a.sparse.indices.byteOffset or 0)
            val = view(a.sparse.values.bufferView, "<f4", a.sparse.count, 3, a.sparse.values.byteOffset or 0)
            out[idx[:, 0].astype(int)] = val
        return out

    prim = g.meshes[0].primitives[0]
    pos = accessor(prim.attributes.POSITION)
    for w, tgt in zip(weights, prim.targets):
        pos = pos + w * accessor(tgt["POSITION"])
    return pos


def _segment_weights_from_design(w: float, s: int) -> list[float]:
    out = []
    for j in range(1, s + 1):
        x = s * w - (j - 1)
        lo = -np.inf if j == 1 else 0.0
        hi = np.inf if j == s else 1.0
        out.append(min(max(x, lo), hi))
    return out


def test_a_gltf_viewer_reproduces_every_motion(tmp_path):
    mesh = grid_mesh()
    lib = sample_library(mesh)
    out = tmp_path / "lib.glb"
    write_library(out, lib, mesh)
    rng = np.random.default_rng(7)
    for _ in range(5):
        w = rng.uniform(-0.8, 1.8, len(lib))  # extrapolation and clamps included
        tw = []
        ref = mesh.vertices.astype(np.float64).copy()
        for motion, wk in zip(lib, w):
            wk = min(max(wk, motion.clamp[0]), motion.clamp[1])  # the runtime clamps before the GPU sums
            tw += _segment_weights_from_design(wk, motion.segments)
            ref[motion.indices] += reference_evaluate(motion.offsets, wk, (-np.inf, np.inf))
        got = _viewer_positions(out, np.array(tw))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5 * mesh.d_max)


def test_target_names_and_weights_in_the_file(tmp_path):
    mesh = grid_mesh()
    lib = sample_library(mesh)
    write_library(tmp_path / "l.glb", lib, mesh)
    doc = read_library_file(tmp_path / "l.glb").document.json
    names = doc["meshes"][0]["extras"]["targetNames"]
    assert names[:6] == ["jaw_open", "brow_raise_l#1/4", "brow_raise_l#2/4", "brow_raise_l#3/4",
                         "brow_raise_l#4/4", "smile#1/4"]
    assert doc["meshes"][0]["weights"] == [0.0] * len(names) == [0.0] * 14
    prim = doc["meshes"][0]["primitives"][0]
    for tgt in prim["targets"]:
        assert set(tgt) == {"POSITION", "NORMAL"}  # every target has the same attribute set
        acc = doc["accessors"][tgt["POSITION"]]
        assert "bufferView" not in acc and "min" in acc and "max" in acc
    block = doc["extras"]["mimesys"]
    assert block["version"] == 1
    assert [m["support"] for m in block["motions"]] == [30, 17, 40, 144, 0]
    assert [m["normals"] for m in block["motions"]] == ["computed", "computed", "stored", "computed", "computed"]


def test_computed_normal_targets_match_the_displaced_mesh(tmp_path):
    mesh = grid_mesh()
    rng = np.random.default_rng(2)
    motion = random_motion(rng, "m", mesh.n_vertices, 10, 2)
    write_library(tmp_path / "l.glb", Library(mesh.n_vertices, [motion]), mesh)
    doc = read_library_file(tmp_path / "l.glb").document
    prim = doc.json["meshes"][0]["primitives"][0]
    n = doc.accessor(prim["attributes"]["NORMAL"]).astype(np.float64)
    from runtime.mesh import vertex_normals

    for j in range(2):
        n = n + doc.accessor(prim["targets"][j]["NORMAL"])
        displaced = mesh.vertices.astype(np.float64)
        displaced[motion.indices] += motion.offsets[j]
        np.testing.assert_allclose(n, vertex_normals(displaced, mesh.faces), atol=1e-5)


# ----------------------------------------------------------------------------- evaluation reference


def test_evaluation_matches_the_definition_after_a_round_trip(tmp_path):
    mesh = grid_mesh()
    lib = sample_library(mesh)
    write_library(tmp_path / "l.glb", lib, mesh)
    got = read_library(tmp_path / "l.glb")
    rng = np.random.default_rng(11)
    scale = max(float(np.abs(m.offsets).max()) for m in got if m.support)
    for _ in range(20):
        w = rng.uniform(-1.0, 2.0, len(got))
        ref = np.zeros((mesh.n_vertices, 3))
        for motion, wk in zip(got, w):
            val = reference_evaluate(motion.offsets, wk, motion.clamp)
            ref[motion.indices] += val
            # evaluate() sums float32 increments: float32 rounding (~1e-7 relative) is all it may differ by
            np.testing.assert_allclose(motion.evaluate(wk), val, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(got.displacement(w), ref, rtol=0, atol=1e-6 * scale)
    # at the sample points the motion is exactly its samples
    b = got["brow_raise_l"]
    for j in range(1, 5):
        np.testing.assert_allclose(b.evaluate(j / 4), b.offsets[j - 1], rtol=0, atol=1e-6 * scale)
    np.testing.assert_array_equal(b.evaluate(-5.0), b.evaluate(-0.5))  # clamp (-0.5, 1.5)
    np.testing.assert_array_equal(got["jaw_open"].evaluate(3.0), got["jaw_open"].offsets[0])  # clamp (0, 1), S=1


# ----------------------------------------------------------------------------- errors


def _written(tmp_path) -> bytes:
    mesh = grid_mesh()
    write_library(tmp_path / "ok.glb", sample_library(mesh), mesh)
    return (tmp_path / "ok.glb").read_bytes()


def _rewrite_json(raw: bytes, edit) -> bytes:
    """A GLB with its JSON chunk edited by `edit(doc)` (BIN chunk unchanged)."""
    jlen = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + jlen])
    edit(doc)
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    rest = raw[20 + jlen :]
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda raw: raw[: len(raw) // 2], r"truncated GLB: the header says \d+ bytes, the file has \d+"),
        (lambda raw: raw[:10], r"truncated GLB \(10 bytes"),
        (lambda raw: b"GLTF" + raw[4:], r"not a GLB file \(magic b'GLTF'"),
        (lambda raw: b"", r"the file is empty"),
        (lambda raw: raw[:20] + b"{ not json" + raw[30:], r"not glTF: the JSON does not parse"),
    ],
    ids=["truncated", "tiny", "magic", "empty", "json"],
)
def test_corrupt_files_raise_library_error_naming_the_file(tmp_path, mutate, message):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(mutate(_written(tmp_path)))
    with pytest.raises(LibraryError, match=message) as exc:
        read_library(bad)
    assert str(bad) in str(exc.value)


def test_accessor_out_of_bounds(tmp_path):
    def edit(doc):
        doc["accessors"][0]["count"] += 1000  # POSITION claims more vertices than its bufferView holds

    bad = tmp_path / "bad.glb"
    bad.write_bytes(_rewrite_json(_written(tmp_path), edit))
    with pytest.raises(LibraryError, match=r"accessors\[0\] needs \d+ bytes of bufferViews\[0\].*out of bounds"):
        read_library(bad)


def test_bufferview_beyond_the_buffer(tmp_path):
    def edit(doc):
        doc["bufferViews"][-1]["byteLength"] += 64

    bad = tmp_path / "bad.glb"
    bad.write_bytes(_rewrite_json(_written(tmp_path), edit))
    with pytest.raises(LibraryError, match=r"bufferViews\[\d+\] spans bytes .* \(truncated file\?\)"):
        read_library(bad)


def test_newer_format_version_is_refused(tmp_path):
    bad = tmp_path / "new.glb"
    bad.write_bytes(_rewrite_json(_written(tmp_path), lambda d: d["extras"]["mimesys"].update(version=99)))
    with pytest.raises(LibraryError, match="format version 99 is newer"):
        read_library(bad)


def test_target_names_that_disagree_with_the_description(tmp_path):
    def edit(doc):
        doc["meshes"][0]["extras"]["targetNames"][2] = "something_else"

    bad = tmp_path / "bad.glb"
    bad.write_bytes(_rewrite_json(_written(tmp_path), edit))
    with pytest.raises(LibraryError, match=r"target 2 is named 'something_else', expected 'brow_raise_l#2/4'"):
        read_library(bad)


def test_duplicate_motion_names_in_our_own_file(tmp_path):
    def edit(doc):  # motion 0 (S=1) takes the name of motion 2
        doc["extras"]["mimesys"]["motions"][0]["name"] = "smile"
        doc["meshes"][0]["extras"]["targetNames"][0] = "smile"

    bad = tmp_path / "dup.glb"
    bad.write_bytes(_rewrite_json(_written(tmp_path), edit))
    with pytest.raises(LibraryError, match=r"duplicate motion name 'smile'"):
        read_library(bad)


def test_a_missing_file(tmp_path):
    with pytest.raises(LibraryError, match=r"nope.glb: cannot read"):
        read_library(tmp_path / "nope.glb")


def test_exact_increments_rebuild_any_samples_bit_for_bit():
    from runtime.library import exact_increments, rebuild_samples

    rng = np.random.default_rng(4)
    # growing paths cross powers of two (the case float32 sums get wrong), plus ±0.0 and huge jumps
    base = rng.normal(size=(1, 500, 3)) * np.logspace(-6, 3, 500)[None, :, None]
    samples = (base * np.array([1, 1.7, 2.9, 4.4, 6.1])[:, None, None]).astype(np.float32)
    samples[:, :5] = -0.0
    samples[2, 5:10] = 1e30
    inc, fix, val = exact_increments(samples)
    got = rebuild_samples(inc, fix, val)
    assert got.tobytes() == samples.tobytes()
    assert fix.size < 0.1 * samples.size  # fix-ups are the exception
    plain = np.diff(samples, axis=0, prepend=np.zeros_like(samples[:1]))
    finite = np.isfinite(plain) & (np.abs(plain) < 1e29)
    ulp = np.spacing(np.abs(plain[finite]))
    assert (np.abs(inc[finite] - plain[finite]) <= 2 * ulp).all()  # viewers see (almost) the true increments


def test_written_files_get_ordinary_permissions(tmp_path):
    import os

    mesh = grid_mesh(4)
    old = os.umask(0o027)
    try:
        write_library(tmp_path / "l.glb", Library(mesh.n_vertices), mesh)
    finally:
        os.umask(old)
    assert (tmp_path / "l.glb").stat().st_mode & 0o777 == 0o640  # not mkstemp's 0600


def test_a_library_records_its_base_mesh_and_blenders_check_theirs(tmp_path):
    """Catches a library applied to a mesh whose vertices are in another order (motions on the
    wrong vertices) because only the vertex counts were compared."""
    import json

    from runtime.blend import Blender
    from runtime.errors import RigError
    from runtime.gltf import read_gltf
    from runtime.library import read_library
    from runtime.mesh import Mesh
    from tests.helpers import random_library, sphere

    mesh = sphere(2)
    write_library(tmp_path / "l.glb", random_library(mesh, 3, seed=1), mesh)
    block = read_gltf(tmp_path / "l.glb").json["extras"]["mimesys"]
    assert block["mesh"] == {"vertices": mesh.n_vertices, "faces": mesh.n_faces, "sha256": mesh.content_hash}
    lib = read_library(tmp_path / "l.glb")
    Blender(mesh, lib, backend="cpu").release()  # its own mesh: fine
    nudged = Mesh(mesh.vertices + np.float32(1e-8), mesh.faces)  # far below 1e-6 of d_max: the same mesh
    Blender(nudged, lib, backend="cpu").release()
    perm = np.roll(np.arange(mesh.n_vertices), 1)
    permuted = Mesh(mesh.vertices[perm], np.argsort(perm)[mesh.faces])
    with pytest.raises(RigError, match="differs from the mesh by up to .* at vertex"):
        Blender(permuted, lib, backend="cpu")
    assert json.dumps(block["mesh"])  # plain JSON
