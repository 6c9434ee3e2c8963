"""Runtime commands: ``demo``, ``render``, ``rig check`` and ``bench blend``."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from .errors import RigError

DEMO_VIDEO = "frog-demo.mp4"
DEMO_SHEET = "frog-demo-contact.png"


def register(sub) -> None:
    p = sub.add_parser("demo", help="the Frog performs its bundled timeline (window, or a video file)")
    p.add_argument("--output", action="append", metavar="URL",
                   help="output URL (default: window:// with a display, else video://frog-demo.mp4)")
    p.add_argument("--duration", type=_duration, help="seconds (default: the timeline's length)")
    _common(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("render", help="render a weight timeline or a recorded take offline, deterministically")
    p.add_argument("rig", help="rig directory or bundled rig name")
    p.add_argument("take", nargs="?", metavar="TAKE.mcap",
                   help="a take (mimesys perform --record / mimesys record): its samples re-mapped frame by frame")
    p.add_argument("--weights", metavar="TIMELINE.csv",
                   help="CSV: first column 'time' (s), the others motion names")
    p.add_argument("--mapping", metavar="MAPPING.toml",
                   help="with TAKE: re-map with this file (default: the take's own mapping, else the rig's)")
    p.add_argument("--recorded-weights", action="store_true",
                   help="with TAKE: render the weights the show recorded instead of re-mapping its samples")
    p.add_argument("--output", action="append", required=True, metavar="URL",
                   help="png://DIR/, video://OUT.mp4, keyfill://OUT.mov or null:// (repeatable)")
    p.add_argument("--positions", metavar="OUT.npz", help="write positions and normals (frames, V, 3) float32")
    p.add_argument("--duration", type=float, help="seconds (default: the timeline's length)")
    p.add_argument("--timecode", metavar="HH:MM:SS:FF",
                   help="frame 0's SMPTE timecode (default: a take's own, else 00:00:00:00)")
    _common(p)
    from .show.cli import add_lod_argument

    add_lod_argument(p)
    p.set_defaults(func=cmd_render, fps=None)  # None: 30, or a take's recorded frames

    rig = sub.add_parser("rig", help="rig directories")
    rsub = rig.add_subparsers(dest="rig_command", metavar="ACTION")
    p = rsub.add_parser("check", help="validate a rig directory")
    p.add_argument("rig")
    p.add_argument("--json", action="store_true")
    p.add_argument("--suggest", action="store_true",
                   help="print TOML: [[attach]] entries for the loose pieces (the report as comments)")
    p.set_defaults(func=cmd_rig_check)
    p = rsub.add_parser("path", help="print a rig's directory (a bundled rig's build in the cache, made if needed)")
    p.add_argument("rig")
    p.set_defaults(func=cmd_rig_path)
    from .rigsheet import register as register_sheet  # mimesys rig sheet RIG -o SHEET.png
    register_sheet(rsub)
    rig.set_defaults(func=lambda a: (rig.print_help(), 2)[1])


def register_bench(bench_sub) -> None:
    from .bench import blend, gpu, lod

    blend.register(bench_sub)
    gpu.register(bench_sub)
    lod.register(bench_sub)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fps", type=_fps, default=30.0, help=f"frames per second, {MIN_FPS:g} to {MAX_FPS:g} (default 30)")
    p.add_argument("--size", default="1280x720", type=_size, help="WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--blend", choices=["auto", "cpu", "gpu"], default=None,
                   help="blend backend (default: auto, or $MIMESYS_BLEND)")
    p.add_argument("--msaa", type=_msaa, default=None, metavar="N",
                   help="MSAA samples per pixel, 0 = off (default: 2x supersampling, with 4x MSAA on a GPU)")
    p.add_argument("--supersample", type=_supersample, default=None, metavar="F",
                   help="render F times the pixels and filter down, 1 = off (e.g. 2 or 4)")


MIN_FPS, MAX_FPS = 0.01, 1000.0  # video containers need a rate of at most 1000 and at least 1/1001


def _fps(text: str) -> float:
    try:
        fps = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--fps takes frames per second, e.g. 30 or 59.94, got {text!r}") from None
    if not (fps == fps and MIN_FPS <= fps <= MAX_FPS):  # NaN fails the first test
        raise argparse.ArgumentTypeError(f"--fps {text}: expected {MIN_FPS:g} to {MAX_FPS:g} frames per second")
    return fps


def _duration(text: str) -> float:
    try:
        d = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--duration takes seconds, got {text!r}") from None
    if not (d == d and 0.0 <= d < float("inf")):
        raise argparse.ArgumentTypeError(f"--duration {text}: expected a finite number of seconds >= 0")
    return d


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, e.g. 1280x720, got {text!r}") from None
    if not (16 <= w <= 16384 and 16 <= h <= 16384):
        raise argparse.ArgumentTypeError(f"size {w}x{h} out of range 16..16384")
    return w, h


def _msaa(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--msaa takes a sample count (0, 2, 4, 8...), got {text!r}") from None
    if not 0 <= n <= 64:
        raise argparse.ArgumentTypeError(f"--msaa {n}: expected 0 (off) to 64")
    return n


def _supersample(text: str) -> float:
    try:
        f = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--supersample takes a factor (1 = off, 2, 4), got {text!r}") from None
    if not (f == f and 1.0 <= f <= 16.0):
        raise argparse.ArgumentTypeError(f"--supersample {text}: expected a factor from 1 (off) to 16")
    return f


def _progress(i: int, n: int) -> None:
    if os.isatty(2) and (i % 15 == 0 or i == n - 1):
        print(f"\r  frame {i + 1}/{n}", end="\n" if i == n - 1 else "", flush=True, file=os.sys.stderr)


def _report(report, what: str) -> None:
    frames = [f for f in report.files if f.name.startswith("frame_") and f.suffix == ".png"]
    for f in report.files:
        if f not in frames:
            print(f"wrote {f}")
    for d in sorted({f.parent for f in frames}):
        print(f"wrote {sum(1 for f in frames if f.parent == d)} PNG frames to {d}/")
    print(f"{what}: {report.frames} frames in {report.seconds:.2f} s = {report.fps:.1f} frames/s")
    print(f"blend: {report.backend}")
    print(f"renderer: {report.renderer}" + (f", anti-aliasing: {report.aa}" if report.renderer != "none" else ""))
    if report.dropped:
        print(f"dropped frames: {report.dropped}")
    if getattr(report, "lod", 0):
        print(f"level of detail: {report.lod} ({report.lod_reason}); --positions are the full mesh's")


def cmd_render(args) -> int:
    if (args.take is None) == (args.weights is None):
        raise ValueError("render takes either TAKE.mcap or --weights TIMELINE.csv")
    if args.take is not None:
        from .show.cli import cmd_render_take

        return cmd_render_take(args)
    if args.mapping or args.recorded_weights:
        raise ValueError("--mapping and --recorded-weights go with TAKE.mcap, not --weights")
    if args.fps is None:
        args.fps = 30.0
    from .playback import render_timeline
    from .rig import load_rig
    from .timeline import read_timeline

    from .outputs import frame_rate
    from .timecode import Timecode

    rig = load_rig(args.rig)
    tl = read_timeline(args.weights)
    library = rig.library
    tl.weight_vector(0.0, library)  # unknown columns fail before any file is opened
    start = Timecode.parse(args.timecode, frame_rate(args.fps)) if args.timecode else None
    report = render_timeline(
        rig.mesh, library, lambda t: tl.weight_vector(t, library),
        duration=args.duration if args.duration is not None else tl.duration, fps=args.fps,
        outputs=args.output, size=args.size, blend=args.blend, positions_path=args.positions,
        on_frame=_progress, msaa=args.msaa, supersample=args.supersample, timecode=start, lod=args.lod,
    )
    _report(report, "render")
    return 0


def cmd_demo(args) -> int:
    from .playback import play_window, render_timeline
    from .render import display_available
    from .rig import bundled_rig, load_rig
    from .timeline import read_timeline

    rig = load_rig(bundled_rig("frog"))
    take = rig.file("take")
    if take is not None and take.exists():  # the Frog performs its weather report
        from .show.cli import demo_performance

        return demo_performance(args, rig, str(take))
    tl = read_timeline(rig.file("timeline") or rig.directory / "demo.csv")
    library = rig.library
    weights_at = lambda t: tl.weight_vector(t, library)  # noqa: E731
    outputs = args.output
    if not outputs:
        outputs = ["window://"] if display_available() else [f"video://{DEMO_VIDEO}"]
    print(f"the Frog: {rig.mesh.n_vertices} vertices, {len(library)} Basic Motions, "
          f"timeline {tl.duration:.1f} s ({tl.source})")
    if outputs == ["window://"]:
        try:
            report = play_window(rig.mesh, library, weights_at, duration=args.duration, loop_length=tl.duration,
                                 size=args.size, blend=args.blend, title="Mimesys — the Frog",
                                 msaa=args.msaa, supersample=args.supersample)
            _report(report, "window")
            return 0
        except RigError:
            raise
        except Exception as exc:  # no usable window after all: fall back to the file
            print(f"no window ({exc}); writing {DEMO_VIDEO} instead")
            outputs = [f"video://{DEMO_VIDEO}"]
    sheet = Path(DEMO_SHEET).resolve() if any(u.startswith("video://") for u in outputs) else None
    report = render_timeline(
        rig.mesh, library, weights_at, duration=args.duration if args.duration is not None else tl.duration,
        fps=args.fps, outputs=outputs, size=args.size, blend=args.blend, contact_sheet=sheet, on_frame=_progress,
        msaa=args.msaa, supersample=args.supersample, closeup=rig.closeup_points(),
    )
    _report(report, "demo")
    return 0


def cmd_rig_path(args) -> int:
    """``cp "$(mimesys rig path frog)/mapping.toml" my-frog.toml``: the bundled files, wherever they are."""
    from .rig import load_rig

    print(load_rig(args.rig).directory)
    return 0


def cmd_rig_check(args) -> int:
    from .rigcheck import check_rig

    problems, info = check_rig(args.rig)
    warnings = info.pop("warnings", [])
    pieces = info.pop("pieces", [])
    if args.suggest:  # TOML only: the report as comments, then the proposed entries
        for line in [f"{k}: {v}" for k, v in info.items()] + [f"problem: {p}" for p in problems] + \
                [f"warning: {w}" for w in warnings]:
            print("# " + line.replace("\n", " "))
        if not problems:
            from evolution.attach_report import suggest_attach
            from .rig import load_rig

            print(suggest_attach(load_rig(args.rig)), end="")
    elif args.json:
        print(json.dumps({"ok": not problems, "problems": problems, **info, "pieces": pieces,
                          "warnings": warnings}, indent=2))
    else:
        for k, v in info.items():
            print(f"{k}: {v}")
        for d in pieces:
            print(f"piece {d['parts']}: {d['mode']}, {d['vertices']} vertices, bound to {d['bound_to']}"
                  + (f", collide (sphere r {d['sphere']['radius']:g}, clearance {d['clearance']:g})"
                     if d.get("collide") else "")
                  + (f", max gap {d['max_gap']:g}" if "max_gap" in d else "")
                  + (f"; lines on it: {', '.join(d['lines_on_it'])}" if d.get("lines_on_it") else ""))
        for w in warnings:
            print(f"warning: {w}")
        for p in problems:
            print(f"problem: {p}")
        print("ok" if not problems else f"{len(problems)} problem(s)")
    return 0 if not problems else 2
