"""The studio's motion spaces: each individual on the line and material versions it was made on.

A studio individual is a `MotionGenome` (``evolution.space``): one path per main-point slot of
its lines and, when the material evolves, its genes. What turns it into a motion is not the
rig as it is now but the versions the session stored with it (``Session.line_version``,
``Session.material_version``): its lines as they were traced (vertices, closure, main points)
and its material (e, µ, inner, S, the gene bounds, the distance method). So a line redefined
in rig.toml, or a changed ``[material]``, gives new individuals new versions and leaves every
old one exactly as it was: it still opens, plays and exports the same bytes.

**Bound pieces.** A rig's ``[[attach]]`` (lashes, eyeballs, teeth: ``evolution.attach``) is part
of the material version, resolved (`attach_definition`: each entry's vertices and what it binds
to), so an old individual's pieces ride on its skin as they did when it was made, even after a line
they are bound to (a jaw, a skull) was redefined. Every motion the studio makes — thumbnails,
play, drag, keep, mirror, export — carries them, exactly as ``MotionSpace.motion`` does, on the
space's fixed ``motion_support``; the scoring paths (``end_offsets``) stay skin-only.

`SpaceKey` names one space (line versions, material version); `Spaces` builds and caches the
`Work` of a key (the `MotionSpace`, the shapes of its support) and registers the rig's
current definitions as versions. The motions are computed here in one place (`Spaces.motions`):
a batch of one space shares each kernel product, exactly as one at a time would.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from runtime.errors import RigError
from runtime.motion import BasicMotion

from ..attach import pieces_from_definition
from ..distances import line_distances
from ..errors import EvolutionError
from ..genome import Genome
from ..lines import ActiveLine, line_from_rig, stored_line
from ..material import MaterialParams
from ..space import GeneBounds, MotionGenome, MotionSpace, default_genes
from .normals import RegionShapes

__all__ = ["SpaceKey", "Work", "Spaces", "material_definition"]

WORK_CACHE = 6  # spaces kept built (a Frog kernel is up to ~90 MB; old versions are rarely shown)
SHAPES_CACHE = 16  # RegionShapes kept, per support


@dataclass(frozen=True)
class SpaceKey:
    """One motion space of a session: its line versions (in the genome's order) and material version."""

    lines: tuple[int, ...]
    material: int


@dataclass(eq=False)
class Work:
    """What the operators and the views need of one space, built once per key."""

    key: SpaceKey
    space: MotionSpace
    shapes: RegionShapes

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(ln.name for ln in self.space.lines)

    @property
    def lines(self) -> tuple[ActiveLine, ...]:
        return self.space.lines

    @property
    def k(self) -> int:
        return self.space.k

    @property
    def genes(self) -> bool:
        """Whether the material evolves in this space (its individuals carry genes)."""
        return self.space.bounds.evolvable


def material_definition(rig, genes: bool, method: str | None) -> dict:
    """What a material version records: the rig's ``[material]``, the gene bounds when the material
    evolves (the rig's ``[genes]``, else bounds around its material, as ``--auto --genes``), the
    surface distance method and, for a rig with ``[[attach]]``, its bound pieces resolved."""
    from ..distances import default_method

    from ..attach import attach_definition

    params = MaterialParams.of(rig.material)
    bounds = None
    if genes:
        table = (rig.raw or {}).get("genes") or default_genes(params)
        bounds = GeneBounds.of_toml(table, params, str(rig.directory / "rig.toml")).to_json()
    out = {"material": params.to_json(), "genes": bounds, "distances": method or default_method()}
    attach = attach_definition(rig)
    if attach is not None:  # absent, not null: a rig without pieces keeps its material versions
        out["attach"] = attach
    return out


class Spaces:
    """The spaces of one session on one rig's mesh (see the module docstring)."""

    def __init__(self, session, rig):
        self.session, self.rig, self.mesh = session, rig, rig.mesh
        self._work: OrderedDict[SpaceKey, Work] = OrderedDict()
        self._shapes: OrderedDict[bytes, RegionShapes] = OrderedDict()
        self._lines: dict[int, ActiveLine] = {}

    # ------------------------------------------------------------------ versions
    def current_line(self, name: str) -> int:
        """The version id of the rig's line `name` as rig.toml defines it now (stored on first use)."""
        return self.session.line_version(line_from_rig(self.rig, name).to_json())

    def current(self, names, genes: bool, method: str | None) -> SpaceKey:
        """The key of a new motion over the rig's lines `names` as they are now."""
        names = tuple(names)
        if not names:
            raise EvolutionError("a motion needs at least one line")
        try:
            definition = material_definition(self.rig, genes, method)
        except RigError as exc:  # a broken [[attach]] (a part or line it names is gone): no new motions
            raise EvolutionError(f"new motions need the rig's bound pieces: {exc}") from None
        material = self.session.material_version(definition)
        return SpaceKey(tuple(self.current_line(n) for n in names), material)

    def line(self, version: int) -> ActiveLine:
        got = self._lines.get(version)
        if got is None:
            got = self._lines[version] = stored_line(self.mesh, self.session.line_definition(version))
        return got

    # ------------------------------------------------------------------ spaces
    def work(self, key: SpaceKey) -> Work:
        got = self._work.get(key)
        if got is not None:
            self._work.move_to_end(key)
            return got
        d = self.session.material_definition(key.material)
        params = MaterialParams(**d["material"])
        bounds = GeneBounds.of_toml(d["genes"], params) if d.get("genes") else GeneBounds.fixed(params)
        lines = [self.line(v) for v in key.lines]
        dists = [line_distances(self.mesh, ln, d.get("distances")) for ln in lines]
        pieces = pieces_from_definition(self.mesh, d["attach"]) if d.get("attach") else None
        space = MotionSpace(self.mesh, lines, dists, params, bounds, self.rig.symmetry, pieces)
        got = self._work[key] = Work(key, space, self.shapes(space.motion_support))
        while len(self._work) > WORK_CACHE:
            self._work.popitem(last=False)
        return got

    def shapes(self, support: np.ndarray) -> RegionShapes:
        """The shapes of motions on `support` (any support: a space's, a mirrored motion's)."""
        key = np.asarray(support, np.int64).tobytes()
        got = self._shapes.get(key)
        if got is None:
            got = self._shapes[key] = RegionShapes(self.mesh, support)
            while len(self._shapes) > SHAPES_CACHE:
                self._shapes.popitem(last=False)
        else:
            self._shapes.move_to_end(key)
        return got

    def key_of(self, ind) -> SpaceKey:
        """The space an individual was made in; EvolutionError for one that has no versions yet."""
        if ind.lines is None or ind.material is None:
            raise EvolutionError(f"individual #{ind.id} has no line versions (a session from before versions "
                                 "whose line no longer fits it)")
        return SpaceKey(tuple(ind.lines), int(ind.material))

    # ------------------------------------------------------------------ motions
    @staticmethod
    def genome(work: Work, genome) -> MotionGenome:
        """`genome` as a motion genome of the space (a one-line `Genome` of schema-1 sessions is one)."""
        return work.space.check(genome)

    def motions(self, work: Work, genomes, names, metas) -> list[BasicMotion]:
        """Basic Motions of genomes of one space: what ``MotionSpace.motion`` makes (bound pieces
        included, on ``motion_support``), the translation genomes of a batch in one product per
        kernel (the same bits as one at a time)."""
        space = work.space
        genomes = [self.genome(work, g) for g in genomes]
        linear = [i for i, g in enumerate(genomes) if all(p.kind == "translation" for p in g.paths)]
        offsets: list[np.ndarray | None] = [None] * len(genomes)
        if linear:
            S = space.samples
            t = (np.arange(1, S + 1, dtype=np.float32) / np.float32(S))[:, None, None]
            for i, end in zip(linear, space.end_offsets_many([genomes[i] for i in linear])):
                offsets[i] = t * end[None]
        for i, g in enumerate(genomes):
            if offsets[i] is None:
                offsets[i] = space.offsets(g)
        out = []
        for g, off, name, meta in zip(genomes, offsets, names, metas):
            info = {"genome": g.to_json(), "lines": list(work.names), "line": "+".join(work.names),
                    "material": dict(space.params.to_json(), **space.genes_of(g).to_json())}
            info.update(meta or {})
            indices = space.support
            if space.pieces is not None:  # as MotionSpace.motion: the pieces placed on every sample
                indices, off, moved = space.pieces.apply(space.support, off, space.points)
                info["pieces"] = {"moved": moved, "attach": space.pieces.key}
            out.append(BasicMotion(name=name, indices=indices, offsets=off, meta=info))
        return out


def as_motion_genome(genome) -> MotionGenome:
    """A stored genome as a motion genome (a schema-1 one-line `Genome` becomes one of one line)."""
    if isinstance(genome, Genome):
        return MotionGenome((genome.line,), genome.paths, genome.samples, None)
    return genome
