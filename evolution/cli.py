"""``mimesys evolve`` and ``mimesys bench material``.

``mimesys evolve RIG --auto --line L1[,L2,...] --target TARGET.obj --budget N [--seed K]
[--user perceptual|oracle] [--genes|--no-genes] [--goal G] [--save NAME] [--session DIR]
[--export OUT.glb] [--json]`` runs a simulated user (``evolution.search``) on one motion
over those lines (``evolution.space``) towards a target OBJ with the mesh's topology and
prints ``{"individuals": n, "error_rel": e, "best": id, "floor": f, ...}``: ``floor`` is the
least-squares floor of that space for the target (``evolution.floor``), the best any
genome of the form reaches. The default user is the perceptual one (``evolution.perceptual``:
it sees rendered views only); ``--user oracle`` is the upper bound (for one line with the
fixed material, the earlier ``evolution.user.SimulatedUser``). Every
individual is recorded in the session (``--session DIR``; with ``--save`` and no
``--session``, a session under the cache directory). Rerunning on a session that holds
the run (same seed, line and target) resumes it instead of repeating it
(``evolution.session``, Runs): the same budget reports the stored result, a larger one
continues it; ``"resumed"`` says how many stored individuals the run met again.
``--export`` without ``--save`` needs saved motions in the session, checked before the
run. A result is never worse than the rest pose: when no individual beats error_rel 1,
the result is the rest pose (``"rest": true``, ``"best": null``, nothing saved, and with
``--export`` no library unless the session holds saved motions already; the JSON prints).
Without ``--auto`` the studio opens (``evolution.studio``; ``--script EVENTS.jsonl
--screenshot-dir DIR`` plays input).

Heavy modules are imported inside the command functions so ``mimesys --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register", "register_bench", "bench_main"]


def register(subparsers) -> None:
    p = subparsers.add_parser("evolve", help="evolve Basic Motions on a rig's Active Lines (studio, or --auto batch)")
    p.add_argument("rig", help="rig directory, its rig.toml, or a bundled rig name")
    p.add_argument("--session", metavar="DIR", help="session directory (SQLite store; created if missing)")
    p.add_argument("--auto", action="store_true", help="batch mode: the simulated user evolves towards --target")
    p.add_argument("--line", metavar="L1[,L2,...]", help="the Active Line(s) to evolve (a [lines.NAME] of rig.toml); "
                   "several lines make one motion over their union")
    p.add_argument("--user", choices=("perceptual", "oracle"), default="perceptual",
                   help="--auto: the simulated user: perceptual (default) judges rendered views only; oracle reads "
                   "exact errors (an upper bound no person reaches)")
    genes = p.add_mutually_exclusive_group()
    genes.add_argument("--genes", dest="genes", action="store_true", default=None,
                       help="--auto: evolve the material too (the rig's [genes] bounds, or defaults around its material)")
    genes.add_argument("--no-genes", dest="genes", action="store_false", help="--auto: the rig's fixed material")
    p.add_argument("--no-surrogate", action="store_true", help="--auto --user perceptual: show every child made")
    p.add_argument("--no-floor", action="store_true", help="--auto: skip the least-squares floor in the result")
    p.add_argument("--target", metavar="TARGET.obj", help="target positions, an OBJ with the mesh's vertex order")
    p.add_argument("--budget", type=int, default=60, metavar="N", help="most individuals to create (default 60)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="random seed (default 0)")
    p.add_argument("--goal", type=float, default=0.1, metavar="E", help="stop at error_rel <= E (default 0.1; the oracle "
                   "stops there, the perceptual user cannot know its error and runs its budget)")
    p.add_argument("--save", metavar="NAME", help="save the best individual as Basic Motion NAME in the session")
    p.add_argument("--export", metavar="OUT.glb", help="write the session's saved motions to a library file")
    p.add_argument("--replay", metavar="SESSION", help="replay recorded sessions (all, names from the rig's log, or a "
                   "log file) into --export: the bundled Frog's library rebuilt byte for byte")
    p.add_argument("--distances", choices=("heat", "exact", "dijkstra"), help="surface distance method (default heat)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--script", metavar="EVENTS.jsonl", help="studio: play these input events, then quit")
    p.add_argument("--screenshot-dir", metavar="DIR", help="studio: where the script's screenshots go")
    p.set_defaults(func=_evolve)


def register_bench(bench_subparsers) -> None:
    p = bench_subparsers.add_parser("material", help="Basic Motions per second of the material function")
    _bench_args(p)
    p.set_defaults(func=_bench)
    from .studio.bench import register_bench as register_studio_bench

    register_studio_bench(bench_subparsers)


def _bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("rig", nargs="?", help="rig (default: a synthetic 20k-vertex head)")
    p.add_argument("--line", metavar="NAME", help="the rig's line (needed when it has several)")
    p.add_argument("--motions", type=int, default=3000, help="motions to time (default 3000)")
    p.add_argument("--rbf-motions", type=int, default=40, help="RBF interpolations to time (default 40)")
    p.add_argument("--elasticity", type=float, help="override e (synthetic default 0.3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=8, help="descendants per operation (default 8)")
    p.add_argument("--json", action="store_true", help="print JSON only")


def _bench(args) -> int:
    from .bench import bench_material, bench_rig
    from .material import MaterialParams

    if args.batch < 1 or args.motions < 1:
        raise ValueError(f"--batch and --motions must be >= 1, got {args.batch} and {args.motions}")
    kw = dict(motions=args.motions, rbf_motions=args.rbf_motions, seed=args.seed, batch=args.batch)
    if args.rig:
        if args.elasticity is not None:
            from runtime.rig import load_rig

            m = dict(load_rig(args.rig).material, elasticity=args.elasticity)
            kw["params"] = MaterialParams.of(m)
        result = bench_rig(args.rig, args.line, **kw)
    else:
        if args.line:
            raise ValueError("--line needs a RIG (the synthetic mesh has one line, 'mouth')")
        if args.elasticity is not None:
            kw["params"] = MaterialParams(elasticity=args.elasticity)
        result = bench_material(**kw)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>22}: {value}")
    return 0


def bench_main(argv: list[str] | None = None) -> int:
    """Entry of bench/material.py: the same arguments, always JSON."""
    p = argparse.ArgumentParser(prog="bench/material.py")
    _bench_args(p)
    args = p.parse_args(argv)
    args.json = True
    return _bench(args)


def _evolve(args) -> int:
    if getattr(args, "replay", None):
        from rigs.frog.replay import replay_command  # the recorded-session replayer lives with the Frog's generator

        return replay_command(args)
    if not args.auto:
        from .studio import studio_main

        return studio_main(args)
    import hashlib
    import sys
    from pathlib import Path

    import numpy as np

    from runtime.rig import cache_dir, load_rig

    from .errors import EvolutionError
    from .floor import floor
    from .lines import line_from_rig
    from .material import Material, MaterialParams, single_threaded_blas
    from .operators import LineFrame
    from .search import run_search
    from .session import RunRecorder, Session
    from .space import space_from_rig
    from .user import SimulatedUser, target_from_obj

    rig = load_rig(args.rig)
    if not args.line:
        raise EvolutionError(f"--auto needs --line NAME (lines of {rig.name}: {', '.join(sorted(rig.lines)) or 'none'})")
    if not args.target:
        raise EvolutionError("--auto needs --target TARGET.obj (the mesh's vertices in their target positions)")
    if args.budget < 1:
        raise EvolutionError(f"--budget must be >= 1, got {args.budget}")
    names = [n.strip() for n in args.line.split(",") if n.strip()]
    for n in names:
        line_from_rig(rig, n)  # a clear error naming the rig's lines
    mesh = rig.mesh
    params = MaterialParams.of(rig.material)
    target = target_from_obj(mesh, args.target)
    space = space_from_rig(rig, names, genes=args.genes, method=args.distances)
    line_name = "+".join(names)
    # the paper's case — one line, fixed material — and the oracle: the richer one-line oracle
    classic = args.user == "oracle" and len(names) == 1 and not space.bounds.evolvable
    session_dir = args.session
    if session_dir is None and (args.save or args.export):
        session_dir = str(cache_dir() / "sessions" / f"{rig.name}-{line_name}")
    session = recorder = None
    if session_dir is not None:  # the rig as its resolved directory: ./frog, /abs/frog and frog are one rig
        meta = {"rig": str(Path(rig.directory).resolve()), "line": line_name, "material": params.to_json(),
                "mesh": mesh.signature}
        if space.bounds.evolvable:
            meta["genes"] = space.bounds.to_json()
        session = Session(session_dir, meta=meta)
    try:
        if args.export and not args.save and not session.saved():  # fail now, not after the run
            raise EvolutionError(f"--export {args.export}: the session {session.path} has no saved motions; "
                                 "add --save NAME to save this run's best")
        if session is not None:
            session.bind({"distances": space.method})
            # every individual records the line and material versions it is made on (session.py, Versions)
            session.use_versions([session.line_version(ln.to_json()) for ln in space.lines], session.material_version(
                {"material": params.to_json(), "genes": space.bounds.to_json() if space.bounds.evolvable else None,
                 "distances": space.method}))
            # one run = one user, seed, line and target; budget and goal only say where it stops (session.py)
            key = {"user": args.user if not classic else "simulated", "seed": args.seed, "line": line_name,
                   "target": hashlib.sha256(np.ascontiguousarray(target, "<f8").tobytes()).hexdigest()[:16]}
            if args.user == "perceptual":
                key["surrogate"] = not args.no_surrogate
            recorder = RunRecorder(session, key, {"target_path": str(Path(args.target).resolve()),
                                                  "budget": args.budget, "goal": args.goal,
                                                  "distances": space.method})
        with single_threaded_blas():
            if classic:
                line = space.lines[0]
                material = Material(mesh, line, space._distances, params, pieces=space.pieces)
                frame = LineFrame.of(mesh, line, params.samples, rig.symmetry)
                user = SimulatedUser(material, frame, target, np.random.default_rng(args.seed), session=recorder,
                                     goal=args.goal)
                result = user.run(args.budget)
                out = result.to_json()
                best = result.best
                exporter = material
            else:
                run = run_search(space, target, args.user, args.budget, args.seed, session=recorder,
                                 surrogate=not args.no_surrogate, goal=args.goal)
                out = run.to_json()
                best = run.result.best
                exporter = space
            reached = [] if best is None else [space.check(result.genome if classic else run.result.genome)]
            floor_value = None
            if not args.no_floor:
                print(f"least-squares floor of {line_name} ({space.n_support} vertices in reach; --no-floor skips "
                      "it)…", file=sys.stderr, flush=True)
                floor_value = floor(space, target, genomes=reached).error
        out.update(line=line_name, lines=names, user=args.user, seed=args.seed, budget=args.budget, goal=args.goal,
                   support=space.n_support, distance_method=space.method, session=session_dir, saved=None,
                   export=None, resumed=recorder.replayed if recorder else 0, floor=floor_value,
                   genes=space.bounds.to_json() if space.bounds.evolvable else None)
        if recorder is not None:
            recorder.finish(out)
        if session is not None and args.save:
            if best is None:
                print(f"no individual beats the rest pose (error_rel 1): nothing saved as {args.save}", file=sys.stderr)
            else:
                if session.saved().get(args.save) != best:
                    session.save(args.save, best)
                out["saved"] = args.save
        if session is not None and args.export:
            if session.saved():
                session.export(args.export, exporter)
                out["export"] = args.export
            else:  # nothing beat the rest pose and nothing was saved before: the result still prints
                print(f"--export {args.export}: nothing saved in the session, no library written", file=sys.stderr)
    finally:
        if session is not None:
            session.close()
    if args.json:
        print(json.dumps(out))
    else:
        fl = "" if out["floor"] is None else f", floor {out['floor']:.4f}"
        print(f"{out['individuals']} individuals, error_rel {out['error_rel']:.4f} (goal {args.goal}{fl}), "
              f"best #{out['best']} ({args.user} user)")
    return 0
