"""A session's kept motions as a library file: each through the versions it was made on.

Every kept motion is computed in its own space (``spaces``), so the file holds exactly what
was kept whatever rig.toml says now, and two exports of the same kept motions are the same
bytes. ``extras.mimesys.extras`` describes where they came from:

- ``lines``: name → definition (``ActiveLine.to_json()``) of the newest version any kept
  motion uses (what readers of one definition per name expect);
- ``line_versions``: ``"vN"`` → definition of every version used, and each motion's
  ``meta.line_versions`` lists its own (name → ``"vN"``), so a name redefined between two
  kept motions stays unambiguous;
- ``material`` (the newest used) and ``materials`` (``"vN"`` → material version), and
  ``meta.material_version`` per motion;
- ``attach`` (a rig with bound pieces): how the newest material version binds them, as
  ``mimesys evolve --auto`` writes it (`Pieces.to_json`: entries, what each is bound to, its
  key); each motion's ``meta.pieces.attach`` names the key it was made with, and when kept
  motions were made with different bindings, ``attach_versions`` (key → binding) has them all;
- ``extras.mimesys.bound`` (not in these extras: `runtime.library`): the surface bindings of that
  newest binding, which the runtime places per frame.
"""

from __future__ import annotations

from pathlib import Path

from runtime.motion import BasicMotion, Library

from ..attach import pieces_from_definition
from ..material import single_threaded_blas
from .spaces import SpaceKey

__all__ = ["kept_motions", "write"]


def kept_motions(studio) -> list[BasicMotion]:
    """The live kept individuals as Basic Motions (sorted by name), each in its own space."""
    out = []
    s = studio
    with single_threaded_blas():
        for name, ident in sorted(s.session.saved().items()):
            ind = s.individual(ident)
            key = s.spaces.key_of(ind)
            work = s.spaces.work(key)
            meta = {"individual": ind.id, "parents": list(ind.parents), "operator": ind.operator,
                    "created": ind.created,
                    "line_versions": {n: f"v{v}" for n, v in zip(work.names, key.lines)},
                    "material_version": f"v{key.material}"}
            out.append(s.spaces.motions(work, [ind.genome], [name], [meta])[0])
    return out


def extras(studio, keys: list[SpaceKey]) -> dict:
    session = studio.session
    versions = sorted({v for k in keys for v in k.lines})
    defs = {v: session.line_definition(v) for v in versions}
    newest = {}
    for v in versions:  # ids grow: the last one of a name is its newest
        newest[defs[v]["name"]] = defs[v]
    materials = sorted({k.material for k in keys})
    mdefs = {m: session.material_definition(m) for m in materials}
    last = mdefs[materials[-1]]
    out = {"lines": newest, "line_versions": {f"v{v}": d for v, d in defs.items()},
           "material": last["material"], "materials": {f"v{m}": d for m, d in mdefs.items()}}
    if last.get("genes"):
        out["genes"] = last["genes"]
    bindings = {}
    for m in materials:  # oldest first: the newest binding is the last
        if mdefs[m].get("attach"):
            pieces = pieces_from_definition(studio.mesh, mdefs[m]["attach"])
            bindings.pop(pieces.key, None)  # a binding used again later counts as newer
            bindings[pieces.key] = pieces.to_json()
    if bindings:
        out["attach"] = list(bindings.values())[-1]
        if len(bindings) > 1:
            out["attach_versions"] = bindings
    return out


def write(studio, path: Path) -> Path:
    """Write the kept motions to `path` (.glb), atomically; StudioError when nothing is kept."""
    from runtime.library import write_library

    from .model import StudioError

    motions = kept_motions(studio)
    if not motions:
        raise StudioError("export: keep a motion first (nothing is kept in this session)")
    keys = [studio.spaces.key_of(studio.individual(m.meta["individual"])) for m in motions]
    # the session as its resolved folder: a reopened session (another spelling of its path) writes the same bytes
    library = Library(studio.mesh.n_vertices, motions, meta={"session": str(Path(studio.session.directory).resolve())})
    path.parent.mkdir(parents=True, exist_ok=True)
    library.bound = newest_bound(studio, keys)
    write_library(path, library, studio.mesh, extras=extras(studio, keys))
    return path


def newest_bound(studio, keys: list[SpaceKey]):
    """The surface bindings (`runtime.bound`) of the newest material version with bound pieces (what
    ``attach`` describes): the runtime places the vertices of the motions made with them per frame."""
    for m in sorted({k.material for k in keys}, reverse=True):
        definition = studio.session.material_definition(m).get("attach")
        if definition:
            return pieces_from_definition(studio.mesh, definition).bound()
    return None
