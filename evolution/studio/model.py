"""The studio's state and operations, without a window.

Everything a click does goes through here, and everything that must survive goes
into the session (``evolution.session``, one committed SQLite transaction per action):
random / mutate / mate / drag create individuals, pin and unpin change the population,
keep saves a named Basic Motion, undo and redo move through the actions. What is not
in the session is view state: the current line, the selection, the qualities and
locks, the shape priors, the camera.

The grid holds ``cells`` individuals of the current line: the pinned ones (the
session's population — "keep individuals across generations") first, then the last
operation's descendants. An operation fills the cells that are not pinned, so pins
stay in view while new generations come and go.

Random numbers: every operation draws from ``default_rng([seed, n])`` with n the
number of individuals in the session before it, recorded in the action's params, so
a session replays exactly and a reopened session goes on deterministically.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runtime.motion import BasicMotion, Library

from ..distances import line_distances
from ..errors import EvolutionError
from ..genome import Genome, MainPath
from ..lines import ActiveLine, line_from_rig
from ..material import Material, MaterialParams, single_threaded_blas
from ..operators import MATE_WEIGHTS, SHAPES, LineFrame, mate, mutate, random_genome
from ..session import Individual, NewIndividual, Session
from .normals import RegionShapes

__all__ = ["Studio", "StudioError", "LineWork", "session_meta", "DEFAULT_QUALITY"]

DEFAULT_QUALITY = 0.5
LINKS = (None, "linked", "mirrored")
_MOTION_CACHE = 256  # Basic Motions kept in memory (a Frog motion is ≈1 MB)


class StudioError(EvolutionError):
    """An operation that cannot be done now (nothing selected, too few parents, …)."""


@dataclass(eq=False)
class LineWork:
    """What the operators and the views need of one line, built once per line."""

    line: ActiveLine
    material: Material
    frame: LineFrame
    shapes: RegionShapes


def session_meta(rig, params: MaterialParams) -> dict:
    """What a studio session is bound to: the mesh (vertex positions, faces) and the material."""
    return {"mesh": rig.mesh.signature, "material": params.to_json()}


class Studio:
    """One rig, one session, the current view state.

    rig     : a ``runtime.rig.Rig`` with at least one line (or none yet: lines can be added)
    session : an open ``Session``
    """

    def __init__(self, rig, session: Session, *, seed: int = 0, cells: int = 9, distance_method: str | None = None,
                 clock=time.perf_counter):
        if cells < 1:
            raise StudioError(f"the grid needs at least one cell, got {cells}")
        self.rig = rig
        self.mesh = rig.mesh
        self.params = MaterialParams.of(rig.material)
        self.session = session
        self.seed = int(seed)
        self.cells = int(cells)
        self.distance_method = distance_method
        self._clock = clock
        self._work: dict[str, LineWork] = {}
        self._individuals: dict[int, Individual] = {}
        self._motions: OrderedDict[int, BasicMotion] = OrderedDict()
        self.priors = {name: True for name in SHAPES}
        self.link: str | None = None
        self.mate_weights = "per_point"
        self._qualities: dict[str, list[float]] = {}
        self._locks: dict[str, list[bool]] = {}
        self.selection: list[int] = []
        self.focus: int | None = None
        self.timings: dict[str, float] = {}
        self.line: str | None = None
        self.problems: list[str] = []  # lines that did not trace (shown, not fatal)
        last = session.descendants + session.population
        start = [self.individual(last[0]).genome.line] if last else []
        for name in [n for n in start if n in rig.lines] + [n for n in rig.lines if n not in start]:
            try:
                self.set_line(name)
                break
            except EvolutionError as exc:
                self.problems.append(str(exc))

    # ------------------------------------------------------------------ lines
    @property
    def lines(self) -> list[str]:
        return list(self.rig.lines)

    def work(self, name: str | None = None) -> LineWork:
        """The line's material, frame and shapes (built on first use: distances are cached on disk)."""
        name = name or self.line
        if name is None:
            raise StudioError("the rig has no Active Lines yet: add one in the line editor")
        if name not in self._work:
            line = line_from_rig(self.rig, name)
            distances = line_distances(self.mesh, line, self.distance_method)
            material = Material(self.mesh, line, distances, self.params)
            frame = LineFrame.of(self.mesh, line, self.params.samples, self.rig.symmetry)
            self._work[name] = LineWork(line, material, frame, RegionShapes(self.mesh, material.support))
        return self._work[name]

    def set_line(self, name: str) -> None:
        if name not in self.rig.lines:
            raise StudioError(f"no line named {name!r} (lines: {', '.join(self.lines) or 'none'})")
        work = self.work(name)
        self.line = name
        k = work.line.n_main
        self._qualities.setdefault(name, [DEFAULT_QUALITY] * k)
        self._locks.setdefault(name, [False] * k)
        self.selection = []
        grid = self.grid()
        self.focus = grid[0] if grid else None

    def forget_line(self, name: str) -> None:
        """Drop the cached work of a line whose anchors changed (the next use re-traces it)."""
        self._work.pop(name, None)

    @property
    def qualities(self) -> list[float]:
        return self._qualities[self.line]

    @property
    def locks(self) -> list[bool]:
        return self._locks[self.line]

    # ------------------------------------------------------------------ individuals and motions
    def individual(self, ident: int) -> Individual:
        ind = self._individuals.get(int(ident))
        if ind is None:
            ind = self._individuals[int(ident)] = self.session.individual(int(ident))
        return ind

    def line_of(self, ident: int) -> str:
        return self.individual(ident).genome.line

    def motions(self, ids) -> list[BasicMotion]:
        """Basic Motions of individuals (cached; the missing ones of a line in one material call)."""
        ids = [int(i) for i in ids]
        missing: dict[str, list[int]] = {}
        for i in ids:
            if i not in self._motions:
                missing.setdefault(self.line_of(i), []).append(i)
        if missing:
            self._compute(missing)
        out = []
        for i in ids:
            self._motions.move_to_end(i)
            out.append(self._motions[i])
        while len(self._motions) > max(_MOTION_CACHE, len(ids)):
            self._motions.popitem(last=False)
        return out

    def _compute(self, missing: dict[str, list[int]]) -> None:
        with single_threaded_blas():  # entering costs ~1 ms: only when there is work
            for line, group in missing.items():
                genomes = [self.individual(i).genome for i in group]
                made = self.work(line).material.motions(genomes, names=[f"individual_{i}" for i in group])
                for i, m in zip(group, made):
                    self._motions[i] = m

    def motion_of(self, genome: Genome) -> BasicMotion:
        """The motion of a genome that is not (yet) an individual: a drag's preview."""
        with single_threaded_blas():
            return self.work(genome.line).material.motions([genome], names=["preview"])[0]

    # ------------------------------------------------------------------ the grid
    def grid(self) -> list[int]:
        """Individuals in the cells, in order: pins of the current line, then its descendants."""
        if self.line is None:
            return []
        pins = [i for i in self.session.population if self.line_of(i) == self.line]
        desc = [i for i in self.session.descendants if self.line_of(i) == self.line and i not in pins]
        return (pins + desc)[: self.cells]

    def pins(self) -> list[int]:
        return [i for i in self.session.population if self.line is not None and self.line_of(i) == self.line]

    def free_cells(self) -> int:
        return max(1, self.cells - len(self.pins()))

    def select(self, ident: int, *, add: bool = False) -> None:
        """Click: focus `ident` and make it the selection; add=True (Ctrl+click) toggles it in the selection."""
        ident = int(ident)
        if add:
            if ident in self.selection:
                self.selection.remove(ident)
            else:
                self.selection.append(ident)
        else:
            self.selection = [ident]
        self.focus = ident

    def _after_change(self) -> None:
        """After undo, redo or unpin: keep the selection to what is still in the grid."""
        grid = self.grid()
        self.selection = [i for i in self.selection if i in grid]
        if self.focus not in grid:
            self.focus = grid[0] if grid else None

    # ------------------------------------------------------------------ operations
    def _rng(self) -> tuple[np.random.Generator, list[int]]:
        key = [self.seed, self.session.count()]
        return np.random.default_rng(key), key

    def _generation(self, made: list[NewIndividual], kind: str, params: dict) -> list[int]:
        t0 = self._clock()
        ids = self.session.add(made, kind=kind, params=params)
        t1 = self._clock()
        self.motions(ids)
        t2 = self._clock()
        self.timings.update(commit_ms=1e3 * (t1 - t0), material_ms=1e3 * (t2 - t1))
        self.selection = []
        self.focus = ids[0]
        return ids

    def random(self) -> list[int]:
        """Fill the free cells with random individuals from the enabled shape priors."""
        work = self.work()
        enabled = [n for n, on in self.priors.items() if on]
        if not enabled:
            raise StudioError("random: enable at least one shape prior")
        rng, key = self._rng()
        t0 = self._clock()
        made = []
        for _ in range(self.free_cells()):
            if len(enabled) == len(SHAPES):
                shape = None  # the operator's own draw, with its probabilities
            else:
                p = np.array([SHAPES[n] for n in enabled])
                shape = enabled[int(rng.choice(len(enabled), p=p / p.sum()))]
            genome, params = random_genome(work.frame, rng, shape)
            made.append(NewIndividual(genome, "random", params))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "random", {"seed": key, "priors": enabled, "line": self.line})

    def mutation_qualities(self) -> list[float]:
        """Per main point: 1 where locked (the point stays exactly), else its slider."""
        return [1.0 if lock else float(q) for q, lock in zip(self.qualities, self.locks)]

    def mutate(self) -> list[int]:
        """Mutants of the focused individual, one per free cell, with the per-point qualities and locks."""
        if self.focus is None:
            raise StudioError("mutate: click an individual first")
        parent = self.individual(self.focus)
        if parent.genome.line != self.line:
            raise StudioError(f"mutate: the focused individual is of line {parent.genome.line!r}, not {self.line!r}")
        work = self.work()
        q = self.mutation_qualities()
        if all(v >= 1.0 for v in q):
            raise StudioError("mutate: every main point is locked (or at quality 1): nothing would change")
        rng, key = self._rng()
        t0 = self._clock()
        made = []
        for _ in range(self.free_cells()):
            genome, params = mutate(parent.genome, q, work.frame, rng, link=self.link)
            made.append(NewIndividual(genome, "mutate", params, (parent.id,)))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "mutate", {"seed": key, "parent": parent.id, "qualities": q,
                                                  "locks": list(self.locks), "link": self.link})

    def mate(self) -> list[int]:
        """Children of the selected individuals (two or more, Ctrl+click), one per free cell."""
        parents = [self.individual(i) for i in self.selection]
        if len(parents) < 2:
            raise StudioError("mate: select two or more individuals (Ctrl+click the thumbnails)")
        lines = {p.genome.line for p in parents}
        if lines != {self.line}:
            raise StudioError(f"mate: the parents must all be of line {self.line!r}, got {sorted(lines)}")
        if self.mate_weights not in MATE_WEIGHTS:
            raise StudioError(f"mate: weights must be one of {MATE_WEIGHTS}, got {self.mate_weights!r}")
        work = self.work()
        rng, key = self._rng()
        t0 = self._clock()
        made = []
        ids = tuple(p.id for p in parents)
        for _ in range(self.free_cells()):
            genome, params = mate([p.genome for p in parents], work.frame, rng, weights=self.mate_weights)
            made.append(NewIndividual(genome, "mate", params, ids))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "mate", {"seed": key, "parents": list(ids), "weights": self.mate_weights})

    def dragged(self, ident: int, point: int, delta) -> Genome:
        """The genome of `ident` with main point `point`'s end moved by `delta` (3,) mesh units."""
        g = self.individual(ident).genome
        if not 0 <= point < len(g.paths):
            raise StudioError(f"drag: main point {point} does not exist (the line has {len(g.paths)})")
        p = g.paths[point]
        T = np.asarray(p.T) + np.asarray(delta, np.float64)
        # T shifts p(1) by exactly delta for both path types (p(1) = R(ω)(v − c) + c + T − v)
        moved = MainPath("translation", T) if p.kind == "translation" else MainPath("rigid", T, p.omega, p.pivot)
        return g.with_paths([moved if k == point else q for k, q in enumerate(g.paths)])

    def drag(self, ident: int, point: int, delta, pixels=None) -> int:
        """One action: a corrected copy of `ident` (its child) takes its place in the grid."""
        genome = self.dragged(ident, point, delta)
        params = {"point": int(point), "delta": [float(x) for x in np.asarray(delta, np.float64)]}
        if pixels is not None:
            params["pixels"] = [float(x) for x in pixels]
        new = self.session.replace(int(ident), NewIndividual(genome, "drag", params, (int(ident),)), kind="drag",
                                   params={"point": int(point)})
        self.motions([new])
        self.selection = [new]
        self.focus = new
        return new

    def pin(self, ident: int) -> None:
        ident = int(ident)
        if ident in self.session.population:
            return
        if len(self.pins()) >= self.cells - 1:
            raise StudioError(f"pin: at most {self.cells - 1} pins, so one cell is left for new individuals")
        self.session.adopt([ident])

    def unpin(self, ident: int) -> None:
        if int(ident) in self.session.population:
            self.session.drop([int(ident)])
            self._after_change()

    def toggle_pin(self, ident: int) -> bool:
        """Pin or unpin; returns whether it is pinned now."""
        if int(ident) in self.session.population:
            self.unpin(ident)
            return False
        self.pin(ident)
        return True

    def undo(self) -> bool:
        done = self.session.undo_step()
        self._after_change()
        return done

    def redo(self) -> bool:
        done = self.session.redo_step()
        self._after_change()
        return done

    def can_undo(self) -> bool:
        return self.session.live_action() is not None

    def can_redo(self) -> bool:
        return self.session.can_redo()

    def default_name(self) -> str:
        taken = set(self.session.saved())
        n = 1
        while f"{self.line}_{n}" in taken:
            n += 1
        return f"{self.line}_{n}"

    def keep(self, name: str, ident: int | None = None) -> int:
        """One action: store the focused individual (or `ident`) as the Basic Motion `name`."""
        ident = self.focus if ident is None else int(ident)
        if ident is None:
            raise StudioError("keep: click an individual first")
        return self.session.save(name.strip(), ident)

    # ------------------------------------------------------------------ lineage and export
    def lineage(self, ident: int, depth: int = 8) -> dict:
        """The family tree above `ident`: {"id", "operator", "parents": [trees]}, `depth` generations."""
        ind = self.individual(ident)
        node = {"id": ind.id, "operator": ind.operator, "parents": []}
        if depth > 0:
            node["parents"] = [self.lineage(p, depth - 1) for p in ind.parents]
        return node

    def saved_motions(self) -> list[BasicMotion]:
        """The live saved individuals as Basic Motions, each through its own line's material."""
        out = []
        with single_threaded_blas():
            for name, ident in sorted(self.session.saved().items()):
                ind = self.individual(ident)
                meta = {"individual": ind.id, "parents": list(ind.parents), "operator": ind.operator,
                        "created": ind.created}
                out.append(self.work(ind.genome.line).material.motion(ind.genome, name=name, meta=meta))
        return out

    def export(self, path: str | Path) -> Path:
        """Write the saved motions to a library .glb, atomically (what ``Session.export`` writes,
        for motions of any number of lines)."""
        from runtime.library import write_library

        motions = self.saved_motions()
        if not motions:
            raise StudioError("export: keep a motion first (nothing is saved in this session)")
        lines = sorted({m.meta["line"] for m in motions})
        library = Library(self.mesh.n_vertices, motions, meta={"session": str(self.session.directory)})
        extras = {"lines": {ln: self.work(ln).line.to_json() for ln in lines}, "material": self.params.to_json()}
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_library(path, library, self.mesh, extras=extras)
        return path
