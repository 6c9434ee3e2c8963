"""Recorded evolution sessions, and their replay into a Basic Motion library.

A session is what an animator did on one Active Line with the evolution core
(`evolution.operators`): every individual made, by which operator, from which parents,
with which inputs (the shape prior asked for, the mutation qualities and link, the mating
weights mode) and the seed of the operator's random numbers; which individuals were saved
as Basic Motions, under which names and clamps; and which were mirrored onto the other
side's line. Replaying it calls the same operators with the same inputs and seeds, so it
rebuilds every genome bit for bit, and the material function turns the saved ones into
motions. Nothing else goes in: no vertex is ever set by hand.

The log is one CSV file (``sessions.csv``), one row per action, columns

    session, id, op, parents, inputs, seed

- ``begin``  (id 0): ``inputs`` = ``line=L|e=E|mu=M|inner=I`` (the line and the material)
- ``random``: ``inputs`` = ``shape=S`` (empty: drawn by the operator's own probabilities)
- ``mutate``: one parent; ``inputs`` = ``q=Q1;Q2;Q3[|link=linked|mirrored]``
- ``mate``: parents separated by ``;``; ``inputs`` = ``weights=per_point|shared``
- ``mirror``: one parent; ``inputs`` = ``line=L2``: the parent's genome reflected in the rig's
  mirror plane onto line L2 (the mirror image of the parent's line, vertex for vertex, or
  the same line when it is its own mirror image); no seed
- ``save``: ``parents`` = the individual; ``inputs`` = ``name=N|clamp=LO;HI``

Individual ids are per session and increase. Seeds are non-negative integers; each
operator call gets ``numpy.random.default_rng(seed)``.

`replay` returns the library; `build_library` also writes it. The motions' ``meta``
(``extras.mimesys.motions[i].meta`` in the file) holds the genome, the line, the material
parameters (those three from `evolution.material`) and the lineage: session, individual,
operator, parents, inputs, seed, and ``ancestry`` — every ancestor as ``[id, op, parents,
inputs, seed]``, the session's ``begin`` first, enough to rebuild the genome from nothing but
the rig.
"""

from __future__ import annotations

import csv
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Action", "Session", "read_log", "write_log", "replay", "build_library", "ReplayError",
           "mirror_genome", "distances_for"]

FIELDS = ["session", "id", "op", "parents", "inputs", "seed"]
OPS = ("begin", "random", "mutate", "mate", "mirror", "save")


class ReplayError(ValueError):
    """A session log that cannot be replayed: names the file, row and what was expected."""


@dataclass(frozen=True)
class Action:
    session: str
    id: int
    op: str
    parents: tuple[int, ...]
    inputs: dict
    seed: int | None
    row: int = 0  # line in the file, for messages

    def record(self) -> list:
        """[id, op, parents, inputs, seed]: the action as it appears in a motion's ancestry."""
        return [self.id, self.op, list(self.parents), dict(self.inputs), self.seed]


@dataclass
class Session:
    name: str
    line: str
    material: dict
    actions: list[Action] = field(default_factory=list)


# ----------------------------------------------------------------------------- the file


def _fmt(value) -> str:
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)  # exact round trip
    return str(value)


def encode_inputs(inputs: dict) -> str:
    parts = []
    for key, value in inputs.items():
        if isinstance(value, (list, tuple)):
            value = ";".join(_fmt(x) for x in value)
        parts.append(f"{key}={_fmt(value)}")
    return "|".join(parts)


_LISTS = {"q", "clamp"}
_FLOATS = {"e", "mu", "inner"}


def decode_inputs(text: str, where: str) -> dict:
    out: dict = {}
    if not text:
        return out
    for part in text.split("|"):
        key, sep, value = part.partition("=")
        if not sep or not key:
            raise ReplayError(f"{where}: inputs must be key=value pairs separated by '|', got {part!r}")
        try:
            if key in _LISTS:
                out[key] = [float(x) for x in value.split(";")]
            elif key in _FLOATS:
                out[key] = float(value)
            else:
                out[key] = value
        except ValueError:
            raise ReplayError(f"{where}: {key}={value!r} is not a number (list)") from None
    return out


def write_log(path: Path, actions: list[Action], header: str = "") -> None:
    """Write `actions` as the CSV log (atomically: temp file + rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        for line in header.splitlines():
            fh.write(f"# {line}\n" if line else "#\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(FIELDS)
        for a in actions:
            w.writerow([a.session, a.id, a.op, ";".join(str(p) for p in a.parents), encode_inputs(a.inputs),
                        "" if a.seed is None else a.seed])
    tmp.replace(path)


def read_log(path: Path) -> dict[str, Session]:
    """Sessions of a log file, in file order; ReplayError naming the row on anything malformed."""
    path = Path(path)
    sessions: dict[str, Session] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [(i, r) for i, r in enumerate(csv.reader(fh), 1) if r and not r[0].startswith("#")]
    if not rows or rows[0][1] != FIELDS:
        raise ReplayError(f"{path}: the first row must be the header {','.join(FIELDS)}")
    for lineno, r in rows[1:]:
        where = f"{path}:{lineno}"
        if len(r) != len(FIELDS):
            raise ReplayError(f"{where}: expected {len(FIELDS)} columns ({','.join(FIELDS)}), got {len(r)}")
        name, ident, op, parents, inputs, seed = r
        if op not in OPS:
            raise ReplayError(f"{where}: unknown op {op!r} (expected one of {', '.join(OPS)})")
        try:
            ident_i = int(ident)
            par = tuple(int(p) for p in parents.split(";")) if parents else ()
            seed_i = int(seed) if seed else None
        except ValueError:
            raise ReplayError(f"{where}: id, parents and seed must be integers, got {ident!r}, {parents!r}, {seed!r}") from None
        act = Action(name, ident_i, op, par, decode_inputs(inputs, where), seed_i, lineno)
        if op == "begin":
            if name in sessions:
                raise ReplayError(f"{where}: session {name!r} begins twice")
            inp = act.inputs
            if "line" not in inp:
                raise ReplayError(f"{where}: a begin row needs line=NAME")
            material = {k: inp[k] for k in ("e", "mu", "inner") if k in inp}
            sessions[name] = Session(name, inp["line"], material)
            continue
        if name not in sessions:
            raise ReplayError(f"{where}: session {name!r} has no begin row before it")
        if op in ("random", "mutate", "mate") and seed_i is None:
            raise ReplayError(f"{where}: a {op} needs a seed")
        sessions[name].actions.append(act)
    return sessions


# ----------------------------------------------------------------------------- replay


def mirror_genome(genome, frame_src, line_dst, symmetry: dict):
    """`genome` reflected in the rig's mirror plane, as a genome of `line_dst`.

    line_dst is either the source line itself (a line that is its own mirror image: main
    point k lands on main point ``frame_src.pairs[k]``) or the mirror image of the source
    line vertex for vertex (main point k lands on main point k)."""
    from evolution.genome import Genome

    axis = "xyz".index(symmetry["axis"])
    normal = np.eye(3)[axis]
    origin = normal * float(symmetry.get("center", 0.0))
    paths = [p.mirrored(normal, origin) for p in genome.paths]
    if line_dst.name == genome.line:
        if not frame_src.rig_plane:
            raise ReplayError(f"line {genome.line!r} is not its own mirror image: mirror onto its twin line")
        out = [None] * len(paths)
        for k, j in enumerate(frame_src.pairs.tolist()):
            out[j] = paths[k]
        paths = out
    return Genome(line_dst.name, tuple(paths), genome.samples)


def _twin(mesh, symmetry: dict) -> np.ndarray:
    from scipy.spatial import cKDTree

    axis = "xyz".index(symmetry["axis"])
    v = mesh.vertices.astype(np.float64)
    m = v.copy()
    m[:, axis] = 2.0 * float(symmetry.get("center", 0.0)) - m[:, axis]
    d, twin = cKDTree(v).query(m, workers=1)
    if d.max() > 1e-6 * mesh.d_max:
        raise ReplayError(f"{mesh.name}: not mirror-symmetric vertex for vertex (off by {d.max():.3g})")
    return twin


def carry_parts(mesh, line, d):
    """`d` with the vertices of the mesh's other components (the eyeballs) reached through the line's
    component: each gets the surface distance of its nearest vertex there plus the gap between them,
    so a motion of the line carries them with the surface round them (a head turn takes the eyes); a
    round piece (an eyeball) takes its centre's distances in every vertex, and moves whole."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from evolution.distances import LineDistances
    from evolution.lines import edge_graph

    labels = connected_components(edge_graph(mesh), directed=False)[1]
    own = labels == labels[int(line.vertices[0])]
    if own.all():
        return d
    v = mesh.vertices.astype(np.float64)
    host_ids = np.flatnonzero(own)
    tree = cKDTree(v[host_ids])
    gap, near = tree.query(v[~own], workers=1)
    surface = d.surface.copy()
    surface[:, ~own] = d.surface[:, host_ids[near]] + gap[None, :].astype(np.float32)
    space = d.space
    for k in np.unique(labels[~own]).tolist():
        ids = np.flatnonzero(labels == k)
        p = v[ids]
        centre = 0.5 * (p.min(axis=0) + p.max(axis=0))  # exact arithmetic: the same bits on every CPU
        r = np.sqrt(((p - centre) ** 2).sum(axis=1))
        if r.std() > ROUND * r.mean():
            continue  # an arm: its vertices follow the surface round them, each its own way
        # a ball (an eyeball) moves whole, as its centre would: every vertex takes the distances of the centre
        # (to its nearest host vertex plus the gap; in space, straight), so a head turn carries the ball with its
        # socket instead of bending it (a pupil cut in two); the lids, a shell round that centre, stay clear
        g, j = tree.query(centre, workers=1)
        if space is d.space:
            space = d.space.copy()
        surface[:, ids] = (d.surface[:, host_ids[j]] + np.float32(g))[:, None]
        rel = v[line.vertices] - centre
        to_centre = np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1] + rel[:, 2] * rel[:, 2])  # fixed order
        space[:, ids] = to_centre.astype(space.dtype)[:, None]
    return LineDistances(surface=surface, space=space, method=d.method)


ROUND = 0.01
"""A carried piece whose vertices lie within this share of their mean distance from its centre is a ball."""


def _half_distances(mesh, line, twin: np.ndarray, method: str):
    """Distances of a line that is its own mirror image: solved from its vertices on the frog's left
    (x >= 0) only, the others' rows reflected from their twins', so they are mirror-exact and half
    the heat solves are saved. Cached on disk per (mesh, line, method) like `line_distances`."""
    import os

    from evolution.distances import LineDistances, solver_tag, space_distances, surface_distances
    from runtime.rig import cache_dir

    verts = line.vertices
    pos = {int(v): i for i, v in enumerate(verts.tolist())}
    partner = np.array([pos[int(t)] for t in twin[verts]])
    left = np.flatnonzero(mesh.vertices[verts, 0] >= 0.0)
    path = cache_dir() / "evolution" / f"half-{mesh.content_hash[:24]}-{line.key}-{solver_tag(method)}-v1.npz"
    surface_left = None
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                if np.array_equal(z["sources"], verts[left]):
                    surface_left = z["surface"]
        except (OSError, ValueError, KeyError):
            surface_left = None  # a damaged cache file is recomputed and replaced
    if surface_left is None:
        surface_left = surface_distances(mesh, verts[left], method).astype(np.float32)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.tmp{os.getpid()}.npz")
        np.savez(tmp, surface=surface_left, sources=verts[left])
        os.replace(tmp, path)
    space_left = space_distances(mesh, verts[left])
    row = np.full(len(verts), -1)
    row[left] = np.arange(len(left))
    surface = np.empty((len(verts), mesh.n_vertices), np.float32)
    space = np.empty_like(surface)
    for i in range(len(verts)):
        if row[i] >= 0:
            surface[i], space[i] = surface_left[row[i]], space_left[row[i]]
        else:  # a vertex on the right: its twin's row, reflected
            surface[i] = surface_left[row[partner[i]]][twin]
            space[i] = space_left[row[partner[i]]][twin]
    return LineDistances(surface=surface, space=space, method=method)


def distances_for(mesh, lines: dict, symmetry: dict | None, method: str = "heat", carry: set | None = None) -> dict:
    """LineDistances per line name. A line that is the mirror image of another (vertex for vertex)
    gets that line's distances reflected; a line that is its own mirror image is solved from its
    left half and reflected (`_half_distances`). So mirrored genomes give motions that are mirror
    images up to float32 rounding, and half the heat solves are saved."""
    from evolution.distances import LineDistances, line_distances

    twin = _twin(mesh, symmetry) if symmetry else None
    out: dict = {}
    by_vertices = {tuple(L.vertices.tolist()): name for name, L in lines.items()}
    for name in sorted(lines):
        L = lines[name]
        if name in out:
            continue
        mirror_name = None
        if twin is not None:
            mirror_name = by_vertices.get(tuple(twin[L.vertices].tolist()))
        if mirror_name is not None and mirror_name != name and mirror_name in out:
            src = out[mirror_name]
            out[name] = LineDistances(surface=np.ascontiguousarray(src.surface[:, twin]),
                                      space=np.ascontiguousarray(src.space[:, twin]), method=src.method)
            continue
        if twin is not None and mirror_name == name:
            d = _half_distances(mesh, L, twin, method)
        else:
            d = line_distances(mesh, L, method)
        if carry and name in carry:
            d = carry_parts(mesh, L, d)
        out[name] = d
        if mirror_name is not None and mirror_name != name:
            out[mirror_name] = LineDistances(surface=np.ascontiguousarray(d.surface[:, twin]),
                                             space=np.ascontiguousarray(d.space[:, twin]), method=d.method)
    return out


def carrying_lines(rig) -> set[str]:
    """Lines whose motions carry the mesh's other components: ``carry = true`` in their rig.toml table."""
    raw = rig.raw.get("lines") or {}
    return {n for n, t in raw.items() if isinstance(t, dict) and t.get("carry") is True}


def _ancestry(ident: int, acts: dict[int, Action], begin: list) -> list[list]:
    seen: set[int] = set()
    todo = [ident]
    while todo:
        i = todo.pop()
        if i in seen:
            continue
        seen.add(i)
        todo.extend(acts[i].parents)
    return [begin] + [acts[i].record() for i in sorted(seen)]


def replay(rig, log_path: Path, names: list[str] | None = None, *, method: str = "heat"):
    """(Library, {motion: (session, individual)}) of the saved motions of the log's sessions
    (`names`: only those sessions), over the rig's mesh, in log order."""
    from evolution.errors import EvolutionError
    from evolution.lines import line_from_rig
    from evolution.material import Material, MaterialParams, single_threaded_blas
    from evolution.operators import LineFrame, mate, mutate, random_genome
    from runtime.motion import Library

    sessions = read_log(log_path)
    if names:
        missing = [n for n in names if n not in sessions]
        if missing:
            raise ReplayError(f"{log_path}: no session {missing[0]!r} (sessions: {', '.join(sessions)})")
        sessions = {n: sessions[n] for n in names}
    mesh = rig.mesh
    S = int(rig.material["samples"])
    used = set()
    for s in sessions.values():
        used.add(s.line)
        used.update(a.inputs["line"] for a in s.actions if a.op == "mirror")
    try:
        lines = {n: line_from_rig(rig, n) for n in sorted(used)}
    except EvolutionError as exc:
        raise ReplayError(f"{log_path}: {exc}") from None
    frames = {n: LineFrame.of(mesh, L, S, rig.symmetry) for n, L in lines.items()}
    dists = distances_for(mesh, lines, rig.symmetry, method, carrying_lines(rig))
    motions, where = [], {}
    materials: dict = {}
    with single_threaded_blas():
        for s in sessions.values():
            params = MaterialParams.of({**rig.material, "elasticity": s.material.get("e", rig.material["elasticity"]),
                                        "mu": s.material.get("mu", rig.material["mu"]),
                                        "inner": s.material.get("inner", rig.material["inner"])})
            genomes: dict[int, object] = {}
            acts: dict[int, Action] = {}
            for a in s.actions:
                at = f"{log_path}:{a.row}"
                if a.op == "save":
                    (ident,) = a.parents if len(a.parents) == 1 else (None,)
                    if ident not in genomes:
                        raise ReplayError(f"{at}: save of individual {a.parents} that session {s.name!r} has not made")
                    g = genomes[ident]
                    name = a.inputs.get("name")
                    if not name:
                        raise ReplayError(f"{at}: a save needs name=MOTION")
                    key = (g.line, params)
                    if key not in materials:
                        materials[key] = Material(mesh, lines[g.line], dists[g.line], params)
                    clamp = tuple(a.inputs.get("clamp", [0.0, 1.0]))
                    meta = {"session": s.name, "individual": ident, "operator": acts[ident].op,
                            "parents": list(acts[ident].parents), "inputs": acts[ident].inputs,
                            "seed": acts[ident].seed,
                            "ancestry": _ancestry(ident, acts, [0, "begin", [], {"line": s.line, **s.material}, None])}
                    m = materials[key].motion(g, name=name, meta=meta)
                    m.clamp = (float(clamp[0]), float(clamp[1]))
                    motions.append(m)
                    where[name] = (s.name, ident)
                    continue
                if a.id in genomes:
                    raise ReplayError(f"{at}: individual {a.id} of session {s.name!r} is made twice")
                for p in a.parents:
                    if p not in genomes:
                        raise ReplayError(f"{at}: parent {p} does not exist (yet) in session {s.name!r}")
                rng = np.random.default_rng(a.seed) if a.seed is not None else None
                frame = frames[s.line]
                if a.op == "random":
                    g, _ = random_genome(frame, rng, a.inputs.get("shape") or None)
                elif a.op == "mutate":
                    parent = genomes[a.parents[0]]
                    g, _ = mutate(parent, a.inputs["q"], frames[parent.line], rng, link=a.inputs.get("link"))
                elif a.op == "mate":
                    g, _ = mate([genomes[p] for p in a.parents], frames[genomes[a.parents[0]].line], rng,
                                weights=a.inputs.get("weights", "per_point"))
                elif a.op == "mirror":
                    parent = genomes[a.parents[0]]
                    g = mirror_genome(parent, frames[parent.line], lines[a.inputs["line"]], rig.symmetry)
                genomes[a.id] = g
                acts[a.id] = a
    return Library(mesh.n_vertices, motions, meta={"character": rig.name}), where


def library_extras(rig) -> dict:
    """The extras.mimesys.extras block of a replayed library: the rig's lines and material defaults."""
    return {"material": dict(rig.material),
            "lines": {n: {"anchors": list(L.anchors), "closed": bool(L.closed)} for n, L in sorted(rig.lines.items())}}


def build_library(rig, log_path: Path, out: Path, names: list[str] | None = None) -> Path:
    """Replay the sessions (all, or `names`) and write the library file `out` (GLB, atomically).

    The same call serves the bundled build and ``mimesys evolve RIG --replay``: replaying every
    session of the rig's log onto the rig writes its motions.glb byte for byte."""
    from runtime.library import write_library

    library, _ = replay(rig, log_path, names)
    library.meta.update({"generator": "rigs/frog/replay.py",
                         "sessions": hashlib.sha256(Path(log_path).read_bytes()).hexdigest()[:16]})
    write_library(out, library, rig.mesh, extras=library_extras(rig))
    return Path(out)


def replay_command(args) -> int:
    """``mimesys evolve RIG --replay SESSION [--export OUT.glb] [--json]``.

    SESSION: ``all`` (every session of the rig's log), session names of it (comma-separated),
    or a log file (all its sessions). Writes the library (default: into the cache), prints its
    SHA-256 and, when every session of the rig's own log was replayed, whether it is the rig's
    library byte for byte (exit 1 if not)."""
    import json
    import tempfile

    from runtime.rig import cache_dir, load_rig

    rig = load_rig(args.rig)
    own = rig.file("sessions")
    spec = args.replay
    if Path(spec).is_file():
        log, names = Path(spec), None
    elif own is None or not own.is_file():
        raise ReplayError(f"{rig.directory / 'rig.toml'}: the rig has no recorded sessions (sessions = ...); "
                          f"pass a session log file")
    else:
        log = own
        names = None if spec == "all" else [n for n in spec.split(",") if n]
    out = Path(args.export) if args.export else None
    if out is None:
        tmpdir = Path(tempfile.mkdtemp(prefix="replay-", dir=cache_dir()))
        out = tmpdir / "motions.glb"
    build_library(rig, log, out, names)
    digest = hashlib.sha256(out.read_bytes()).hexdigest()
    comparable = names is None and own is not None and log.resolve() == own.resolve() and rig.library_path is not None
    identical = None
    if comparable and rig.library_path.is_file():
        identical = rig.library_path.read_bytes() == out.read_bytes()
    result = {"rig": str(rig.directory), "log": str(log), "sessions": len(names) if names else len(read_log(log)),
              "motions": len(replay_names(log, names)), "export": str(out), "sha256": digest,
              "library": str(rig.library_path) if comparable else None, "identical": identical}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"replayed {result['sessions']} sessions, {result['motions']} motions -> {out} (sha256 {digest[:16]})")
        if identical is not None:
            print("identical to " + str(rig.library_path) if identical else f"DIFFERS from {rig.library_path}")
    return 1 if identical is False else 0


def replay_names(log: Path, names: list[str] | None = None) -> list[str]:
    """The motion names the sessions save, in order."""
    out = []
    for s in read_log(log).values():
        if names and s.name not in names:
            continue
        out += [a.inputs["name"] for a in s.actions if a.op == "save"]
    return out
