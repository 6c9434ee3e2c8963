"""The scripted animator: grows the Frog's Basic Motions with the evolution core and records the sessions.

    python -m rigs.frog.studio [--only NAME,...] [--log sessions.csv]

It plays the paper's animator (§4, §7) against the targets of `targets.SPECS`: asks the
random operator for a few starting motions of the kind it has in mind, keeps the best,
then mostly mutates it — setting each main point's quality from how far that part of
the line is from where it should be, varying a linked or symmetric motion in kind — and
now and then mates it with the runner-up; it adopts a child only when it is closer (over
every sample of the path, as a person sliding through time sees it) and, for lids and
lips, only when it looks right (`looks`: the lids stay outside the eyeball, the lips do
not cross). Its own choices come from a generator seeded by the motion's name; every
operator call gets a fresh recorded seed. What it did is written to the session log
(`replay` reads it); the build replays the log, it never runs this.

Run it again after changing a target, the mesh or the lines (the log is only valid for the
mesh and lines it was recorded on: `check_log` compares its header with the rig: the lines'
hash and the mesh's signature, which float rounding on another machine does not change).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .replay import Action, carrying_lines, distances_for, mirror_genome, read_log, write_log
from .targets import SPECS, Spec, target_samples

__all__ = ["record", "Animator", "check_log"]

HERE = Path(__file__).resolve().parent
LOG = HERE / "sessions.csv"
EXPLORE = 8
STEP = 0.75
MATE_EVERY = 9
LINKED_SHARE = 0.3


@dataclass
class Candidate:
    err: float
    id: int
    genome: object


class Animator:
    """Grows one motion (`spec`) on its line; `actions` is what it did."""

    def __init__(self, rig, spec: Spec, line, frame, distances, looks=None):
        from evolution.material import Material, MaterialParams

        self.rig, self.spec, self.line, self.frame = rig, spec, line, frame
        e, mu, inner = spec.material
        self.params = MaterialParams(e, mu, inner, int(rig.material["samples"]))
        self.material = Material(rig.mesh, line, distances, self.params)
        self.target = target_samples(spec, line, rig.mesh, self.params.samples)
        self.norm = float(np.linalg.norm(self.target))
        self.looks = looks
        self.rng = np.random.default_rng(int.from_bytes(hashlib.sha256(spec.name.encode()).digest()[:8], "little"))
        self.actions: list[Action] = [Action(spec.session_name, 0, "begin", (), {
            "line": line.name, "e": e, "mu": mu, "inner": inner}, None)]
        self.made: dict[int, object] = {}
        self.count = 0
        self.checks = 0
        # each line vertex belongs to the nearest main point along the line (its part of the line)
        arc, L = line.arc, line.length
        d = np.abs(arc[:, None] - arc[line.main][None, :])
        if line.closed:
            d = np.minimum(d, L - d)
        self.part = np.argmin(d, axis=1)

    # ------------------------------------------------------------------ seeing
    def samples(self, genome) -> np.ndarray:
        return self.frame.geometry.line_samples(genome)

    def error(self, genome) -> float:
        return float(np.linalg.norm(self.samples(genome) - self.target) / self.norm)

    def misses(self, genome) -> np.ndarray:
        """(k,) RMS distance (mesh units) of each part of the line from where it should be."""
        diff = np.linalg.norm(self.samples(genome) - self.target, axis=2)  # (n, S)
        return np.array([np.sqrt(np.mean(diff[self.part == k] ** 2)) for k in range(self.line.n_main)])

    def looks_right(self, genome) -> bool:
        if self.looks is None or self.spec.check is None:
            return True
        self.checks += 1
        return self.looks(self.spec.check, self.material.motion(genome, name="candidate"), self.line.name)

    # ------------------------------------------------------------------ doing
    def _act(self, op: str, parents: tuple, inputs: dict):
        from evolution.operators import mate, mutate, random_genome

        seed = int(self.rng.integers(0, 10**6))
        rng = np.random.default_rng(seed)
        if op == "random":
            g, _ = random_genome(self.frame, rng, inputs.get("shape") or None)
        elif op == "mutate":
            g, _ = mutate(self.made[parents[0]], inputs["q"], self.frame, rng, link=inputs.get("link"))
        else:
            g, _ = mate([self.made[p] for p in parents], self.frame, rng, weights=inputs["weights"])
        self.count += 1
        ident = self.count
        self.made[ident] = g
        self.actions.append(Action(self.spec.session_name, ident, op, tuple(parents), dict(inputs), seed))
        return ident, g

    def _qualities(self, genome, scale: float) -> tuple[list[float], str | None]:
        from evolution.operators import quality_for_radius

        miss = self.misses(genome)
        d_max = self.frame.d_max
        k = len(miss)
        link = self.spec.link
        if link is None and self.spec.shape == "twist" and self.count < LINKED_SHARE * self.spec.budget:
            link = "linked"  # a turn of parts: first find the turn of the whole line, then vary the parts
        if link == "linked":
            q = [quality_for_radius(STEP * scale * float(miss.mean()), d_max)] * k
        elif link == "mirrored":
            pairs = self.frame.pairs
            groups = sorted({tuple(sorted((j, int(pairs[j])))) for j in range(k)})
            w = np.array([max(miss[list(g)]) ** 2 for g in groups])
            pick = groups[int(self.rng.choice(len(groups), p=w / w.sum()))] if w.sum() > 0 else groups[0]
            q = [quality_for_radius(STEP * scale * 0.5 * (miss[j] + miss[pairs[j]]), d_max) if j in pick else 1.0
                 for j in range(k)]
        else:
            w = miss ** 2
            j = int(self.rng.choice(k, p=w / w.sum())) if w.sum() > 0 else 0
            q = [1.0] * k
            q[j] = quality_for_radius(STEP * scale * float(miss[j]), d_max)
        q = [round(float(x), 4) for x in q]
        if all(x >= 1.0 for x in q):  # nothing left to vary: ask for the subtlest step anywhere
            q = [0.999] * k
        return q, link

    def run(self) -> Candidate:
        spec = self.spec
        pop: list[Candidate] = []

        def offer(ident, g, lead: Candidate | None) -> Candidate | None:
            err = self.error(g)
            if (lead is None or err < lead.err) and not self.looks_right(g):
                return None
            c = Candidate(err, ident, g)
            pop.append(c)
            pop.sort(key=lambda x: (x.err, x.id))
            del pop[4:]
            return c

        lead = None
        for _ in range(EXPLORE):
            ident, g = self._act("random", (), {"shape": spec.shape or ""})
            c = offer(ident, g, lead)
            if c is not None and (lead is None or c.err < lead.err):
                lead = c
        while lead is None and self.count < spec.budget:  # nothing usable yet: keep exploring
            ident, g = self._act("random", (), {"shape": spec.shape or ""})
            lead = offer(ident, g, None)
        if lead is None:
            raise RuntimeError(f"{spec.name}: no individual of {self.count} looks right")
        if spec.shape == "twist" and spec.link == "linked":  # a turn of the whole line: find its angle
            lead = self._bracket(lead, offer)
        scale, fails = 1.0, 0
        while self.count < spec.budget and lead.err > spec.goal:
            others = [c for c in pop if c.id != lead.id]
            # a whole-line turn is closed in on by blending it with the runner-up (shared weights keep
            # it a turn about the same axis, by an angle between theirs)
            every = 3 if (spec.shape == "twist" and spec.link == "linked") else MATE_EVERY
            turn_parts = spec.shape == "twist" and spec.link is None
            if turn_parts and (self.count // 2) % 3 == 0:
                # a turn of parts (a lid: the upper rim rolls down, the lower up, the corners stay): blend
                # the best with a new twist, each part by its own share (parts between their turns)
                tid, tg = self._act("random", (), {"shape": "twist"})
                c = offer(tid, tg, lead)
                if c is not None and c.err < lead.err:
                    lead = c
                ident, g = self._act("mate", (lead.id, tid), {"weights": "per_point"})
            elif others and self.count % every == 0:
                weights = "shared" if spec.link else "per_point"
                ident, g = self._act("mate", (lead.id, others[0].id), {"weights": weights})
            else:
                q, link = self._qualities(lead.genome, scale)
                inputs = {"q": q}
                if link:
                    inputs["link"] = link
                ident, g = self._act("mutate", (lead.id,), inputs)
            c = offer(ident, g, lead)
            if c is not None and c.err < lead.err:
                lead, fails = c, 0
                scale = min(1.0, scale * 1.15)
            else:
                fails += 1
                if fails % 6 == 0:
                    scale *= 0.7
        self.actions.append(Action(spec.session_name, 0, "save", (lead.id,),
                                   {"name": spec.name, "clamp": [float(spec.clamp[0]), float(spec.clamp[1])]}, None))
        return lead

    def _bracket(self, lead: Candidate, offer) -> Candidate:
        """Close in on the angle of a whole-line turn: of its pure turns (the random operator's
        twists and blends of them: same axis and pivot), blend the best with its nearest neighbour
        on the wider side of the bracket round it (shared weights keep the child a pure turn, by an
        angle between theirs); ask for another twist while the best has no neighbour on one side.
        A person sees the angles of their own turns; it judges them only by how they look (error)."""
        turns: list[tuple[float, Candidate]] = []
        axis = pivot = None

        def pure(g):
            nonlocal axis, pivot
            p0 = g.paths[0]
            if p0.kind != "rigid" or any(p0.T) or any(p != p0 for p in g.paths[1:]):
                return None
            w = np.array(p0.omega)
            if axis is None:
                axis, pivot = w / np.linalg.norm(w), p0.pivot
            if p0.pivot != pivot or np.linalg.norm(w - (w @ axis) * axis) > 1e-9 * np.linalg.norm(w):
                return None
            return float(w @ axis)

        for ident in sorted(self.made):
            a = pure(self.made[ident])
            if a is not None:
                turns.append((a, Candidate(self.error(self.made[ident]), ident, self.made[ident])))
        for _ in range(self.spec.budget // 2):
            if self.count >= self.spec.budget or lead.err <= self.spec.goal or not turns:
                break
            best_a, best = min(turns, key=lambda t: (t[1].err, t[1].id))
            below = [t for t in turns if t[0] < best_a]
            above = [t for t in turns if t[0] > best_a]
            if not below or not above:
                ident, g = self._act("random", (), {"shape": "twist"})
            else:
                lo, hi = max(below, key=lambda t: t[0]), min(above, key=lambda t: t[0])
                if hi[0] - lo[0] < 0.002 * max(abs(best_a), 1e-3):
                    break
                other = lo if best_a - lo[0] > hi[0] - best_a else hi
                ident, g = self._act("mate", (best.id, other[1].id), {"weights": "shared"})
            c = offer(ident, g, lead)
            a = pure(g)
            if a is not None:
                turns.append((a, Candidate(self.error(g), ident, g)))
            if c is not None and c.err < lead.err:
                lead = c
        return lead

    def mirror(self, lead: Candidate, mirror_line) -> None:
        """Record the mirror image of the saved motion on `mirror_line`, saved as spec.mirror."""
        self.count += 1
        self.actions.append(Action(self.spec.session_name, self.count, "mirror", (lead.id,),
                                   {"line": mirror_line.name}, None))
        self.actions.append(Action(self.spec.session_name, 0, "save", (self.count,),
                                   {"name": self.spec.mirror, "clamp": [float(self.spec.clamp[0]),
                                                                        float(self.spec.clamp[1])]}, None))


def mirror_line_name(name: str) -> str:
    if name.endswith("_l"):
        return name[:-2] + "_r"
    return name  # a line across the middle is its own mirror image


def record(rig, specs: list[Spec], looks=None, verbose: bool = True) -> tuple[list[Action], list[dict]]:
    """Grow every spec on `rig`; the actions of all sessions and a summary per motion."""
    from evolution.lines import line_from_rig
    from evolution.material import single_threaded_blas
    from evolution.operators import LineFrame

    names = sorted({s.line for s in specs} | {mirror_line_name(s.line) for s in specs if s.mirror})
    lines = {n: line_from_rig(rig, n) for n in names}
    S = int(rig.material["samples"])
    frames = {n: LineFrame.of(rig.mesh, L, S, rig.symmetry) for n, L in lines.items()}
    dists = distances_for(rig.mesh, lines, rig.symmetry, carry=carrying_lines(rig))
    actions: list[Action] = []
    summary = []
    with single_threaded_blas():
        for spec in specs:
            t0 = time.perf_counter()
            a = Animator(rig, spec, lines[spec.line], frames[spec.line], dists[spec.line], looks)
            lead = a.run()
            if spec.mirror:
                # check the mirror image replays onto its line (it must be a genome of that line)
                mirror_genome(lead.genome, frames[spec.line], lines[mirror_line_name(spec.line)], rig.symmetry)
                a.mirror(lead, lines[mirror_line_name(spec.line)])
            actions.extend(a.actions)
            info = {"name": spec.name, "line": spec.line, "individuals": a.count, "error": round(lead.err, 4),
                    "checks": a.checks, "seconds": round(time.perf_counter() - t0, 2)}
            summary.append(info)
            if verbose:
                print(f"{spec.name:>22}: {a.count:4d} individuals, error {lead.err:.4f}, {a.checks} looks checks, "
                      f"{info['seconds']:.1f} s", flush=True)
    return actions, summary


def _lines_hash(rig) -> str:
    from evolution.lines import line_from_rig

    h = hashlib.sha256()
    for name in sorted(rig.lines):
        h.update(line_from_rig(rig, name).key.encode())
    return h.hexdigest()[:16]


def _old_mesh_lines(rig) -> str:
    """The header hash of logs before the mesh signature (exact float32 positions and the lines)."""
    from evolution.lines import line_from_rig

    h = hashlib.sha256(rig.mesh.content_hash.encode())
    for name in sorted(rig.lines):
        h.update(line_from_rig(rig, name).key.encode())
    return h.hexdigest()[:16]


def _header(rig) -> str:
    return ("The Frog's evolution sessions: written by rigs/frog/studio.py (the scripted animator),\n"
            "replayed by rigs/frog/replay.py into motions.glb. Do not edit: run the studio again.\n"
            f"lines {_lines_hash(rig)}\n"
            f"{rig.mesh.signature}")


def check_log(rig, log: Path) -> str | None:
    """Why the session log `log` was not recorded on this rig's mesh and lines (None when it was):
    its header holds the lines' hash and the mesh's signature, which tolerates float rounding
    (`runtime.mesh.signature_mismatch`: a Frog built on another CPU still matches, another body
    does not). An older log's ``mesh+lines`` hash of the exact positions is accepted where it matches."""
    from runtime.mesh import signature_mismatch

    header = [ln[2:].strip() for ln in Path(log).read_text(encoding="utf-8").splitlines() if ln.startswith("# ")]
    lines = [h.split()[1] for h in header if h.startswith("lines ") and len(h.split()) == 2]
    mesh = [h for h in header if h.startswith("mesh-v1 ")]
    old = [h.split()[1] for h in header if h.startswith("mesh+lines ") and len(h.split()) == 2]
    if not lines or not mesh:
        if old and old[0] == _old_mesh_lines(rig):
            return None
        if old:
            return (f"{log}: recorded on another mesh or other lines (mesh+lines {old[0]}, "
                    f"this rig's {_old_mesh_lines(rig)})")
        return f"{log}: no 'lines' and 'mesh-v1' header (python -m rigs.frog.studio writes them)"
    if lines[0] != _lines_hash(rig):
        return f"{log}: recorded on other Active Lines (hash {lines[0]}, the rig's {_lines_hash(rig)})"
    return signature_mismatch(mesh[0], rig.mesh, f"{log}")


def main(argv: list[str] | None = None) -> int:
    from runtime.rig import load_rig

    from . import build
    from .looks import looks_check

    p = argparse.ArgumentParser(prog="python -m rigs.frog.studio", description=__doc__.split("\n\n")[0])
    p.add_argument("--only", help="comma-separated motion names (the others are kept from the log)")
    p.add_argument("--log", type=Path, default=LOG)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        build.build(Path(tmp), library=False)
        rig = load_rig(tmp)
        specs = SPECS
        if args.only:
            wanted = set(args.only.split(","))
            unknown = wanted - {s.name for s in SPECS}
            if unknown:
                print(f"unknown motions: {', '.join(sorted(unknown))}", file=sys.stderr)
                return 2
            specs = [s for s in SPECS if s.name in wanted]
        looks = looks_check(rig)
        actions, _ = record(rig, specs, looks)
        if args.only and args.log.is_file():
            old = read_log(args.log)
            keep: list[Action] = []
            fresh = {s.session_name for s in specs}
            by_session: dict[str, list[Action]] = {}
            for a in actions:
                by_session.setdefault(a.session, []).append(a)
            for spec in SPECS:
                name = spec.session_name
                if name in fresh:
                    keep.extend(by_session[name])
                elif name in old:
                    s = old[name]
                    keep.append(Action(name, 0, "begin", (), {"line": s.line, **s.material}, None))
                    keep.extend(s.actions)
            actions = keep
        write_log(args.log, actions, _header(rig))
    print(f"wrote {args.log}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
