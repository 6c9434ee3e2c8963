"""``mimesys library merge A.glb B.glb... -o C.glb``: several libraries of one character as one.

Motions are stored per vertex index, so every file must be on the same base mesh: its
fingerprint (vertex and face counts, the content hash of the positions, what our files record
in ``extras.mimesys.mesh``) must be the first file's, or — a file re-exported by another tool —
its mesh must be the first one's within float rounding (`mesh.mesh_mismatch`); anything else is
a `LibraryError` naming both files. Motions keep their order (file by file), segments, clamps,
normals and metadata (each gains ``source``, the file it came from), and the surface bindings
of bound pieces (``extras.mimesys.bound``: the first file's that has them). A name two files share is
an error unless ``rename`` (the later one becomes ``NAME_2``, ``NAME_3``, …) or ``replace`` (the
later one takes the earlier one's place). The base mesh (and its colours) is the first file's.
"""

from __future__ import annotations

from dataclasses import replace as dc_replace
from pathlib import Path

from .errors import LibraryError
from .motion import Library

__all__ = ["merge_libraries"]


def _same_mesh(first, other) -> str | None:
    """Why `other` (a LibraryFile) is not on `first`'s base mesh, or None."""
    from .mesh import mesh_mismatch

    if first.mesh.fingerprint == other.mesh.fingerprint:
        return None
    problem = mesh_mismatch(first.mesh, other.mesh, f"{other.path.name}")
    if problem is None:
        return None
    a, b = first.mesh.fingerprint, other.mesh.fingerprint
    return (f"{other.path}: not on the base mesh of {first.path.name} (fingerprints: {a['vertices']} vertices, "
            f"{a['faces']} faces, sha {a['sha256'][:12]}… vs {b['vertices']}, {b['faces']}, {b['sha256'][:12]}…): "
            f"{problem}")


def _free(name: str, taken) -> str:
    n = 2
    while f"{name}_{n}" in taken:
        n += 1
    return f"{name}_{n}"


def merge_libraries(paths, *, rename: bool = False, replace: bool = False):
    """(Library, base Mesh, extras, renamed {(file, old): new}) of the libraries at `paths` merged."""
    from .library import read_library_file

    if rename and replace:
        raise ValueError("library merge: --rename and --replace exclude each other")
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise ValueError(f"library merge: needs at least two libraries, got {len(paths)}")
    files = [read_library_file(p) for p in paths]
    first = files[0]
    for f in files[1:]:
        problem = _same_mesh(first, f)
        if problem:
            raise LibraryError(problem)
    motions: list = []
    where: dict[str, int] = {}
    renamed: dict[tuple[str, str], str] = {}
    clashes = []
    for f in files:
        for m in f.library:
            m = dc_replace(m, meta={**m.meta, "source": f.path.name})
            if m.name in where:
                if rename:
                    new = _free(m.name, set(where))
                    renamed[(f.path.name, m.name)] = new
                    m = dc_replace(m, name=new)
                elif replace:
                    motions[where[m.name]] = m
                    continue
                else:
                    clashes.append((m.name, motions[where[m.name]].meta["source"], f.path.name))
                    continue
            where[m.name] = len(motions)
            motions.append(m)
    if clashes:
        listed = ", ".join(f"{n!r} ({a} and {b})" for n, a, b in clashes[:8])
        raise LibraryError(f"library merge: {len(clashes)} motion name(s) in more than one file: {listed}; "
                           "--rename keeps both (the later as NAME_2), --replace keeps the later one")
    library = Library(first.mesh.n_vertices, motions, meta={"merged_from": [f.path.name for f in files]})
    # the surface bindings (runtime.bound) of the first file that has them: the motions made with them are
    # placed per frame, the others (another binding) play as baked
    library.bound = next((f.library.bound for f in files if f.library.bound is not None), None)
    lines: dict = {}
    for f in files:
        for name, d in (f.extras.get("lines") or {}).items():
            lines.setdefault(name, d)
    extras = {"merged_from": [f.path.name for f in files], "sources": {f.path.name: f.extras for f in files}}
    if lines:
        extras["lines"] = lines
    return library, first.mesh, extras, renamed
