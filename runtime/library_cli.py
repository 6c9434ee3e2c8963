"""``mimesys library import|info|check|merge``: build, describe, verify and merge library files.

``import NEUTRAL.obj TARGET.obj... -o LIB.glb`` makes one linear motion per target
file, named by the file's stem. A vertex is in a motion's support when some
component of its displacement exceeds the tolerance; the default tolerance is
``1e-7 · d_max`` of the neutral (below float32 resolution for coordinates of
the mesh's size, so exactly-unmoved vertices drop out and nothing visible does;
the dropped error is at most √3·1e-7·d_max). ``--tolerance T`` sets it in mesh units.

``check`` parses the file completely (every accessor, sparse index and name is
validated by the reader), cross-checks the structure, and runs the Khronos glTF
validator when node and the npm package are available (``$MIMESYS_GLTF_VALIDATOR``
naming a ``validate.mjs``, else the repository's ``tests/validator``).

``merge A.glb B.glb... -o C.glb [--rename | --replace]`` puts several libraries of one base
mesh into one (``runtime.library_merge``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
from pathlib import Path

__all__ = ["find_validator", "khronos_validate", "register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    lib = subparsers.add_parser("library", help="Basic Motion library files: import, info, check")
    sub = lib.add_subparsers(dest="library_command", metavar="ACTION")
    lib.set_defaults(func=lambda a: (lib.print_help(), 2)[1])

    imp = sub.add_parser("import", help="a library of linear motions from a blend-shape OBJ set")
    imp.add_argument("neutral", type=Path, help="the neutral mesh (OBJ, PLY or glTF; its faces are used)")
    imp.add_argument("targets", type=Path, nargs="+", help="target OBJ files, same vertex order as the neutral")
    imp.add_argument("-o", "--output", type=Path, required=True, help="the library file to write (.glb)")
    imp.add_argument("--tolerance", type=float, default=None,
                     help="drop displacements with every component <= T (mesh units; default 1e-7*d_max)")
    imp.set_defaults(func=cmd_import)

    info = sub.add_parser("info", help="motions, segments, supports, mesh size of a library")
    info.add_argument("library", type=Path)
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=cmd_info)

    check = sub.add_parser("check", help="parse and validate a library (and run the Khronos validator)")
    check.add_argument("library", type=Path)
    check.add_argument("--no-validator", action="store_true", help="skip the Khronos glTF validator")
    check.set_defaults(func=cmd_check)

    merge = sub.add_parser("merge", help="several libraries of one base mesh as one library")
    merge.add_argument("libraries", type=Path, nargs="+", help="library files (.glb/.gltf), two or more")
    merge.add_argument("-o", "--output", type=Path, required=True, help="the library file to write (.glb)")
    clash = merge.add_mutually_exclusive_group()
    clash.add_argument("--rename", action="store_true", help="a name already taken: keep both (the later as NAME_2)")
    clash.add_argument("--replace", action="store_true", help="a name already taken: the later file's motion wins")
    merge.set_defaults(func=cmd_merge)


# ----------------------------------------------------------------------------- import


def cmd_import(args: argparse.Namespace) -> int:
    from .library import write_library

    lib, mesh, tol = import_obj_set(args.neutral, args.targets, args.tolerance)
    if not args.output.parent.exists():
        raise FileNotFoundError(f"{args.output.parent}: output directory does not exist")
    write_library(args.output, lib, mesh, extras={"imported_from": [p.name for p in args.targets],
                                                   "neutral": args.neutral.name, "tolerance": tol})
    supports = [m.support for m in lib]
    print(f"wrote {args.output}: {len(lib)} motions over {mesh.n_vertices} vertices, "
          f"support {min(supports)}..{max(supports)} (tolerance {tol:.3g})")
    return 0


def import_obj_set(neutral: Path, targets: list[Path], tolerance: float | None):
    """(Library, Mesh, tolerance used) from a neutral mesh and target OBJs; LibraryError on a bad set."""
    from .errors import LibraryError
    from .mesh import load_mesh, read_obj_positions
    from .motion import Library, motion_from_targets

    mesh = load_mesh(neutral)
    tol = 1e-7 * mesh.d_max if tolerance is None else float(tolerance)
    if not tol >= 0:
        raise ValueError(f"--tolerance must be >= 0, got {tolerance}")
    seen: dict[str, Path] = {}
    lib = Library(mesh.n_vertices, meta={"source": "obj-import"})
    for path in targets:
        name = path.stem
        if name in seen:
            raise LibraryError(f"{path}: duplicate motion name {name!r} (also from {seen[name]})")
        seen[name] = path
        pos = read_obj_positions(path)
        if pos.shape[0] != mesh.n_vertices:
            raise LibraryError(f"{path}: target has {pos.shape[0]} vertices, the neutral {neutral} has "
                               f"{mesh.n_vertices} (blend-shape targets must share the neutral's vertex order)")
        try:
            lib.add(motion_from_targets(name, pos, mesh.vertices, tol))
        except LibraryError as exc:
            raise LibraryError(f"{path}: {exc}") from None
    return lib, mesh, tol


# ----------------------------------------------------------------------------- merge


def cmd_merge(args: argparse.Namespace) -> int:
    from .library import write_library
    from .library_merge import merge_libraries

    library, mesh, extras, renamed = merge_libraries(args.libraries, rename=args.rename, replace=args.replace)
    if not args.output.parent.exists():
        raise FileNotFoundError(f"{args.output.parent}: output directory does not exist")
    write_library(args.output, library, mesh, extras=extras)
    counts = ", ".join(f"{p.name}" for p in args.libraries)
    print(f"wrote {args.output}: {len(library)} motions from {counts}")
    for (source, old), new in renamed.items():
        print(f"  {source}: {old} -> {new}")
    return 0


# ----------------------------------------------------------------------------- info


def describe(path: Path) -> dict:
    """The JSON of ``library info``."""
    from .library import read_library_file

    f = read_library_file(path)
    b = f.library.bound
    bound = None if b is None else {  # placed per frame (runtime.bound)
        "key": b.key, "surface": [{"name": n, "vertices": c} for n, _, c in b.entries],
        "rigid": [{"name": n, "vertices": c, "region": rc} for n, _, c, _, rc in (b.rigid.entries if b.rigid else [])]}
    return {
        "path": str(path),
        "version": f.version,
        "generator": f.generator,
        "vertices": f.mesh.n_vertices,
        "faces": f.mesh.n_faces,
        "d_max": f.mesh.d_max,
        "colors": f.mesh.colors is not None,
        "targets": f.library.n_targets,
        "motions": [
            {"name": m.name, "segments": m.segments, "support": m.support, "clamp": list(m.clamp),
             "normals": m.normal_offsets is not None}
            for m in f.library
        ],
        "bound": bound,
    }


def cmd_info(args: argparse.Namespace) -> int:
    d = describe(args.library)
    if args.json:
        print(json.dumps(d))
        return 0
    version = f"mimesys format {d['version']}" if d["version"] else f"glTF from {d['generator'] or 'unknown tool'}"
    print(f"{d['path']}: {version}")
    print(f"mesh: {d['vertices']} vertices, {d['faces']} faces, d_max {d['d_max']:.6g}"
          + (", vertex colors" if d["colors"] else ""))
    print(f"{len(d['motions'])} motions, {d['targets']} morph targets")
    if d["bound"]:
        pieces = [f"{e['name']} ({e['vertices']} on the skin)" for e in d["bound"]["surface"]] + \
            [f"{e['name']} ({e['vertices']} rigid to {e['region']} skin vertices)" for e in d["bound"]["rigid"]]
        print("placed per frame: " + ", ".join(pieces))
    width = max([len(m["name"]) for m in d["motions"]] + [6])
    for m in d["motions"]:
        print(f"  {m['name']:<{width}}  S={m['segments']}  support={m['support']}  "
              f"clamp=[{m['clamp'][0]:g}, {m['clamp'][1]:g}]")
    return 0


# ----------------------------------------------------------------------------- check


def cmd_check(args: argparse.Namespace) -> int:
    from .errors import LibraryError
    from .library import read_library_file

    f = read_library_file(args.library)  # raises LibraryError for anything unreadable
    problems = structure_problems(f)
    for p in problems:
        print(f"{args.library}: {p}")
    print(f"{args.library}: parsed {len(f.library)} motions, {f.library.n_targets} targets, "
          f"{f.mesh.n_vertices} vertices: {'ok' if not problems else f'{len(problems)} problems'}")
    rc = 2 if problems else 0
    if args.no_validator:
        return rc
    validator = find_validator()
    if validator is None:
        print("Khronos glTF validator: not available (needs node and `npm install --prefix tests/validator`)")
        return rc
    report = khronos_validate([args.library], validator)[0]
    print(f"Khronos glTF validator: {report['numErrors']} errors, {report['numWarnings']} warnings, "
          f"{report['numInfos']} infos")
    for msg in report.get("messages", []):
        if msg.get("severity") == 0:
            print(f"  error {msg['code']} at {msg.get('pointer', '')}: {msg['message']}")
    if report["numErrors"]:
        raise LibraryError(f"{args.library}: the Khronos glTF validator reports {report['numErrors']} errors")
    return rc


def structure_problems(f) -> list[str]:
    """Cross-checks beyond parsing: weights and names per target, POSITION min/max."""
    doc = f.document
    gmesh = doc.item("meshes", 0)
    problems = []
    for k, prim in enumerate(gmesh["primitives"]):
        targets = prim.get("targets", []) or []
        for t, tgt in enumerate(targets):
            if "POSITION" in tgt:
                acc = doc.item("accessors", tgt["POSITION"])
                if "min" not in acc or "max" not in acc:
                    problems.append(f"primitive {k} target {t}: POSITION accessor has no min/max")
        weights = gmesh.get("weights")
        if weights is not None and len(weights) != len(targets):
            problems.append(f"meshes[0].weights has {len(weights)} entries for {len(targets)} targets")
    names = (gmesh.get("extras") or {}).get("targetNames")
    n = len(gmesh["primitives"][0].get("targets", []) or [])
    if names is not None and len(names) != n:
        problems.append(f"meshes[0].extras.targetNames has {len(names)} names for {n} targets")
    if f.version is not None:
        block = doc.json["extras"]["mimesys"]
        for key, have in (("vertices", f.mesh.n_vertices), ("faces", f.mesh.n_faces), ("targets", n)):
            if block.get(key) != have:
                problems.append(f"extras.mimesys.{key} is {block.get(key)!r}, the file has {have}")
    return problems


def find_validator() -> list[str] | None:
    """The command prefix running tests/validator/validate.mjs, or None when node/the package is missing."""
    node = shutil.which("node")
    if node is None:
        return None
    script = os.environ.get("MIMESYS_GLTF_VALIDATOR")
    path = Path(script) if script else Path(__file__).resolve().parent.parent / "tests" / "validator" / "validate.mjs"
    if not path.is_file() or not (path.parent / "node_modules" / "gltf-validator").is_dir():
        return None
    return [node, str(path)]


def khronos_validate(paths: list[Path], validator: list[str]) -> list[dict]:
    """Run the validator on `paths`; one report dict per file (numErrors, numWarnings, messages)."""
    proc = subprocess.run([*validator, *map(str, paths)], capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"gltf validator failed (exit {proc.returncode}): {proc.stderr.strip()[:500]}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
