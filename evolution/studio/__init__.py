"""The studio: interactive evolution of Basic Motions in a window (``mimesys evolve RIG``).

The paper's interface (its Fig. 4) over the evolution core — a grid of the current
population as animated thumbnails, a large 3D view with the Active Line and its main
points, the time slider, random (with shape priors), mutate (qualities and locks per
main point) and mate — and what the paper could not do: undo/redo of every step, a
lineage view, pins across generations, direct drag of a main point's end, side-by-side
comparison, a preview together with library motions, lines picked on the mesh and
saved into rig.toml, and a scripted mode for tests and demos.

Modules:

- ``model``    the studio's state and operations over a ``Session`` (no GL, no window)
- ``normals``  positions and recomputed normals of a line's motions, in batches
- ``pick``     projection, rays, picking, drag geometry, face culling
- ``views``    thumbnails' flipbooks and the large 3D view (runtime ``Renderer``)
- ``app``      the window: Dear ImGui through imgui-bundle, moderngl for the 3D; its parts
  ``panels`` (controls, grid, lineage, line editor) and ``viewport`` (the 3D view)
- ``sink``     scripted input into ImGui's event queue
- ``script``   scripted input (``--script EVENTS.jsonl``)
- ``rigedit``  rig.toml edits through tomlkit (new lines, rigs for a bare mesh)
- ``bench``    ``mimesys bench studio``
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

__all__ = ["studio_main", "MESH_SUFFIXES"]

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")


def open_rig(spec: str):
    """A rig from a rig directory, a rig.toml, a bundled name, or a bare mesh file (a rig.toml is
    written next to it on first use)."""
    from runtime.rig import load_rig

    p = Path(spec)
    if p.is_file() and p.suffix.lower() in MESH_SUFFIXES:
        from .rigedit import rig_for_mesh

        return load_rig(rig_for_mesh(p))
    return load_rig(spec)


def default_session_dir(rig) -> Path:
    from runtime.rig import cache_dir

    # keyed by the mesh's vertex count and faces (integers: the same on every machine, where float
    # rounding may move a vertex by an ulp): a remeshed character starts a fresh session
    return cache_dir() / "sessions" / f"{rig.name}-studio-{rig.mesh.topology_hash[:10]}"


def studio_main(args) -> int:
    """``mimesys evolve RIG [--session DIR] [--line L] [--script EVENTS.jsonl --screenshot-dir DIR]``."""
    from ..errors import EvolutionError

    script = None
    if args.script:
        from .script import load_script

        script = load_script(args.script)  # a bad script fails before any window opens
    try:  # first: pyGLFW must load imgui-bundle's own glfw library
        importlib.import_module("imgui_bundle")
    except ImportError:
        raise EvolutionError("the studio needs imgui-bundle: pip install 'mimesys[studio]'") from None
    from runtime.render import display_available

    if not display_available():
        raise EvolutionError("the studio needs a display (DISPLAY is not set): run it on a desktop, or under "
                             "xvfb-run for scripts; the batch mode needs none: mimesys evolve RIG --auto ...")
    from ..material import MaterialParams
    from ..session import Session
    from .app import StudioApp
    from .model import Studio, session_meta

    rig = open_rig(args.rig)
    session_dir = Path(args.session) if args.session else default_session_dir(rig)
    session = Session(session_dir, meta=session_meta(rig, MaterialParams.of(rig.material)))
    try:
        studio = Studio(rig, session, seed=args.seed, distance_method=args.distances)
        if args.line:
            studio.set_line(args.line)
        shots = args.screenshot_dir or (str(Path(args.script).parent) if args.script else None)
        app = StudioApp(studio, script=script, screenshot_dir=shots, export_path=args.export)
        code = app.run()
    finally:
        session.close()
    print(f"session: {session_dir}", file=sys.stderr)
    return code
