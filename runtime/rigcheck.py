"""`mimesys rig check`: every problem of a rig directory, not just the first."""

from __future__ import annotations

from .errors import MimesysError
from .limits import load_toml


def check_rig(spec) -> tuple[list[str], dict]:
    """(problems, info) for a rig: files present and inside the rig, anchors on the mesh,
    the library matching the mesh, the mapping parseable."""
    from .rig import load_rig

    problems: list[str] = []
    info: dict = {}
    try:
        rig = load_rig(spec)
    except MimesysError as exc:
        return [str(exc)], info
    info["rig"] = rig.name
    info["directory"] = str(rig.directory)
    for key in ("mesh", "library", "mapping", "timeline"):
        path = rig.file(key) if key in rig.raw else None
        if path is not None and not path.is_file():
            problems.append(f"{key} file {rig.raw[key]!r} not found in {rig.directory}")
    try:
        mesh = rig.mesh
    except MimesysError as exc:
        problems.append(str(exc))
        return problems, info
    info["vertices"] = mesh.n_vertices
    info["faces"] = mesh.n_faces
    info["d_max"] = round(mesh.d_max, 6)
    for line in rig.lines.values():
        bad = [a for a in line.anchors if not 0 <= a < mesh.n_vertices]
        if bad:
            problems.append(f"line {line.name}: anchor(s) {bad} are not vertices of the mesh (0..{mesh.n_vertices - 1})")
    info["lines"] = len(rig.lines)
    problems += _check_lines(rig, mesh)
    problems += _check_pieces(rig, info)
    if rig.raw.get("genes") is not None:  # [genes]: bounds of the material genes (evolution.space)
        try:
            from evolution.material import MaterialParams
            from evolution.space import GeneBounds

            GeneBounds.of_toml(rig.raw["genes"], MaterialParams.of(rig.material), str(rig.directory / "rig.toml"))
        except ImportError:
            pass
        except MimesysError as exc:
            problems.append(str(exc))
    if rig.library_path is not None and rig.library_path.is_file():
        problems += _check_library(rig, mesh, info)
    if rig.mapping_path is not None and rig.mapping_path.is_file():
        try:
            load_toml(rig.mapping_path.read_text(encoding="utf-8"), str(rig.mapping_path))
        except UnicodeDecodeError as exc:
            problems.append(f"{rig.mapping_path}: not valid TOML: {exc}")
        except MimesysError as exc:
            problems.append(str(exc))
    return problems, info


def _check_library(rig, mesh, info) -> list[str]:
    from .library import read_library_with_mesh

    try:
        base, library = read_library_with_mesh(rig.library_path)
    except MimesysError as exc:
        return [str(exc)]
    info["motions"] = len(library)
    from .mesh import mesh_mismatch

    problem = mesh_mismatch(base, mesh, f"library {rig.library_path.name}")
    return [problem] if problem else []


def _check_pieces(rig, info) -> list[str]:
    """[[attach]]: every entry and what it is bound to (info["pieces"]), loose pieces (info["warnings"])."""
    try:
        from evolution.attach_report import piece_report
    except ImportError:
        return []
    problems, warnings, pieces = piece_report(rig)
    info["pieces"] = pieces
    info["warnings"] = warnings
    return problems


def _check_lines(rig, mesh) -> list[str]:
    """Build each Active Line where the evolution package is installed (edge paths, main points)."""
    try:
        from evolution.lines import trace_line
    except ImportError:
        return []
    out = []
    for line in rig.lines.values():
        if not all(0 <= a < mesh.n_vertices for a in line.anchors):
            continue  # reported above
        try:
            trace_line(mesh, line.name, line.anchors, line.closed)
        except MimesysError as exc:
            out.append(str(exc))
    return out
