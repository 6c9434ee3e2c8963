"""Rig directories: ``rig.toml`` naming a mesh, a library, a mapping, lines and defaults.

A rig argument is either a directory (or its ``rig.toml``) or the name of a bundled
rig (``frog``). Bundled rigs ship as a generator (``rigs/NAME/build.py``), not as
binary meshes: the first use builds them into the user's cache, keyed by a hash of
the generator's source, so a changed generator rebuilds and an unchanged one is
instant.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.resources
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .errors import RigError
from .limits import load_toml

__all__ = ["Rig", "Line", "load_rig", "resolve_rig", "bundled_rig", "bundled_rigs", "cache_dir", "build_key"]

MATERIAL_DEFAULTS = {"elasticity": 0.3, "mu": 2.0, "inner": 0.5, "samples": 4}


@dataclass
class Line:
    """An Active Line as declared in rig.toml: anchors in order, open or closed."""

    name: str
    anchors: list[int]
    closed: bool = False


@dataclass
class Rig:
    name: str
    directory: Path
    mesh_path: Path
    library_path: Path | None
    mapping_path: Path | None
    symmetry: dict | None
    material: dict
    lines: dict[str, Line]
    raw: dict = field(default_factory=dict, repr=False)
    attach: list = field(default_factory=list)  # [[attach]] entries (runtime.parts.AttachSpec)
    closeup: list = field(default_factory=list)  # line names whose anchors frame the face close-up
    _mesh: object = field(default=None, repr=False)
    _library: object = field(default=None, repr=False)
    _parts: object = field(default=None, repr=False)
    _skin: object = field(default=None, repr=False)

    @property
    def mesh(self):
        """The rig's Mesh (loaded once)."""
        if self._mesh is None:
            from .mesh import load_mesh

            self._mesh = load_mesh(self.mesh_path, gltf_mesh=self.gltf_mesh)
        return self._mesh

    @property
    def library(self):
        """The rig's Library (loaded once); RigError if the rig has none yet, or if the
        library was made for another mesh than the rig's (see mesh.mesh_mismatch)."""
        if self._library is None:
            if self.library_path is None:
                raise RigError(f"{self.directory / 'rig.toml'}: the rig has no library yet")
            from .library import read_library
            from .mesh import mesh_mismatch

            library = read_library(self.library_path, mesh_name=self.gltf_mesh)
            problem = mesh_mismatch(library.base_mesh, self.mesh, f"library {self.library_path.name}")
            if problem:
                raise RigError(f"{self.directory / 'rig.toml'}: {problem} ({self.mesh_path.name})")
            self._library = library
        return self._library

    @property
    def gltf_mesh(self) -> str | None:
        """rig.toml's ``gltf_mesh``: which mesh of a glTF scene is the character (by mesh or node
        name), for files with several meshes with morph targets."""
        value = self.raw.get("gltf_mesh")
        if value is not None and not isinstance(value, str):
            raise RigError(f"{self.directory / 'rig.toml'}: gltf_mesh must be a mesh or node name, got {value!r}")
        return value

    @property
    def parts(self) -> dict:
        """{name: sorted vertex ids} of the mesh file's named parts (OBJ o/g/usemtl, glTF materials; loaded once)."""
        if self._parts is None:
            from .parts import mesh_parts

            self._parts = mesh_parts(self.mesh_path, self.gltf_mesh)
        return self._parts

    def piece_vertices(self, spec) -> "np.ndarray":
        """(k,) int64 sorted vertex ids of one ``[[attach]]`` entry's parts; RigError naming an unknown part."""
        from .parts import resolve_names

        where = f"{self.directory / 'rig.toml'} [[attach]] #{spec.index + 1}"
        return resolve_names(spec.parts, self.parts, self.mesh.n_vertices, where)

    @property
    def skin_mask(self) -> "np.ndarray":
        """(V,) bool: True for the skin, the vertices no ``[[attach]]`` entry names (all of them without
        entries). Picks prefer these: a click on the lid lands on the lid, not on a lash in front of it."""
        if self._skin is None:
            import numpy as np

            mask = np.ones(self.mesh.n_vertices, bool)
            for spec in self.attach:
                mask[self.piece_vertices(spec)] = False
            mask.flags.writeable = False  # shared: a caller that wants to edit it copies it
            self._skin = mask
        return self._skin

    def closeup_points(self):
        """(N, 3) rest positions of the anchors of the `closeup` lines (what a face close-up frames),
        or None when rig.toml names none."""
        if not self.closeup:
            return None
        ids = sorted({a for n in self.closeup for a in self.lines[n].anchors})
        return self.mesh.vertices[ids]

    def file(self, key: str) -> Path | None:
        """A path named in rig.toml, resolved inside the rig directory."""
        value = self.raw.get(key)
        return None if value is None else _inside(self.directory, value, key)


def cache_dir() -> Path:
    base = os.environ.get("MIMESYS_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mimesys"
    )
    path = Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path


def bundled_rigs() -> list[str]:
    root = importlib.resources.files("rigs")
    return sorted(p.name for p in root.iterdir() if p.is_dir() and (p / "build.py").is_file())


def resolve_rig(spec: str | os.PathLike) -> Path:
    """The directory of a rig given as a path or a bundled name (building it if needed)."""
    p = Path(spec)
    if p.is_file() and p.name == "rig.toml":
        return p.parent
    if p.is_dir() and (p / "rig.toml").is_file():
        return p
    name = str(spec)
    if name in bundled_rigs():  # a stray folder named like a bundled rig does not hide it
        return _build_bundled(name)
    if p.is_dir():
        return p  # load_rig says what is missing
    raise RigError(f"{spec}: no such rig directory, and not a bundled rig ({', '.join(bundled_rigs())})")


def bundled_rig(name: str) -> Path:
    """The directory of the bundled rig `name`, built on first use."""
    if name not in bundled_rigs():
        raise RigError(f"no bundled rig {name!r} (bundled: {', '.join(bundled_rigs())})")
    return _build_bundled(name)


# What shapes a bundled rig's files besides its own folder: our packages' sources (the builder
# imports the mesh, library, evolution and device code) and the libraries that compute or write
# its numbers. A change to any of them builds the rig again instead of reusing a stale cache.
BUILD_PACKAGES = ("runtime", "evolution", "devices", "rigs")
BUILD_LIBRARIES = ("numpy", "scipy", "numba", "llvmlite", "scikit-image", "trimesh", "potpourri3d",
                   "mcap", "zstandard")


def _package_files(root, prefix: str = ""):
    """(relative name, Traversable) of every .py under `root`, and of the rig data files, sorted."""
    for item in sorted(root.iterdir(), key=lambda x: x.name):
        name = f"{prefix}{item.name}"
        if item.is_dir():
            if item.name != "__pycache__" and not item.name.startswith("."):
                yield from _package_files(item, name + "/")
        elif item.name.endswith((".py", ".toml", ".csv")):
            yield name, item


def build_key(name: str) -> str:
    """The cache key of bundled rig `name`: a SHA-256 of the sources under `BUILD_PACKAGES`, the rig
    folder's data files, the versions of `BUILD_LIBRARIES`, Python's and the C library's."""
    import platform
    from importlib import metadata

    digest = hashlib.sha256(f"rig {name}\n".encode())
    for pkg in BUILD_PACKAGES:
        for rel, item in _package_files(importlib.resources.files(pkg)):
            if pkg == "rigs" and not rel.endswith(".py") and not rel.startswith(f"{name}/"):
                continue  # another rig's data
            digest.update(f"{pkg}/{rel}\n".encode())
            digest.update(item.read_bytes())
    for lib in BUILD_LIBRARIES:
        try:
            version = metadata.version(lib)
        except metadata.PackageNotFoundError:
            version = "absent"
        digest.update(f"{lib} {version}\n".encode())
    digest.update(f"python {platform.python_implementation()} {platform.python_version()} "
                  f"{platform.machine()} {' '.join(platform.libc_ver())}\n".encode())
    digest.update(f"espeak-ng {_espeak_version()}\n".encode())  # the Frog's voice is spoken at build time
    return digest.hexdigest()


def _espeak_version() -> str:
    """The espeak-ng program's version line, or "absent" (a Frog built without it is silent, and one
    built after it is installed speaks: a different build)."""
    import shutil
    import subprocess

    exe = shutil.which("espeak-ng")
    if exe is None:
        return "absent"
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return "unusable"
    return " ".join(out.split()[:4]) or "unknown"


_BUILD_KEYS: dict[str, str] = {}  # per process: the sources and libraries do not change under it


def _build_bundled(name: str) -> Path:
    if name not in _BUILD_KEYS:
        _BUILD_KEYS[name] = build_key(name)
    out = cache_dir() / "rigs" / f"{name}-{_BUILD_KEYS[name][:12]}"
    if (out / "rig.toml").is_file():
        _touch(out)
        return out
    with _build_lock(out.parent, name):  # two processes starting at once on a fresh install build it once
        if (out / "rig.toml").is_file():  # built by the process we waited for
            _touch(out)
            return out
        builder = importlib.import_module(f"rigs.{name}.build")
        print(f"building the bundled rig '{name}' into {out} (first use only)", file=sys.stderr)
        tmp = out.with_name(out.name + f".tmp{os.getpid()}")
        tmp.mkdir(parents=True, exist_ok=True)
        builder.build(tmp)
        try:
            os.replace(tmp, out)  # atomic: a half-built rig is never visible
        except OSError:
            if not (out / "rig.toml").is_file():
                raise
        prune_builds(name, keep=out)
    return out


@contextlib.contextmanager
def _build_lock(directory: Path, name: str):
    """An exclusive lock on ``DIRECTORY/.NAME.build-lock`` while a bundled rig is built (advisory, released
    when the process ends however it ends); where locks cannot be taken, none (builds stay atomic)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    directory.mkdir(parents=True, exist_ok=True)
    try:
        fh = open(directory / f".{name}.build-lock", "a+b")
    except OSError:  # a read-only cache: the build itself will say so
        yield
        return
    with fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


STALE_BUILD_S = 24 * 3600.0
"""Another build of a bundled rig (an older version of the code or a library) unused this long is
removed when a new one is made: each is about 64 MB, and every upgrade makes one."""


def _touch(path: Path) -> None:
    try:
        os.utime(path)  # "last used": what prune_builds reads
    except OSError:
        pass


def prune_builds(name: str, keep: Path, now: float | None = None) -> list[Path]:
    """Remove the other builds of bundled rig `name` not used for `STALE_BUILD_S`, and half-made ones
    (``NAME-KEY.tmpPID``) whose process is gone; returns what was removed. Never raises."""
    import re
    import shutil
    import time

    pattern = re.compile(rf"^{re.escape(name)}-[0-9a-f]{{12}}(?:\.tmp(\d+))?$")
    now = time.time() if now is None else now
    removed = []
    for item in keep.parent.iterdir():
        m = pattern.match(item.name)
        if not m or item == keep or not item.is_dir():
            continue
        try:
            if m.group(1) is not None:  # a build in progress, or one whose process died
                pid = int(m.group(1))
                try:
                    os.kill(pid, 0)
                    continue  # still building
                except ProcessLookupError:
                    pass
                except PermissionError:
                    continue
            elif now - item.stat().st_mtime < STALE_BUILD_S:
                continue
            shutil.rmtree(item)
            removed.append(item)
        except OSError:
            continue
    return removed


def _inside(directory: Path, value: object, key: str) -> Path:
    if not isinstance(value, str) or not value:
        raise RigError(f"{directory / 'rig.toml'}: '{key}' must be a relative file name, got {value!r}")
    path = (directory / value).resolve()
    if not path.is_relative_to(directory.resolve()):
        raise RigError(f"{directory / 'rig.toml'}: '{key}' = {value!r} escapes the rig directory")
    return path


def load_rig(spec: str | os.PathLike) -> Rig:
    """Parse a rig's rig.toml (files are checked by `check_rig`, loaded on first use)."""
    directory = resolve_rig(spec)
    toml_path = directory / "rig.toml"
    if not toml_path.is_file():
        raise RigError(f"{directory}: no rig.toml in the rig directory")
    try:
        text = toml_path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RigError(f"{toml_path}: not valid TOML: {exc}") from None
    raw = load_toml(text, str(toml_path), RigError)
    if "mesh" not in raw:
        raise RigError(f"{toml_path}: 'mesh' is required (the mesh file, relative to rig.toml)")
    mesh_path = _inside(directory, raw["mesh"], "mesh")
    library_path = _inside(directory, raw["library"], "library") if "library" in raw else None
    mapping_path = _inside(directory, raw["mapping"], "mapping") if "mapping" in raw else None
    for table in ("material", "lines"):
        if not isinstance(raw.get(table, {}), dict):
            raise RigError(f"{toml_path}: [{table}] must be a table, got {raw[table]!r}")
    material = dict(MATERIAL_DEFAULTS)
    for key, value in (raw.get("material") or {}).items():
        if key not in MATERIAL_DEFAULTS:
            raise RigError(f"{toml_path}: unknown [material] key {key!r} (expected {sorted(MATERIAL_DEFAULTS)})")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise RigError(f"{toml_path}: [material] {key} must be a number, got {value!r}")
        material[key] = value
    if int(material["samples"]) < 1:
        raise RigError(f"{toml_path}: [material] samples must be >= 1, got {material['samples']}")
    material["samples"] = int(material["samples"])
    lines: dict[str, Line] = {}
    for lname, spec_ in (raw.get("lines") or {}).items():
        anchors = spec_.get("anchors") if isinstance(spec_, dict) else None
        if not isinstance(anchors, list) or not all(isinstance(a, int) and not isinstance(a, bool) for a in anchors):
            raise RigError(f"{toml_path}: [lines.{lname}] anchors must be a list of vertex ids, got {anchors!r}")
        if len(anchors) < 2:
            raise RigError(f"{toml_path}: [lines.{lname}] needs at least 2 anchors, got {len(anchors)}")
        lines[lname] = Line(lname, list(anchors), bool(spec_.get("closed", False)))
    from .parts import attach_specs

    attach = attach_specs(raw, str(toml_path))
    symmetry = raw.get("symmetry")
    if symmetry is not None:
        center = symmetry.get("center", 0.0) if isinstance(symmetry, dict) else None
        if not isinstance(center, (int, float)) or isinstance(center, bool) \
                or symmetry.get("axis") not in ("x", "y", "z"):
            raise RigError(f"{toml_path}: symmetry must be {{ axis = \"x\"|\"y\"|\"z\", center = 0.0 }}, got {symmetry!r}")
        symmetry = {"axis": symmetry["axis"], "center": float(symmetry.get("center", 0.0))}
    closeup = raw.get("closeup", [])
    if not isinstance(closeup, list) or not all(isinstance(n, str) for n in closeup):
        raise RigError(f"{toml_path}: closeup must be a list of line names, got {closeup!r}")
    unknown = [n for n in closeup if n not in lines]
    if unknown:
        raise RigError(f"{toml_path}: closeup names lines the rig does not have: {unknown} "
                       f"(its lines: {sorted(lines)})")
    return Rig(
        name=str(raw.get("name", directory.name)),
        directory=directory,
        mesh_path=mesh_path,
        library_path=library_path,
        mapping_path=mapping_path,
        symmetry=symmetry,
        material=material,
        lines=lines,
        raw=raw,
        attach=attach,
        closeup=list(closeup),
    )
