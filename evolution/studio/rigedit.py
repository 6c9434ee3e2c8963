"""Writing a rig's ``rig.toml`` from the studio: new Active Lines, and rigs for a bare mesh.

Edits go through tomlkit, so the user's comments, key order and formatting survive;
the file is replaced atomically (temp file + rename) with the old file's permissions (a new
file gets the umask's), and the result is parsed back with the runtime's own reader before
it replaces the old one, so a bad edit never reaches the disk.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from runtime.rig import Line

from ..errors import EvolutionError
from ..lines import trace_line

__all__ = ["save_line", "delete_line", "rig_for_mesh", "set_library", "set_mapping", "write_atomic", "LINE_NAME_RE"]

LINE_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def _write_checked(path: Path, text: str) -> None:
    from runtime.rig import load_rig

    with tempfile.TemporaryDirectory(prefix=".rigcheck-", dir=path.parent) as check:
        (Path(check) / "rig.toml").write_text(text, encoding="utf-8")
        try:
            load_rig(check)  # the runtime's reader (it checks the files themselves on use)
        except Exception as exc:
            raise EvolutionError(f"{path}: the edited rig.toml would not load: {exc}") from None
    write_atomic(path, text)


def _mode(path: Path) -> int:
    """The permission bits `path` has (a new file: what the umask gives an ordinary file)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_atomic(path: Path, text: str) -> None:
    """Replace `path` with `text` atomically (temp file, fsync, rename), keeping its permission bits
    (mkstemp makes 0600 files: without this an edit turned a 0644 rig.toml into 0600)."""
    mode = _mode(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fchmod(fh.fileno(), mode)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_line(rig, name: str, anchors: list[int], closed: bool) -> Path:
    """Add (or replace) ``[lines.NAME]`` in the rig's rig.toml, keeping everything else as it was.

    The line must trace on the rig's mesh; the rig object's ``lines`` are updated too.
    """
    import tomlkit

    if not name or not LINE_NAME_RE.match(name):
        raise EvolutionError(f"line name {name!r}: use letters, digits, '_' or '-'")
    anchors = [int(a) for a in anchors]
    trace_line(rig.mesh, name, anchors, closed)  # EvolutionError naming the failing anchor
    path = Path(rig.directory) / "rig.toml"
    doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    lines = doc.get("lines")
    if lines is None:
        lines = tomlkit.table(is_super_table=True)
        doc.add("lines", lines)
    table = tomlkit.table()
    table.add("anchors", tomlkit.array(anchors))
    table.add("closed", bool(closed))
    if name in lines:
        lines[name] = table
    else:
        lines.add(name, table)
    _write_checked(path, tomlkit.dumps(doc))
    rig.lines[name] = Line(name, anchors, bool(closed))
    return path


def delete_line(rig, name: str) -> Path:
    """Take ``[lines.NAME]`` out of the rig's rig.toml (everything else stays as it was). Individuals
    made on it keep their stored version (``evolution.session``): they still open and export."""
    import tomlkit

    path = Path(rig.directory) / "rig.toml"
    doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    lines = doc.get("lines")
    if lines is None or name not in lines:
        raise EvolutionError(f"{path}: no [lines.{name}] to delete")
    del lines[name]
    _write_checked(path, tomlkit.dumps(doc))
    rig.lines.pop(name, None)
    return path


def rig_for_mesh(mesh_path: str | Path) -> Path:
    """The rig directory of a bare mesh file: its folder, with a rig.toml naming it (written,
    with tomlkit, when the folder has none). A folder whose rig.toml names another mesh is an error."""
    import tomlkit

    mesh_path = Path(mesh_path)
    directory = mesh_path.resolve().parent
    toml = directory / "rig.toml"
    if toml.is_file():
        doc = tomlkit.parse(toml.read_text(encoding="utf-8"))
        if Path(str(doc.get("mesh", ""))).name != mesh_path.name:
            raise EvolutionError(f"{toml}: this folder's rig is for mesh {doc.get('mesh')!r}, not {mesh_path.name!r}; "
                                 "open the folder, or move the mesh into a folder of its own")
        return directory
    doc = tomlkit.document()
    doc.add(tomlkit.comment(f"A rig for {mesh_path.name}, written by the Mimesys studio; add lines there."))
    doc.add("name", mesh_path.stem)
    doc.add("mesh", mesh_path.name)
    _write_checked(toml, tomlkit.dumps(doc))
    return directory


def set_library(rig, library_path: str | Path) -> Path | None:
    """Name `library_path` as the rig's library in rig.toml when the rig has none yet and the file
    lies in the rig's folder (so ``mimesys perform`` loads what the studio exported); returns the
    rig.toml written, or None when nothing needed changing."""
    import tomlkit

    library_path = Path(library_path).resolve()
    directory = Path(rig.directory).resolve()
    if rig.library_path is not None or not library_path.is_relative_to(directory):
        return None
    path = directory / "rig.toml"
    doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    doc["library"] = library_path.relative_to(directory).as_posix()
    _write_checked(path, tomlkit.dumps(doc))
    rig.library_path = library_path
    return path


def set_mapping(rig, mapping_path: str | Path) -> Path:
    """Name `mapping_path` (in the rig's folder) as the rig's mapping in rig.toml; returns rig.toml."""
    import tomlkit

    mapping_path = Path(mapping_path).resolve()
    directory = Path(rig.directory).resolve()
    if not mapping_path.is_relative_to(directory):
        raise EvolutionError(f"{mapping_path}: a rig's mapping must lie in its folder {directory}")
    path = directory / "rig.toml"
    doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    doc["mapping"] = mapping_path.relative_to(directory).as_posix()
    _write_checked(path, tomlkit.dumps(doc))
    rig.mapping_path = mapping_path
    return path
