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
- ``spaces``   each individual's motion space: the line and material versions it was made on
- ``mirror``   a motion's twin through the rig's symmetry
- ``export``   the kept motions as a library file
- ``normals``  positions and recomputed normals of a line's motions, in batches
- ``pick``     projection, rays, picking, drag and pan geometry, face culling, pieces
- ``views``    thumbnails' flipbooks and the large 3D view (runtime ``Renderer``)
- ``app``      the window: Dear ImGui through imgui-bundle, moderngl for the 3D; its one state
  object ``state``, and the windows as functions of it: ``panels`` (controls, grid),
  ``lineedit`` (the line editor), ``keptpanel`` (kept motions, lineage), ``viewport`` (the 3D view)
- ``sink``     scripted input into ImGui's event queue
- ``script``   scripted input (``--script EVENTS.jsonl``)
- ``rigedit``  rig.toml edits through tomlkit (new, edited and deleted lines, rigs for a bare mesh);
  ``mapedit`` the mapping's ``[[expression]]``s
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


def export_main(args) -> int:
    """``mimesys evolve RIG --session DIR --export OUT.glb``: a session's kept motions, no window.

    Each through the line and material versions it was made on, so it writes the same bytes as
    the studio's Export, whatever rig.toml says now."""
    from ..errors import EvolutionError
    from ..session import SESSION_FILE, Session
    from .model import Studio, session_meta

    rig = open_rig(args.rig)
    if not (Path(args.session) / SESSION_FILE).is_file():
        raise EvolutionError(f"{args.session}: no session there (no {SESSION_FILE})")
    with Session(args.session, meta=session_meta(rig)) as session:
        studio = Studio(rig, session, distance_method=args.distances)
        for problem in studio.problems:
            print(f"mimesys evolve: {problem}", file=sys.stderr)
        path = studio.export(args.export)
        print(f"exported {len(session.saved())} motion(s) to {path}")
    return 0


def studio_main(args) -> int:
    """``mimesys evolve RIG [--session DIR] [--line L[,L2...]] [--script EVENTS.jsonl --screenshot-dir DIR]``;
    with ``--session DIR --export OUT.glb`` and no script, the export alone (`export_main`)."""
    from ..errors import EvolutionError

    if args.session and args.export and not args.script:
        return export_main(args)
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
    from ..session import Session
    from .app import StudioApp
    from .model import Studio, session_meta

    rig = open_rig(args.rig)
    session_dir = Path(args.session) if args.session else default_session_dir(rig)
    session = Session(session_dir, meta=session_meta(rig))
    try:
        studio = Studio(rig, session, seed=args.seed, distance_method=args.distances)
        if args.line:
            studio.set_lines([n.strip() for n in args.line.split(",") if n.strip()])
        shots = args.screenshot_dir or (str(Path(args.script).parent) if args.script else None)
        app = StudioApp(studio, script=script, screenshot_dir=shots, export_path=args.export,
                        bare_blocks=getattr(args, "bare_blocks", 0))  # bench studio's interleaved bare frames
        code = app.run()
    finally:
        session.close()
    print(f"session: {session_dir}", file=sys.stderr)
    return code
