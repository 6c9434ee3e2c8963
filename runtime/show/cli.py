"""``mimesys perform`` (the live show), the take form of ``mimesys render``, and ``bench latency``."""

from __future__ import annotations

import os
import signal
import sys

from ..errors import MimesysError


def register(sub) -> None:
    from ..commands import _size

    p = sub.add_parser("perform", help="perform a character live: mapped device inputs drive its motions")
    p.add_argument("rig", help="rig directory or bundled rig name (frog)")
    p.add_argument("--input", action="append", default=[], metavar="ALIAS=URL",
                   help="a device (repeatable); replaces the mapping's device of that alias, or adds one. "
                        "With any --input the mapping's simulated (sim://) devices do not run")
    p.add_argument("--drop", action="append", default=[], metavar="ALIAS",
                   help="do not run the mapping's device ALIAS (repeatable); its motions rest")
    p.add_argument("--sim", action="store_true",
                   help="run the mapping's simulated devices even though an --input is given")
    p.add_argument("--mapping", metavar="MAPPING.toml", help="performance mapping (default: the rig's)")
    p.add_argument("--output", action="append", default=[], metavar="URL",
                   help="window://, preview://, video://OUT.mp4, keyfill://OUT.mov, png://DIR/, null://, "
                        "vmc://HOST:PORT, osc://HOST:PORT (repeatable; default window:// on a display)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (29.97 and 59.94: drop-frame timecode)")
    p.add_argument("--timecode", metavar="HH:MM:SS:FF",
                   help="the first frame's SMPTE timecode (default: the time of day as the show starts)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--record", metavar="TAKE.mcap",
                   help="record every input sample and each frame's weights, the whole show")
    p.add_argument("--take-dir", metavar="DIR",
                   help="where /mimesys/record start puts its takes, STEM-NNN.mcap (default: beside --record)")
    p.add_argument("--stats", metavar="STATS.json", help="write frame, latency and device statistics")
    p.add_argument("--size", default="1280x720", type=_size, help="WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--blend", choices=["auto", "cpu", "gpu"], default=None)
    p.add_argument("--msaa", type=int, default=None, metavar="N", help="MSAA samples (default: the renderer's)")
    p.add_argument("--supersample", type=float, default=None, metavar="F",
                   help="render F times the pixels and filter down (default: the renderer's live choice, 1 on llvmpipe)")
    p.add_argument("--control", metavar="osc://HOST:PORT",
                   help="director control over OSC (e.g. osc://127.0.0.1:9100): expressions, motion overrides, "
                        "mute, record punch in/out, mapping reload, state")
    p.add_argument("--mirror", action="store_true", help="swap left and right (a performer facing the camera)")
    p.add_argument("--profile", metavar="NAME", help="a performer's calibrated ranges ([profiles.NAME])")
    p.add_argument("--monitor", action="store_true",
                   help="devices, one device's channels as bars and the active expressions: over the window "
                        "(F1 toggles, Tab picks the device) and in the terminal")
    p.add_argument("--no-reload", action="store_true", help="do not reload the mapping file when it changes")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    add_lod_argument(p, default="auto")
    p.set_defaults(func=cmd_perform)


    p = sub.add_parser("calibrate", help="measure a performer's ranges and write them into the mapping")
    p.add_argument("rig", help="rig directory or bundled rig name")
    p.add_argument("--input", action="append", required=True, metavar="ALIAS=URL",
                   help="the device to calibrate (repeatable): the ranges of the entries that read only it, "
                        "the spans of its channels in entries that combine devices")
    p.add_argument("--mapping", metavar="MAPPING.toml", help="the mapping file to write (default: the rig's)")
    p.add_argument("--rest", type=float, default=3.0, metavar="S", help="seconds of the rest phase (default 3)")
    p.add_argument("--range", type=float, default=8.0, metavar="S", help="seconds of the range phase (default 8)")
    p.add_argument("--profile", metavar="NAME", help="write under [profiles.NAME] (perform --profile NAME)")
    p.add_argument("--visemes", action="store_true",
                   help="record the speaker's vowel templates from the audio input (say a, i, u, e, o) into "
                        "the voice profile instead of ranges")
    p.add_argument("--voice", metavar="VOICE.toml",
                   help="the voice profile --visemes writes (default: voice.toml beside the mapping)")
    p.set_defaults(func=cmd_calibrate)


def register_bench(bench_sub) -> None:
    p = bench_sub.add_parser("latency", help="input → weights → output latency of a running show on the Frog")
    p.add_argument("--json", action="store_true")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--fps", type=float, default=60.0)
    p.add_argument("--size", default="1280x720")
    p.add_argument("--blend", choices=["auto", "cpu", "gpu"], default=None)
    p.add_argument("--supersample", type=float, default=None, metavar="F")
    p.add_argument("--no-ndi", dest="ndi", action="store_false",
                   help="without the ndi:// output and its receiver (input_to_output_ms.ndi)")
    add_lod_argument(p, default="auto")  # as perform draws
    p.set_defaults(func=cmd_bench_latency)

    p = bench_sub.add_parser("soak", help="a show on the Frog fed by 4 wire-level devices at 1 kHz, for minutes")
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=1000.0, help="frames per second of each device")
    p.add_argument("--fps", type=float, default=60.0)
    p.add_argument("--size", default="640x360")
    p.add_argument("--supersample", type=float, default=None, metavar="F")
    p.add_argument("--take", metavar="TAKE.mcap", help="keep the recorded take here")
    p.add_argument("--devices-only", action="store_true",
                   help="no show: the devices into a store and a take, with a bare frame loop")
    p.add_argument("--devices", type=int, default=4, help="with --devices-only: how many of 5dt, fastrak, vmc, osc")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_soak)

    p = bench_sub.add_parser("flood", help="a show's fps and memory before, during and after a flood of "
                                           "distinct OSC and VMC channel names")
    p.add_argument("--names", type=int, default=200_000, help="distinct names sent over OSC, and again over VMC")
    p.add_argument("--fps", type=float, default=1000.0, help="the show's frame rate (1000: frames back to back)")
    p.add_argument("--seconds", type=float, default=4.0, help="each of the windows before and after the flood")
    p.add_argument("--sides", default=",".join(("store", "unbounded", "copy")),
                   help="store, unbounded (?max_channels=1000000), copy (every snapshot a copy of every channel)")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--output", default=None, metavar="URL", help="a frame output (default: none, weights only)")
    p.add_argument("--size", default="320x180")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_flood)


def add_lod_argument(p, default="0") -> None:
    """--lod: a live show's default is auto (its frames have a deadline), an offline render's 0."""
    from ..lod import parse_lod

    p.add_argument("--lod", type=parse_lod, default=parse_lod(default), metavar="auto|0|1|2",
                   help=f"level of detail drawn: 0 the full mesh, 1 and 2 a reduced mesh bound to it "
                        f"(about 1/4 and 1/16 of its triangles), auto: reduced on a software renderer only "
                        f"(default: {default}). Weights, takes and --positions are always the full mesh's")


def parse_inputs(items: list[str]) -> dict[str, str]:
    from devices.cli import parse_inputs as parse

    return dict(parse(items))


def mapping_path(rig, path: str | None) -> str:
    source = path or rig.file("mapping")
    if source is None:
        raise MimesysError(f"rig {rig.name!r} has no mapping file: pass --mapping MAPPING.toml")
    return str(source)


def load_show_mapping(rig, path: str | None, inputs: dict[str, str], profile: str | None = None):
    """The mapping for `rig` (its own, or `path`), with `inputs` overriding its [devices]."""
    from .mapping import read_mapping_text

    source = mapping_path(rig, path)
    return mapping_loader(rig, source, inputs, profile)(read_mapping_text(source))


def mapping_loader(rig, path: str, inputs: dict[str, str], profile: str | None = None):
    """(text) -> Mapping, for the start and for hot reload: the same checks both times."""
    from .calibrate import apply_profile
    from .expressions import parse_expressions
    from .mapping import parse_mapping

    library = rig.library

    def load(text: str):
        m = parse_mapping(text, library.names, source=path, aliases=inputs, clamps=[x.clamp for x in library])
        if profile:
            m = apply_profile(m, profile)
        parse_expressions(m)  # errors in [[expression]] tables stop the show before it starts
        return m

    return load


def cmd_perform(args) -> int:
    from ..render import display_available
    from ..rig import load_rig
    from .loop import Show

    from .lineup import hostport, lineup, resting_entries

    rig = load_rig(args.rig)
    inputs = parse_inputs(args.input)
    mapping = load_show_mapping(rig, args.mapping, inputs, args.profile)
    devices = lineup(mapping.devices, inputs, sim=args.sim, drop=args.drop)
    outputs = args.output or (["window://"] if display_available() else [])
    if not outputs:
        raise MimesysError("no display here: name an output, e.g. --output video://show.mp4, "
                           "--output keyfill://show.mov, --output vmc://127.0.0.1:39540 or --output null://")
    if not mapping.devices:
        print("perform: the mapping names no devices; add --input ALIAS=URL", file=sys.stderr)
    for w in mapping.warnings:
        print(f"perform: warning: {w}", file=sys.stderr)
    path = mapping_path(rig, args.mapping)
    if args.take_dir and not os.path.isdir(args.take_dir):
        raise MimesysError(f"--take-dir {args.take_dir}: no such directory")
    show = Show(rig.mesh, rig.library, mapping, inputs=with_voice(devices.devices, path, args.profile),
                absent=devices.absent,
                take_dir=args.take_dir, outputs=outputs, fps=args.fps,
                size=args.size, blend=args.blend, record=args.record, rig_name=rig.name,
                live_line=None if not args.quiet else False, msaa=args.msaa,
                title=f"Mimesys — {rig.name}", mirror=args.mirror, control=args.control,
                mapping_path=None if args.no_reload else path,
                mapping_loader=None if args.no_reload else mapping_loader(rig, path, inputs, args.profile),
                profile=args.profile, monitor=args.monitor, supersample=args.supersample, timecode=args.timecode,
                lod=args.lod)
    old = signal.signal(signal.SIGTERM, lambda *_: show.stop())
    try:
        show.start()
        # a network input's address as bound (its `address` waits for the bind, or the failure, of its
        # first connect): port 0 or 0.0.0.0 shows what the OS gave, what a sender aims at
        bound = {d.alias: where for d in show.devices if (where := getattr(d, "address", None))}
        print(f"perform: {rig.name}, {len(rig.library)} motions, {len(show.devices)} inputs "
              f"({devices.describe(bound)}) → {', '.join(outputs)}; "
              f"blend {show.blender.describe()}"
              + (f"; level of detail {show.lod_level} ({show.lod_reason})" if show.lod_level else "")
              + (f"; control osc://{hostport(show.control.address)}" if show.control else ""),
              file=sys.stderr, flush=True)
        resting = resting_entries(mapping, devices.absent)
        if resting:
            print(f"perform: {len(resting)} motions rest at 0, their devices not running "
                  f"({', '.join(devices.absent)}): {', '.join(resting)}", file=sys.stderr, flush=True)
        stats = show.run(args.duration)
    finally:
        stats = show.close()
        signal.signal(signal.SIGTERM, old)
    for name in show.state.missing_channels(show.store.channels(), skip=devices.absent):
        stats.warnings.append(name)
    for w in stats.warnings:
        print(f"perform: {w}", file=sys.stderr)
    if args.stats:
        stats.write(args.stats)
    summary = stats.to_json()
    print(f"perform: {summary['frames']} frames in {summary['seconds']:.1f} s = {summary['fps']:.1f} frames/s, "
          f"{summary['dropped']} dropped; frame {summary['frame_ms']['p50']} ms p50, "
          f"{summary['frame_ms']['p99']} ms p99")
    for alias, d in summary["devices"].items():
        print(f"  {alias}: {d['state']}, {d['samples']} samples, {d['parse_errors']} parse errors, "
              f"{d['reconnects']} reconnects")
    kept = {k["path"]: k for k in show.outputs_kept}
    for o in summary["outputs"]:
        pngs = [f for f in o.get("files", []) if f in kept and f.endswith(".png")]
        if pngs:  # a failed image sequence: its whole frames, in one line
            print(f"kept {len(pngs)} PNG frames in {os.path.dirname(pngs[0])}/, up to a write error")
        for f in o.get("files", []):
            if f in kept:
                if not f.endswith(".png"):
                    span = kept[f]["to_s"]
                    print(f"kept {f}: " + (f"0.0–{span:.1f} s" if span is not None else "what it holds") +
                          ", up to a write error")
            else:
                print(f"wrote {f}")
        if o.get("repeated"):  # the slots the show (or the encoder) could not make hold the picture before
            print(f"  {o['url']}: {o['frames'] + o['repeated']} frames, {o['repeated']} of them repeated")
    for part in show.recorded:
        if part["complete"]:
            print(f"wrote {part['path']}")
        else:
            print(f"kept {part['path']}: {part['from_s']:.1f}–{part['to_s'] or part['from_s']:.1f} s, "
                  "up to a write error")
    if args.stats:
        print(f"wrote {args.stats}")
    failures = show.record_failures + show.output_failures
    if failures:  # the show went on, but a take or a file is not whole: say so, and fail
        raise MimesysError("; ".join(failures))
    return 0


def voice_path(mapping_file: str, profile: str | None = None):
    """The voice profile that goes with a mapping file: voice.toml (voice.NAME.toml) beside it."""
    from pathlib import Path

    from devices.voice.profile import profile_path

    return profile_path(Path(mapping_file).parent, profile)


def with_voice(inputs: dict[str, str], mapping_file: str, profile: str | None = None) -> dict[str, str]:
    """Audio inputs without a ``voice=`` get the voice profile beside the mapping, where there is one."""
    path = voice_path(mapping_file, profile)
    if not path.is_file():
        return inputs
    out = {}
    for alias, url in inputs.items():
        scheme = url.split("://", 1)[0].lower()
        if scheme in ("audio", "audiofile") and "voice=" not in url:
            url += ("&" if "?" in url else "?") + f"voice={path}"
        out[alias] = url
    return out


def calibrate_voice(args, inputs: dict[str, str], mapping_file: str) -> int:
    from devices.voice.calibrate import calibrate_visemes

    if len(inputs) != 1:
        raise ValueError("--visemes: name one audio input (--input mic=audio://default)")
    (alias, url), = inputs.items()
    out = args.voice or str(voice_path(mapping_file, args.profile))
    path = calibrate_visemes(url, out, alias, seconds=max(args.range, 12.0))
    print(f"calibrate: wrote the vowel templates of {alias} into {path}")
    return 0


def cmd_calibrate(args) -> int:
    from pathlib import Path

    from ..rig import cache_dir, load_rig
    from . import calibrate

    rig = load_rig(args.rig)
    inputs = parse_inputs(args.input)
    path = mapping_path(rig, args.mapping)
    if args.visemes and args.voice:  # the voice profile is a file of its own: no mapping is written
        return calibrate_voice(args, inputs, path)
    if cache_dir().resolve() in Path(path).resolve().parents:
        raise MimesysError(f"{rig.name} is a bundled rig: its mapping is rebuilt from the package. Copy it "
                           f"(cp {path} my-mapping.toml) and calibrate that: --mapping my-mapping.toml")
    if args.rest < 0 or args.range <= 0:
        raise ValueError("--rest must be >= 0 and --range > 0 seconds")
    if args.visemes:
        return calibrate_voice(args, inputs, path)
    found = calibrate.run(rig, inputs, path, rest_s=args.rest, range_s=args.range, profile=args.profile)
    where = f"[profiles.{args.profile}] of " if args.profile else ""
    print(f"calibrate: wrote {len(found)} ranges into {where}{path} (previous file: {path}.bak)")
    for line in found.lines():
        print(f"  {line}")
    return 0


def demo_performance(args, rig, take: str) -> int:
    """``mimesys demo`` on a rig with a take: the show performs it (window), or renders it (video).

    In a window the take's devices replay live (``replay://TAKE?device=ALIAS&loop=1``) into a real
    show through the rig's mapping; without one the same take is re-mapped offline on its own clock
    (every frame, deterministic) into the demo's video and contact sheet.
    """
    from pathlib import Path

    from devices.take import shared_take

    from ..commands import DEMO_SHEET, DEMO_VIDEO, _progress, _report
    from ..playback import render_timeline
    from ..render import display_available
    from .loop import Show
    from .takes import take_timeline

    recorded = shared_take(take)  # the replay devices, or the timeline and its sound, below share this reading
    outputs = args.output or (["window://"] if display_available() else [f"video://{DEMO_VIDEO}"])
    print(f"the Frog: {rig.mesh.n_vertices} vertices, {len(rig.library)} Basic Motions, performing "
          f"{Path(take).name} ({recorded.duration_s:.0f} s: {', '.join(recorded.devices)})")
    if "window://" in outputs:
        inputs = {a: f"replay://{take}?device={a}&loop=1" for a in recorded.devices}
        mapping = load_show_mapping(rig, None, inputs)
        show = Show(rig.mesh, rig.library, mapping, inputs=inputs, outputs=outputs, fps=args.fps, size=args.size,
                    blend=args.blend, msaa=args.msaa, supersample=args.supersample, rig_name=rig.name,
                    title=f"Mimesys — {rig.name}: the weather report")
        try:
            show.start()
            stats = show.run(args.duration)
        finally:
            stats = show.close()
        js = stats.to_json()
        print(f"window: {js['frames']} frames in {js['seconds']:.1f} s = {js['fps']:.1f} frames/s, "
              f"{js['dropped']} dropped; blend {show.backend_description}")
        return 0
    timeline = take_timeline(rig, take, fps=args.fps)
    duration = min(args.duration, timeline.duration) if args.duration is not None else timeline.duration
    sheet = Path(DEMO_SHEET).resolve() if any(u.startswith("video://") for u in outputs) else None
    from .takeaudio import take_sound

    origin, chunks = take_sound(take)  # the weather report's voice (rigs/frog/voice.py), where it was built
    report = render_timeline(rig.mesh, rig.library, timeline.weights_at, duration=duration, fps=timeline.fps,
                             outputs=outputs, size=args.size, blend=args.blend, contact_sheet=sheet,
                             on_frame=_progress, msaa=args.msaa, supersample=args.supersample,
                             sound=(timeline.times_ns[0], chunks) if chunks else None,
                             closeup=rig.closeup_points())
    _report(report, "demo")
    return 0


def cmd_render_take(args) -> int:
    """``mimesys render RIG TAKE.mcap``: replay a take offline, deterministically."""
    from ..commands import _progress, _report
    from ..outputs import frame_rate
    from ..playback import render_timeline
    from ..rig import load_rig
    from .takes import take_timeline

    rig = load_rig(args.rig)
    timeline = take_timeline(rig, args.take, mapping_path=args.mapping, fps=args.fps,
                             recorded=args.recorded_weights)
    from ..timecode import Timecode

    start = Timecode.parse(args.timecode, frame_rate(timeline.fps)) if args.timecode else timeline.timecode
    from .takeaudio import take_sound

    origin, chunks = take_sound(args.take)
    report = render_timeline(rig.mesh, rig.library, timeline.weights_at, duration=timeline.duration,
                             fps=timeline.fps, outputs=args.output, size=args.size, blend=args.blend,
                             positions_path=args.positions, on_frame=_progress, timecode=start,
                             msaa=args.msaa, supersample=args.supersample,
                             sound=(origin if args.fps is None else timeline.times_ns[0], chunks) if chunks else None,
                             lod=args.lod)
    _report(report, "render")
    return 0


def cmd_bench_soak(args) -> int:
    from devices.cli import print_report

    from ..commands import _size

    if args.devices_only:
        from devices.soak import soak as devices_soak

        result = devices_soak(args.minutes, rate=args.rate, devices=args.devices, fps=args.fps, take=args.take)
    else:
        from .soak import soak

        result = soak(args.minutes, rate=args.rate, fps=args.fps, size=_size(args.size),
                      supersample=args.supersample, take=args.take)
    return print_report(result, args.json)


def cmd_bench_latency(args) -> int:
    from devices.cli import print_report

    from ..commands import _size
    from .bench import latency

    result = latency(seconds=args.seconds, fps=args.fps, size=_size(args.size), blend=args.blend,
                     supersample=args.supersample, ndi=args.ndi, lod=args.lod)
    return print_report(result, args.json)


def cmd_bench_flood(args) -> int:
    from devices.cli import print_report

    from ..commands import _size
    from .flood import flood

    sides = [s for s in args.sides.split(",") if s]
    return print_report(flood(args.names, fps=args.fps, before_s=args.seconds, after_s=args.seconds, sides=sides,
                              repeats=args.repeats, output=args.output, size=_size(args.size)), args.json)
