"""Foreign glTF scenes: the mesh with the morph targets, placed by its nodes, primitives merged;
what cannot be read correctly fails with one message naming it. Files are assembled here by
hand (JSON + one binary buffer, written per the GLB layout), not by our writer."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from runtime.errors import LibraryError
from runtime.library import read_library_file
from runtime.mesh import load_mesh

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
QUAD_IDX = np.array([0, 1, 2, 0, 2, 3], np.uint16)
LIFT = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0.5], [0, 0, 0.25]], np.float32)  # a morph target


class Gltf:
    """A glTF assembled by hand: add accessors, meshes and nodes, then write a GLB."""

    def __init__(self):
        self.blob = bytearray()
        self.doc = {"asset": {"version": "2.0", "generator": "hand"}, "buffers": [], "bufferViews": [],
                    "accessors": [], "meshes": [], "nodes": [], "scenes": [{"nodes": []}], "scene": 0}

    def view(self, data: bytes) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)})
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, a: np.ndarray) -> int:
        kind = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}[1 if a.ndim == 1 else a.shape[1]]
        ctype = {np.dtype("float32"): 5126, np.dtype("uint16"): 5123, np.dtype("uint32"): 5125}[a.dtype]
        acc = {"bufferView": self.view(a.tobytes()), "componentType": ctype, "count": len(a), "type": kind}
        if kind == "VEC3":
            acc["min"], acc["max"] = a.min(0).tolist(), a.max(0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, prims: list[dict], name: str, names: list[str] | None = None) -> int:
        m = {"name": name, "primitives": prims}
        if names is not None:
            m["extras"] = {"targetNames": names}
        self.doc["meshes"].append(m)
        return len(self.doc["meshes"]) - 1

    def node(self, root: bool = True, **node) -> int:
        self.doc["nodes"].append(node)
        k = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(k)
        return k

    def quad_prim(self, targets=(LIFT,), positions=QUAD) -> dict:
        prim = {"attributes": {"POSITION": self.accessor(positions)}, "indices": self.accessor(QUAD_IDX)}
        if targets:
            prim["targets"] = [{"POSITION": self.accessor(t)} for t in targets]
        return prim

    def write(self, path):
        doc = dict(self.doc, buffers=[{"byteLength": len(self.blob)}])
        js = json.dumps(doc).encode()
        js += b" " * (-len(js) % 4)
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) + blob
        path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
        return path


def test_morph_targets_on_a_later_mesh_are_found(tmp_path):
    """Catches reading meshes[0] (a prop) when the morph targets are on meshes[1] (the head)."""
    g = Gltf()
    g.node(mesh=g.mesh([g.quad_prim(targets=(), positions=QUAD * 9)], "hat"))
    g.node(mesh=g.mesh([g.quad_prim()], "head", ["lift"]))
    f = read_library_file(g.write(tmp_path / "a.glb"))
    np.testing.assert_array_equal(f.mesh.vertices, QUAD)
    assert f.library.names == ["lift"]
    np.testing.assert_array_equal(f.library["lift"].indices, [2, 3])


def test_node_transforms_place_the_mesh_and_turn_its_targets(tmp_path):
    """Catches node scale, rotation, translation or a parent's transform being ignored: the mesh
    would be read in its own space, at the wrong size and with targets pointing the wrong way."""
    g = Gltf()
    child = g.node(root=False, mesh=g.mesh([g.quad_prim()], "head", ["lift"]),
                   rotation=[0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)],  # 90° about +y
                   scale=[2.0, 2.0, 2.0], translation=[1.0, 0.0, 0.0])
    g.node(children=[child], translation=[0.0, 3.0, 0.0])
    f = read_library_file(g.write(tmp_path / "t.glb"))
    # R_y(90°): (x, y, z) -> (z, y, -x); then scale 2, then + (1, 0, 0), then the parent's + (0, 3, 0)
    expect = np.stack([2 * QUAD[:, 2] + 1, 2 * QUAD[:, 1] + 3, -2 * QUAD[:, 0]], axis=1)
    np.testing.assert_allclose(f.mesh.vertices, expect, atol=1e-6)
    lift = f.library["lift"].offsets[0]  # (0, 0, 0.5) at vertex 2 -> (1, 0, 0)·2·0.5
    np.testing.assert_allclose(lift, [[1.0, 0, 0], [0.5, 0, 0]], atol=1e-6)
    same = load_mesh(tmp_path / "t.glb")  # the rig's mesh file reads the same way
    np.testing.assert_array_equal(same.vertices, f.mesh.vertices)


def test_a_mirroring_node_keeps_the_faces_counter_clockwise(tmp_path):
    """Catches a negative scale that turns every face inside out (culled, lit from inside)."""
    g = Gltf()
    g.node(mesh=g.mesh([g.quad_prim(targets=())], "m"), scale=[-1.0, 1.0, 1.0])
    m = load_mesh(g.write(tmp_path / "m.glb"))
    np.testing.assert_array_equal(m.vertices[:, 0], -QUAD[:, 0])  # mirrored
    n = np.cross(m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]], m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]])
    assert (n[:, 2] > 0).all()  # still facing +z, as the unmirrored quad does


def test_primitives_sharing_vertices_are_one_vertex_set(tmp_path):
    """Catches primitives that share a POSITION accessor (one per material) being concatenated:
    every vertex twice, the surface split along every material seam."""
    g = Gltf()
    pos = g.accessor(QUAD)
    target = g.accessor(LIFT)
    prims = [{"attributes": {"POSITION": pos}, "indices": g.accessor(QUAD_IDX[:3]), "targets": [{"POSITION": target}]},
             {"attributes": {"POSITION": pos}, "indices": g.accessor(QUAD_IDX[3:]), "targets": [{"POSITION": target}]}]
    g.node(mesh=g.mesh(prims, "head", ["lift"]))
    f = read_library_file(g.write(tmp_path / "s.glb"))
    assert f.mesh.n_vertices == 4
    np.testing.assert_array_equal(f.mesh.faces, QUAD_IDX.reshape(2, 3))
    np.testing.assert_array_equal(f.library["lift"].indices, [2, 3])


def test_several_primitives_are_merged(tmp_path):
    """Catches a second primitive of the head (another material) being dropped."""
    g = Gltf()
    g.node(mesh=g.mesh([g.quad_prim(), g.quad_prim(positions=QUAD + 2)], "head", ["lift"]))
    f = read_library_file(g.write(tmp_path / "p.glb"))
    assert f.mesh.n_vertices == 8 and f.mesh.n_faces == 4
    np.testing.assert_array_equal(f.library["lift"].indices, [2, 3, 6, 7])


@pytest.mark.parametrize("edit, message", [
    (lambda g: g.doc.update(extensionsRequired=["EXT_meshopt_compression"]),
     "requires glTF extension(s) this reader does not support: EXT_meshopt_compression"),
    (lambda g: g.doc["meshes"][0].update(extras={"targetNames": ["a", "b"]}),
     "targetNames has 2 names for 1 morph targets"),
    (lambda g: g.doc["nodes"][0].update(skin=0), "is skinned: skins"),
    (lambda g: g.node(mesh=0), "is drawn by 2 nodes"),
    (lambda g: g.node(mesh=g.mesh([g.quad_prim()], "tongue")), "2 meshes have morph targets (head, tongue)"),
])
def test_what_cannot_be_read_right_is_one_clear_error(tmp_path, edit, message):
    """Catches a foreign file that loads silently wrong: vertices at the origin, names on the
    wrong targets, a bind pose taken for the mesh, an arbitrary copy or mesh picked."""
    g = Gltf()
    g.node(mesh=g.mesh([g.quad_prim()], "head"))
    edit(g)
    with pytest.raises(LibraryError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_library_file(g.write(tmp_path / "bad.glb"))


def test_a_mesh_can_be_picked_by_name(tmp_path):
    """Catches no way out of 'several meshes have morph targets'."""
    g = Gltf()
    g.node(mesh=g.mesh([g.quad_prim()], "head", ["lift"]))
    g.node(mesh=g.mesh([g.quad_prim(positions=QUAD * 3)], "tongue", ["curl"]), name="TongueNode")
    path = g.write(tmp_path / "two.glb")
    assert read_library_file(path, mesh_name="head").library.names == ["lift"]
    assert read_library_file(path, mesh_name="TongueNode").library.names == ["curl"]
    with pytest.raises(LibraryError, match="no mesh or node named 'nose'"):
        read_library_file(path, mesh_name="nose")


def test_draco_compressed_positions_are_decoded(tmp_path):
    """Catches a Draco primitive read as its (empty) POSITION accessor: every vertex at the origin."""
    draco = pytest.importorskip("DracoPy")
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0.25]], np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]], np.uint32)
    blob = draco.encode(pts, faces, quantization_bits=0, preserve_order=True)  # lossless, order kept
    g = Gltf()
    g.doc["accessors"].append({"componentType": 5126, "count": 5, "type": "VEC3",
                               "min": pts.min(0).tolist(), "max": pts.max(0).tolist()})
    g.doc["accessors"].append({"componentType": 5125, "count": 9, "type": "SCALAR"})
    prim = {"attributes": {"POSITION": 0}, "indices": 1,
            "extensions": {"KHR_draco_mesh_compression": {"bufferView": g.view(blob), "attributes": {"POSITION": 0}}}}
    g.node(mesh=g.mesh([prim], "d"))
    g.doc["extensionsUsed"] = g.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    m = load_mesh(g.write(tmp_path / "d.glb"))
    np.testing.assert_array_equal(m.vertices, pts)
    np.testing.assert_array_equal(m.faces, faces)
