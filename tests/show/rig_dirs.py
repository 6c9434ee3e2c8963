"""A small rig directory for tests that need a RIG on the command line (not the bundled Frog)."""

from __future__ import annotations

from tests.helpers import random_library, sphere, write_obj


def make_rig(directory, n_motions: int = 6, mapping: str | None = None):
    """A rig dir: an icosphere OBJ, a random library (motions m0..), rig.toml and an optional mapping."""
    from runtime.library import write_library

    directory.mkdir(parents=True, exist_ok=True)
    mesh = sphere(2, colors=False)
    write_obj(directory / "mesh.obj", mesh.vertices, mesh.faces)
    lib = random_library(mesh, n_motions=n_motions, seed=1, normals=False)
    write_library(directory / "motions.glb", lib, mesh)
    toml = 'name = "ball"\nmesh = "mesh.obj"\nlibrary = "motions.glb"\n'
    if mapping is not None:
        (directory / "mapping.toml").write_text(mapping)
        toml += 'mapping = "mapping.toml"\n'
    (directory / "rig.toml").write_text(toml)
    return directory
