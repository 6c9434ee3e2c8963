"""Hostile glTF files: every one ends in one line and exit 2, within the memory bound.

Each attack goes through ``library info`` (the library reader) and, where the file is a
rig's mesh, through ``rig check`` (the mesh reader), in a child process.
"""

from __future__ import annotations

import pytest

from tests.hostile import files


@pytest.mark.parametrize("command", ["library info", "library check --no-validator"])
def test_negative_byte_stride_is_refused_not_read_outside_the_buffer(cli, tmp_path, command):
    """Catches a bounds check that assumes byteStride > 0: as_strided then walks backwards out
    of the buffer (garbage vertices, or a segfault: exit -11)."""
    p = tmp_path / "stride.glb"
    p.write_bytes(files.gltf_negative_stride())
    r = cli(*command.split(), p)
    r.one_line_error(command.split()[0] + " " + command.split()[1], str(p), "byteStride", "-4000000")


def test_negative_byte_stride_in_a_rig_mesh(cli, tmp_path, rig, timeline):
    """The same file as a rig's mesh (the mesh reader, not the library reader)."""
    from tests.hostile.runner import rig_with

    d = rig_with(rig, tmp_path / "rig", {"mesh.glb": files.gltf_negative_stride(),
                                         "rig.toml": 'mesh = "mesh.glb"\nlibrary = "motions.glb"\n'})
    r = cli("render", d, "--weights", timeline, "--output", "null://")
    r.one_line_error("render", "mesh.glb", "byteStride")


def test_huge_accessor_count_without_data_fails_before_allocating(cli, tmp_path):
    """Catches np.zeros((2**28, 3)) for an accessor with no bufferView: 3 GiB from 300 bytes
    (a MemoryError under the child's 1 GiB address space, or swapping without it)."""
    p = tmp_path / "count.glb"
    p.write_bytes(files.gltf_huge_count())
    r = cli("library", "info", p)
    r.one_line_error("library info", str(p), "accessors[0]", "268435456")


def test_shared_accessor_bomb_is_bounded_by_the_file(cli, tmp_path):
    """Catches 20 000 morph targets naming one accessor each densified on its own: 0.5 MB of
    file, 1.4 GB of targets."""
    p = tmp_path / "bomb.glb"
    p.write_bytes(files.gltf_shared_target_bomb())
    r = cli("library", "info", p)
    r.one_line_error("library info", str(p), "morph target")


def test_deep_json_is_a_library_error(cli, tmp_path):
    """Catches json.loads' RecursionError escaping as a traceback (100 000 nested arrays)."""
    p = tmp_path / "deep.glb"
    p.write_bytes(files.gltf_deep_json())
    r = cli("library", "info", p)
    r.one_line_error("library info", str(p), "nested")


def test_deep_json_below_the_parser_limit_is_refused_too(cli, tmp_path):
    """Catches a file that json.loads parses (900 levels) but that later recursive code (copies,
    comparisons, json.dumps of the metadata) would choke on: the reader's own depth limit."""
    p = tmp_path / "deep900.glb"
    p.write_bytes(files.gltf_deep_json(900))
    r = cli("library", "info", p)
    r.one_line_error("library info", str(p), "nested")


HOSTILE_VALUES = [None, True, -1, 0, 2**40, 1.5, "x", [], {}, [1], {"a": 1}, [[]], "5126", -2**63]


@pytest.mark.parametrize("ours", [True, False], ids=["mimesys-library", "foreign-gltf"])
def test_every_json_mutation_is_a_library_error_or_a_library(tmp_path, ours):
    """Catches a TypeError, KeyError, AttributeError or IndexError (a traceback at the CLI) from a
    value of the wrong type anywhere in a library's JSON: 600 seeded mutations of one or two
    values (replaced by a hostile value, or removed) of a real library, ours and foreign."""
    import json
    import random
    import struct
    import warnings

    from runtime.errors import LibraryError
    from runtime.library import read_library_file, write_library
    from tests.helpers import random_library, sphere

    mesh = sphere(1, colors=True)
    write_library(tmp_path / "lib.glb", random_library(mesh, n_motions=3, seed=1), mesh)
    raw = (tmp_path / "lib.glb").read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc, bin_chunk = json.loads(raw[20 : 20 + n]), raw[28 + n :]
    if not ours:
        del doc["extras"]

    def paths(o, pre=()):
        if pre:
            yield pre
        items = o.items() if isinstance(o, dict) else enumerate(o[:4]) if isinstance(o, list) else ()
        for k, v in items:
            yield from paths(v, pre + (k,))

    every = list(paths(doc))
    rng = random.Random(17)
    for _ in range(600):
        d = json.loads(json.dumps(doc))
        for _ in range(rng.choice([1, 1, 2])):
            *head, last = rng.choice(every)
            try:
                o = d
                for k in head:
                    o = o[k]
                if rng.random() < 0.2 and isinstance(o, dict):
                    del o[last]
                else:
                    o[last] = json.loads(json.dumps(rng.choice(HOSTILE_VALUES)))
            except (KeyError, IndexError, TypeError):  # an earlier mutation changed the path
                pass
        p = tmp_path / "m.glb"
        p.write_bytes(files.glb(d, bin_chunk))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # MeshWarning for faces turned around
            try:
                read_library_file(p)
            except LibraryError:
                pass


@pytest.mark.parametrize("path, value", [
    (("meshes", 0, "primitives", 0, "targets"), None),             # an explicit null list of targets
    (("meshes", 0, "primitives", 0, "attributes", "POSITION"), [0]),  # an index that is a list
    (("accessors", 0, "componentType"), [5126]),                   # unhashable where a code is looked up
    (("nodes", 0, "mesh"), "0"),
    (("extras", "mimesys", "meta"), [1, 2]),                       # metadata that is not an object
    (("bufferViews", 0, "byteStride"), 8),                         # rows shorter than a VEC3 of floats
])
def test_known_json_mutations(tmp_path, path, value):
    """The mutations fuzzing found or that a reader once mishandled, each a LibraryError."""
    import json
    import struct

    from runtime.errors import LibraryError
    from runtime.library import read_library_file, write_library
    from tests.helpers import random_library, sphere

    mesh = sphere(1, colors=False)
    write_library(tmp_path / "lib.glb", random_library(mesh, n_motions=2, seed=1), mesh)
    raw = (tmp_path / "lib.glb").read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + n])
    o = doc
    for k in path[:-1]:
        o = o[k]
    o[path[-1]] = value
    (tmp_path / "m.glb").write_bytes(files.glb(doc, raw[28 + n :]))
    with pytest.raises(LibraryError, match="m.glb"):
        read_library_file(tmp_path / "m.glb")
