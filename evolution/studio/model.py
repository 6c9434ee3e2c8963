"""The studio's state and operations, without a window.

Everything a click does goes through here, and everything that must survive goes
into the session (``evolution.session``, one committed SQLite transaction per action):
random / mutate / mate / drag / genes / mirror create individuals, pin and unpin change the
population, keep, rename and delete name Basic Motions, undo and redo move through the
actions. What is not in the session is view state: the current lines, the selection, the
qualities and locks, the shape priors, the camera.

**The whole genome.** A motion is one `MotionGenome` over one or more lines (``lines``; a
vertex shared by two lines is one main point, a "slot") and, when ``genes`` is on, its
material genes (e above and below the lines, µ, inner: ``evolution.space``), which the
operators vary and the sliders set — what ``mimesys evolve --auto`` searches, in the studio.

**Versions.** Every individual is stored with the line and material versions it was made on
(``spaces``); an operation on an individual works in its space, so an old individual is
mutated, mated (with parents of its own space), dragged and exported exactly as it was made,
whatever rig.toml says now. New motions (random) are made on the rig's lines and material as
they are now. A session recorded before versions is given them when it opens (`_migrate`).

The grid holds ``cells`` individuals of the current lines: the pinned ones (the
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
from pathlib import Path

import numpy as np

from runtime.motion import BasicMotion

from ..errors import EvolutionError
from ..genome import MainPath
from ..material import MaterialParams, single_threaded_blas
from ..operators import MATE_WEIGHTS, SHAPES
from ..session import Individual, NewIndividual, Session
from ..space import Genes, MotionGenome
from .spaces import SpaceKey, Spaces, Work, as_motion_genome, material_definition

__all__ = ["Studio", "StudioError", "session_meta", "DEFAULT_QUALITY"]

DEFAULT_QUALITY = 0.5
LINKS = (None, "linked", "mirrored")
_MOTION_CACHE = 256  # Basic Motions kept in memory (a Frog motion is ≈1 MB)


class StudioError(EvolutionError):
    """An operation that cannot be done now (nothing selected, too few parents, …)."""


def session_meta(rig, params: MaterialParams | None = None) -> dict:
    """What a studio session is bound to: the mesh (vertex positions, faces). The lines and the
    material are versions stored with each individual, so a changed rig.toml never refuses a session."""
    return {"mesh": rig.mesh.signature}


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
        self.session = session
        self.seed = int(seed)
        self.cells = int(cells)
        self.distance_method = distance_method
        self._clock = clock
        self.spaces = Spaces(session, rig)
        self._individuals: dict[int, Individual] = {}
        self._grid_seen = None  # (what the grid was made of, the grid): `grid` is asked several times a frame
        self._motions: OrderedDict[int, BasicMotion] = OrderedDict()
        self.priors = {name: True for name in SHAPES}
        self.link: str | None = None
        self.mate_weights = "per_point"
        self._qualities: dict[SpaceKey, list[float]] = {}
        self._locks: dict[SpaceKey, list[bool]] = {}
        self.selection: list[int] = []
        self.focus: int | None = None
        self.timings: dict[str, float] = {}
        self.lines: tuple[str, ...] = ()  # the lines of the motion being evolved
        self.genes = False  # whether new motions carry material genes (the operators vary them)
        self._current: SpaceKey | None = None
        self.problems: list[str] = []  # lines that did not trace, individuals that cannot be shown
        self._migrate()
        last = [i for i in session.descendants + session.population if self.usable(i)]
        start = [self.names_of(last[0])] if last else []
        for names in start + [(n,) for n in rig.lines]:
            try:
                self.set_lines(names)
                break
            except EvolutionError as exc:
                self.problems.append(str(exc))

    # ------------------------------------------------------------------ migration (schema 1 sessions)
    def _migrate(self) -> None:
        """Give the individuals of a session recorded before versions the rig's line definitions and
        the material the session was bound to (schema 1 bound every studio session to one material)."""
        ids = self.session.unversioned()
        if not ids:
            return
        meta = self.session.meta()
        d = material_definition(self.rig, False, meta.get("distances") or self.distance_method)
        if isinstance(meta.get("material"), dict):
            d["material"] = MaterialParams.of(meta["material"]).to_json()
        if isinstance(meta.get("genes"), dict):
            d["genes"] = meta["genes"]
        material = self.session.material_version(d)
        groups: dict[tuple[str, ...], list[int]] = {}
        for i in ids:
            groups.setdefault(tuple(as_motion_genome(self.session.individual(i).genome).lines), []).append(i)
        for names, group in groups.items():
            try:
                versions = tuple(self.spaces.current_line(n) for n in names)
                work = self.spaces.work(SpaceKey(versions, material))
                for i in group:
                    g = as_motion_genome(self.session.individual(i).genome)
                    if len(g.paths) != work.k:
                        raise EvolutionError(f"{len(g.paths)} main points, the line has {work.k} now")
            except EvolutionError as exc:
                self.problems.append(f"{len(group)} individual(s) of {'+'.join(names)} recorded before line versions "
                                     f"do not fit the rig's line now and cannot be shown ({exc})")
                continue
            self.session.set_versions(group, versions, material)

    # ------------------------------------------------------------------ lines
    @property
    def line(self) -> str | None:
        """The current lines as one name (``a+b``), None before any."""
        return "+".join(self.lines) if self.lines else None

    @property
    def rig_lines(self) -> list[str]:
        return list(self.rig.lines)

    def current_key(self) -> SpaceKey:
        """The space new motions are made in: the current lines as rig.toml defines them now."""
        if not self.lines:
            raise StudioError("the rig has no Active Lines yet: add one in the line editor")
        if self._current is None:
            missing = [n for n in self.lines if n not in self.rig.lines]
            if missing:
                raise StudioError(f"line {missing[0]!r} is no longer in rig.toml: new motions need its lines "
                                  "(the individuals made on it still show)")
            self._current = self.spaces.current(self.lines, self.genes, self.distance_method)
        return self._current

    def set_lines(self, names) -> None:
        """Evolve a motion over the lines `names` (one or several, in this order)."""
        names = tuple(dict.fromkeys(str(n) for n in names))
        if not names:
            raise StudioError("choose at least one line")
        shown = {self.names_of(i) for i in self.session.population + self.session.descendants if self.usable(i)}
        for n in names:
            if n not in self.rig.lines and names not in shown:
                raise StudioError(f"no line named {n!r} (lines: {', '.join(self.rig_lines) or 'none'})")
        old = (self.lines, self._current)
        self.lines, self._current = names, None
        try:
            if all(n in self.rig.lines for n in names):
                self.work(key=self.current_key())  # traces now: a line that does not trace says so here
        except EvolutionError:
            self.lines, self._current = old
            raise
        self.selection = []
        grid = self.grid()
        self.focus = grid[0] if grid else None

    def set_line(self, name: str) -> None:
        self.set_lines((name,))

    def toggle_line(self, name: str) -> None:
        """Add `name` to the motion's lines, or take it out (Ctrl+click in the line list)."""
        names = [n for n in self.lines if n != name] if name in self.lines else [*self.lines, name]
        self.set_lines(names or (name,))

    def set_genes(self, on: bool) -> None:
        """Whether new motions carry material genes (random starts from the rig's material on the grid)."""
        self.genes, self._current = bool(on), None

    def refresh(self) -> None:
        """After rig.toml changed (a line saved or deleted): new motions use the new definitions."""
        self._current = None

    def work(self, ident: int | None = None, *, key: SpaceKey | None = None) -> Work:
        """The space of an individual (or of `key`; default: the current one)."""
        if key is None:
            key = self.current_key() if ident is None else self.spaces.key_of(self.individual(ident))
        return self.spaces.work(key)

    def active_key(self) -> SpaceKey | None:
        """The space the controls act in: the focused individual's, else the current one."""
        if self.focus is not None:
            return self.spaces.key_of(self.individual(self.focus))
        try:
            return self.current_key()
        except EvolutionError:
            return None

    def qualities_of(self, key: SpaceKey) -> list[float]:
        return self._qualities.setdefault(key, [DEFAULT_QUALITY] * self.spaces.work(key).k)

    def locks_of(self, key: SpaceKey) -> list[bool]:
        return self._locks.setdefault(key, [False] * self.spaces.work(key).k)

    @property
    def qualities(self) -> list[float]:
        key = self.active_key()
        return [] if key is None else self.qualities_of(key)

    @property
    def locks(self) -> list[bool]:
        key = self.active_key()
        return [] if key is None else self.locks_of(key)

    # ------------------------------------------------------------------ individuals and motions
    def individual(self, ident: int) -> Individual:
        ind = self._individuals.get(int(ident))
        if ind is None:
            ind = self._individuals[int(ident)] = self.session.individual(int(ident))
        return ind

    def names_of(self, ident: int) -> tuple[str, ...]:
        return tuple(as_motion_genome(self.individual(ident).genome).lines)

    def line_of(self, ident: int) -> str:
        return "+".join(self.names_of(ident))

    def usable(self, ident: int) -> bool:
        """Whether an individual has its versions (a schema-1 one whose line no longer fits has none)."""
        ind = self.individual(ident)
        return ind.lines is not None and ind.material is not None

    def motions(self, ids) -> list[BasicMotion]:
        """Basic Motions of individuals (cached; the missing ones of a space in one batch)."""
        ids = [int(i) for i in ids]
        missing: dict[SpaceKey, list[int]] = {}
        for i in ids:
            if i not in self._motions:
                missing.setdefault(self.spaces.key_of(self.individual(i)), []).append(i)
        if missing:
            with single_threaded_blas():  # entering costs ~1 ms: only when there is work
                for key, group in missing.items():
                    made = self.spaces.motions(self.spaces.work(key), [self.individual(i).genome for i in group],
                                               [f"individual_{i}" for i in group], [None] * len(group))
                    self._motions.update(zip(group, made))
        out = []
        for i in ids:
            self._motions.move_to_end(i)
            out.append(self._motions[i])
        while len(self._motions) > max(_MOTION_CACHE, len(ids)):
            self._motions.popitem(last=False)
        return out

    def motion_of(self, genome, work: Work) -> BasicMotion:
        """The motion of a genome that is not (yet) an individual: a drag's preview."""
        with single_threaded_blas():
            return self.spaces.motions(work, [genome], ["preview"], [None])[0]

    def shapes_of(self, motion: BasicMotion):
        """The RegionShapes that draw `motion` (by its support)."""
        return self.spaces.shapes(motion.indices)

    # ------------------------------------------------------------------ the grid
    def grid(self) -> list[int]:
        """Individuals in the cells, in order: pins of the current lines, then their descendants."""
        if not self.lines:
            return []
        population, descendants = self.session.population, self.session.descendants
        key = (tuple(population), tuple(descendants), tuple(self.lines), self.cells)  # individuals never change
        if self._grid_seen is None or self._grid_seen[0] != key:
            mine = [i for i in dict.fromkeys(population + descendants)
                    if self.names_of(i) == self.lines and self.usable(i)]
            pins = [i for i in population if i in mine]
            desc = [i for i in descendants if i in mine and i not in pins]
            self._grid_seen = (key, (pins + desc)[: self.cells])
        return list(self._grid_seen[1])

    def pins(self) -> list[int]:
        return [i for i in self.session.population if self.lines and self.names_of(i) == self.lines]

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

    def _new(self, genome, operator: str, params: dict, parents=(), key: SpaceKey | None = None) -> NewIndividual:
        key = key or self.current_key()
        return NewIndividual(genome, operator, params, tuple(int(p) for p in parents), key.lines, key.material)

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
        key = self.current_key()
        space = self.work(key=key).space
        enabled = [n for n, on in self.priors.items() if on]
        if not enabled:
            raise StudioError("random: enable at least one shape prior")
        rng, seed = self._rng()
        t0 = self._clock()
        made = []
        for _ in range(self.free_cells()):
            if len(enabled) == len(SHAPES):
                shape = None  # the operator's own draw, with its probabilities
            else:
                p = np.array([SHAPES[n] for n in enabled])
                shape = enabled[int(rng.choice(len(enabled), p=p / p.sum()))]
            genome, params = space.random(rng, shape)
            made.append(self._new(genome, "random", params, key=key))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "random", {"seed": seed, "priors": enabled, "line": self.line})

    def mutation_qualities(self, key: SpaceKey | None = None) -> list[float]:
        """Per main point: 1 where locked (the point stays exactly), else its slider."""
        key = key or self.active_key()
        return [1.0 if lock else float(q) for q, lock in zip(self.qualities_of(key), self.locks_of(key))]

    def mutate(self) -> list[int]:
        """Mutants of the focused individual, one per free cell, with the per-point qualities and locks
        (and, in a space with genes, its material genes stepped now and then: `MotionSpace.mutate`)."""
        if self.focus is None:
            raise StudioError("mutate: click an individual first")
        parent = self.individual(self.focus)
        key = self.spaces.key_of(parent)
        work = self.work(key=key)
        q = self.mutation_qualities(key)
        if all(v >= 1.0 for v in q):
            raise StudioError("mutate: every main point is locked (or at quality 1): nothing would change")
        rng, seed = self._rng()
        t0 = self._clock()
        made = []
        for _ in range(self.free_cells()):
            genome, params = work.space.mutate(parent.genome, q, rng, link=self.link)
            made.append(self._new(genome, "mutate", params, (parent.id,), key))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "mutate", {"seed": seed, "parent": parent.id, "qualities": q,
                                                  "locks": list(self.locks_of(key)), "link": self.link})

    def mate(self) -> list[int]:
        """Children of the selected individuals (two or more, Ctrl+click), one per free cell."""
        parents = [self.individual(i) for i in self.selection]
        if len(parents) < 2:
            raise StudioError("mate: select two or more individuals (Ctrl+click the thumbnails)")
        keys = {self.spaces.key_of(p) for p in parents}
        if len(keys) != 1:
            raise StudioError("mate: the parents were made on different versions of the lines or the material "
                              "(a line redefined since): mate individuals of one version")
        if self.mate_weights not in MATE_WEIGHTS:
            raise StudioError(f"mate: weights must be one of {MATE_WEIGHTS}, got {self.mate_weights!r}")
        key = keys.pop()
        space = self.work(key=key).space
        rng, seed = self._rng()
        t0 = self._clock()
        made = []
        ids = tuple(p.id for p in parents)
        for _ in range(self.free_cells()):
            genome, params = space.mate([p.genome for p in parents], rng, weights=self.mate_weights)
            made.append(self._new(genome, "mate", params, ids, key))
        self.timings["operator_ms"] = 1e3 * (self._clock() - t0)
        return self._generation(made, "mate", {"seed": seed, "parents": list(ids), "weights": self.mate_weights})

    def dragged(self, ident: int, point: int, delta) -> MotionGenome:
        """The genome of `ident` with main point (slot) `point`'s end moved by `delta` (3,) mesh units."""
        ind = self.individual(ident)
        g = self.work(ident).space.check(ind.genome)
        if not 0 <= point < len(g.paths):
            raise StudioError(f"drag: main point {point} does not exist (the motion has {len(g.paths)})")
        p = g.paths[point]
        T = np.asarray(p.T) + np.asarray(delta, np.float64)
        # T shifts p(1) by exactly delta for both path types (p(1) = R(ω)(v − c) + c + T − v), and p(t)
        # by t·delta: a drag at weight t moves the end by the pointer's move / t
        moved = MainPath("translation", T) if p.kind == "translation" else MainPath("rigid", T, p.omega, p.pivot)
        return g.with_paths([moved if k == point else q for k, q in enumerate(g.paths)])

    def _replace(self, ident: int, genome, operator: str, params: dict, kind_params: dict) -> int:
        key = self.spaces.key_of(self.individual(ident))
        new = self.session.replace(int(ident), self._new(genome, operator, params, (int(ident),), key), kind=operator,
                                   params=kind_params)
        self.motions([new])
        self.selection = [new]
        self.focus = new
        return new

    def drag(self, ident: int, point: int, delta, pixels=None, weight: float = 1.0) -> int:
        """One action: a corrected copy of `ident` (its child) takes its place in the grid. `delta` is the
        move of the main point's end (p(1)); `weight` the time it was dragged at (recorded)."""
        genome = self.dragged(ident, point, delta)
        params = {"point": int(point), "delta": [float(x) for x in np.asarray(delta, np.float64)],
                  "weight": float(weight)}
        if pixels is not None:
            params["pixels"] = [float(x) for x in pixels]
        return self._replace(ident, genome, "drag", params, {"point": int(point)})

    def genes_of(self, ident: int) -> Genes:
        """The material genes of an individual (its space's material when it has none)."""
        return self.work(ident).space.genes_of(self.work(ident).space.check(self.individual(ident).genome))

    def set_material(self, ident: int, **values) -> int:
        """One action: a copy of `ident` with material genes changed (elasticity, elasticity_below, mu,
        inner; snapped to the space's grid) takes its place in the grid — the sliders' "wider", "softer"."""
        work = self.work(ident)
        if not work.genes:
            raise StudioError("material: this motion has no material genes (tick 'material genes' and make new "
                              "motions, or mutate one that has them)")
        unknown = set(values) - set(Genes.__dataclass_fields__)
        if unknown:
            raise StudioError(f"material: unknown gene(s) {sorted(unknown)}")
        old = self.genes_of(ident)
        genes = work.space.bounds.snap(Genes.from_json({**old.to_json(), **values}))
        if not work.space.bounds.sides:
            genes = Genes(genes.elasticity, genes.elasticity, genes.mu, genes.inner)
        if genes == old:
            raise StudioError("material: the genes are already there (a slider moves by whole grid cells)")
        g = work.space.check(self.individual(ident).genome).with_genes(genes)
        return self._replace(ident, g, "genes", {"genes": genes.to_json()}, {"genes": genes.to_json()})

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

    # ------------------------------------------------------------------ kept motions
    def default_name(self) -> str:
        taken = set(self.session.saved())
        base = (self.line or "motion").replace("+", "_")
        n = 1
        while f"{base}_{n}" in taken:
            n += 1
        return f"{base}_{n}"

    def keep(self, name: str, ident: int | None = None) -> int:
        """One action: store the focused individual (or `ident`) as the Basic Motion `name`."""
        ident = self.focus if ident is None else int(ident)
        if ident is None:
            raise StudioError("keep: click an individual first")
        return self.session.save(name.strip(), ident)

    def rename(self, old: str, new: str) -> int:
        """One action: the kept motion `old` is kept as `new`."""
        return self.session.rename(old, new.strip())

    def delete(self, name: str) -> int:
        """One action: `name` is no longer kept (undo brings it back)."""
        return self.session.unsave(name)

    def lineage(self, ident: int, depth: int = 8) -> dict:
        """The family tree above `ident`: {"id", "operator", "parents": [trees]}, `depth` generations."""
        ind = self.individual(ident)
        node = {"id": ind.id, "operator": ind.operator, "parents": []}
        if depth > 0:
            node["parents"] = [self.lineage(p, depth - 1) for p in ind.parents]
        return node

    def mirror(self, ident: int | None = None, *, add_lines: bool = True) -> int:
        """One action: the twin of `ident` (default: the focused one) through the rig's symmetry, on the
        twin lines (added to rig.toml when the rig lacks them and `add_lines`); the grid shows it."""
        from .mirror import mirror_genome, plane, residual, twin_lines
        from .rigedit import save_line

        ident = self.focus if ident is None else int(ident)
        if ident is None:
            raise StudioError("mirror: click an individual (or a kept motion's mirror button) first")
        work = self.work(ident)
        symmetry = self.rig.symmetry
        plane(symmetry)  # a clear error without a symmetry plane
        twins = twin_lines(self.rig, work.lines, symmetry)
        created = []
        for t in twins:
            if t.new:
                if not add_lines:
                    raise StudioError(f"mirror: the rig has no twin of line {t.line.name!r}")
                save_line(self.rig, t.name, list(t.line.anchors), t.line.closed)
                created.append(t.name)
        names = tuple(t.name for t in twins)
        versions = tuple(work.key.lines[j] if t.same else self.spaces.current_line(t.name) for j, t in enumerate(twins))
        key = SpaceKey(versions, work.key.material)
        target = self.spaces.work(key)
        genome, slot_gap = mirror_genome(work.space.check(self.individual(ident).genome), work.space.slots,
                                         target.space.slots, self.mesh, symmetry, names, work.space.bounds.up)
        res = residual(self.mesh, symmetry, self.motions([ident])[0])
        params = {"lines": list(names), "created_lines": created, "slot_gap": slot_gap / self.mesh.d_max,
                  "residual": res}
        new = self.session.add([self._new(genome, "mirror", params, (ident,), key)], kind="mirror",
                               params={"individual": ident, "lines": list(names)})
        self.refresh()
        self.lines = names
        self.motions(new)
        self.selection, self.focus = [new[0]], new[0]
        self.last_mirror = params
        return new[0]

    def mirror_kept(self, name: str) -> tuple[str, int]:
        """Mirror the kept motion `name` and keep its twin as the twin name (``blink_l`` → ``blink_r``)."""
        from .mirror import twin_name

        saved = self.session.saved()
        if name not in saved:
            raise StudioError(f"mirror: no kept motion named {name!r}")
        new = self.mirror(saved[name])
        twin = twin_name(name, taken=set(saved))
        if twin in saved:
            raise StudioError(f"mirror: the twin is #{new}; {twin!r} is kept already: rename or delete it, then keep")
        self.keep(twin, new)
        return twin, new

    # ------------------------------------------------------------------ export
    def saved_motions(self) -> list[BasicMotion]:
        from .export import kept_motions

        return kept_motions(self)

    def export(self, path: str | Path) -> Path:
        """Write the kept motions to a library .glb, atomically (`export.write`)."""
        from .export import write

        return write(self, Path(path))
