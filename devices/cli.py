"""Commands: ``mimesys devices``, ``record``, ``take info|import|export``, ``replay``, ``bench ingest``.

Each command raises the devices package's own errors (DeviceError) naming the
file or device at fault; the CLI's top-level handler (``runtime.cli.main``) makes
each one line on stderr and exit status 2. `record` also waits briefly for each
input's first connect: an input that can never open (see DeviceFailed) is that
one line and status 2, and no take is left behind.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

from .errors import DeviceError


def register(sub) -> None:
    p = sub.add_parser("devices", help="discoverable HID, serial and MIDI devices")
    p.add_argument("--channels", metavar="URL", help="list the channel names a device URL produces")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("record", help="record device inputs into an MCAP take")
    p.add_argument("--input", action="append", required=True, metavar="ALIAS=URL", help="a device (repeatable)")
    p.add_argument("-o", "--output", required=True, metavar="TAKE.mcap")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds (0: Ctrl-C)")
    p.add_argument("--flush", type=float, default=1.0, metavar="S", help="flush+fsync interval (s)")
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd")
    p.add_argument("--quiet", action="store_true", help="no live line of counts")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("take", help="inspect recorded takes")
    take_sub = p.add_subparsers(dest="take_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
    info = take_sub.add_parser("info", help="devices, channels, counts, duration, rates of a take")
    info.add_argument("take", metavar="TAKE.mcap")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=cmd_take_info)
    from .livelinkcsv import register as register_livelink_csv

    register_livelink_csv(take_sub)  # take import FILE.csv, take export --format livelink-csv

    p = sub.add_parser("replay", help="replay a take: print it, or re-send it over OSC/VMC")
    p.add_argument("take", metavar="TAKE.mcap")
    p.add_argument("--to", metavar="URL", help="osc://HOST:PORT or vmc://HOST:PORT")
    p.add_argument("--speed", type=float, default=1.0, help="time factor (0: as fast as possible)")
    p.add_argument("--loop", action="store_true")
    p.set_defaults(func=cmd_replay)


def register_bench(bench_sub) -> None:
    p = bench_sub.add_parser("ingest", help="OSC/VMC ingest rate and loss, decoder throughput")
    p.add_argument("--json", action="store_true")
    p.add_argument("--messages", type=int, default=20000, help="messages per burst")
    p.set_defaults(func=cmd_bench_ingest)

    if "soak" in bench_sub.choices:  # the show's soak (runtime.show.cli) runs these devices into a whole show
        return
    p = bench_sub.add_parser("soak", help="4 wire-level devices at 1 kHz into a store and a take, for minutes")
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=1000.0, help="frames per second of each device")
    p.add_argument("--devices", type=int, default=4, help="how many of 5dt, fastrak, vmc, osc")
    p.add_argument("--fps", type=float, default=60.0, help="the frame loop's rate")
    p.add_argument("--take", metavar="TAKE.mcap", help="keep the recorded take here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_soak)


# -- devices ------------------------------------------------------------------
def cmd_devices(args: argparse.Namespace) -> int:
    from . import registry

    if args.channels:
        names = registry.channels(args.channels)
        print(json.dumps(names) if args.json else "\n".join(names) or "(channels appear when data arrives)")
        return 0
    from .discover import discover

    found = discover()
    if args.json:
        print(json.dumps(found, indent=2))
        return 0
    titles = {"hid": "HID devices", "serial": "Serial ports", "midi": "MIDI inputs"}
    for key, title in titles.items():
        print(f"{title}:")
        section = found[key]
        if "unavailable" in section:
            print(f"  (unavailable: {section['unavailable']})")
        elif not section["devices"]:
            print("  (none found)")
        for d in section.get("devices", []):
            mark = f"  [known: {d['profile']}]" if d.get("profile") else ""
            print(f"  {d['url']}  {d.get('name', '')}{mark}")
    return 0


# -- record -------------------------------------------------------------------
def parse_inputs(items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        alias, sep, url = item.partition("=")
        if not sep or not alias or "." in alias or not url:
            raise ValueError(f"--input {item!r}: expected ALIAS=URL (alias without dots)")
        out.append((alias, url))
    if len({a for a, _ in out}) != len(out):
        raise ValueError("--input: each alias may appear once")
    return out


def _status_line(devs, rec=None) -> str:
    line = "  ".join(f"{d.alias}: {d.counters.samples} ({d.state.value})" for d in devs)
    if rec is not None and not rec.recording and rec.failures:
        line = f"NOT RECORDING ({rec.parts[-1].get('error')})  " + line
    return line


def _watch_recorder(rec, seen: tuple) -> tuple:
    """Say at once, on stderr, when the take fails or a continuation starts; returns what was seen."""
    now = (len(rec.failures), rec.recording)
    cr = "\n" if sys.stderr.isatty() else ""  # off the live line
    if now[0] > seen[0]:
        print(f"{cr}record: {rec.failures[-1]}" + ("" if now[1] else
              "; not recording (a new take file starts when the disk has room)"), file=sys.stderr, flush=True)
    if now[1] and not seen[1]:
        print(f"{cr}record: recording again, in {rec.path}", file=sys.stderr, flush=True)
    return now


CONNECT_WAIT = 3.0
"""Seconds `record` waits for every input's first connect before it calls a failed one fatal."""


def failed_inputs(devs, timeout: float = CONNECT_WAIT) -> str | None:
    """One line naming every input of `devs` that failed for good at start, or None."""
    from .base import DeviceState

    deadline = time.monotonic() + timeout
    for d in devs:
        d.wait_connected(max(0.0, deadline - time.monotonic()))
    bad = [f"{d.alias}={d.url}: {d.failure}" for d in devs if d.state is DeviceState.FAILED]
    return "; ".join(bad) or None


def cmd_record(args: argparse.Namespace) -> int:
    from . import registry
    from .base import ChannelStore, DeviceState
    from .recording import Recorder

    inputs = parse_inputs(args.input)
    store = ChannelStore()
    devs = [registry.make(url, alias=alias, store=store) for alias, url in inputs]
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    rec = Recorder(args.output, flush_interval=args.flush, compression=args.compression,
                   continue_after_failure=True)
    tty = sys.stderr.isatty()
    failure = None
    take_error = None
    seen = (0, True)
    try:
        for d in devs:
            rec.attach(d)
            d.open()
        failure = failed_inputs(devs)
        t_end = time.monotonic() + args.duration if args.duration > 0 else None
        last_line = 0.0
        try:
            while not stop.is_set() and failure is None:
                if t_end is not None and time.monotonic() >= t_end:
                    break
                if all(d.state in (DeviceState.ENDED, DeviceState.FAILED) for d in devs):
                    break
                seen = _watch_recorder(rec, seen)
                now = time.monotonic()
                if not args.quiet and now - last_line >= (0.5 if tty else 1.0):
                    last_line = now
                    print(("\r" if tty else "") + _status_line(devs, rec), end="" if tty else "\n",
                          file=sys.stderr, flush=True)
                stop.wait(0.05)
        except KeyboardInterrupt:
            pass
    finally:
        for d in devs:
            d.close()
        try:
            rec.close()
        except DeviceError as exc:  # a write error: what was kept is listed first, then this, exit 2
            take_error = exc
        signal.signal(signal.SIGTERM, old)
    if failure is not None:
        for part in rec.parts:
            try:
                os.unlink(part["path"])  # a take of an input that never opened would only mislead
            except OSError:
                pass
        raise DeviceError(f"cannot record: {failure}")
    if not args.quiet:
        print(("\r" if tty else "") + _status_line(devs, rec), file=sys.stderr)
    total = sum(rec.counts.values())
    if take_error is None:
        print(f"{args.output}: {total} samples from {len(devs)} devices")
        return 0
    for part in rec.parts:
        if part["kept"]:
            print(f"kept {part['path']}: {part['from_s']:.1f}–{part['to_s'] or part['from_s']:.1f} s"
                  + ("" if part["complete"] else ", up to a write error"))
    raise take_error


# -- take info ----------------------------------------------------------------
def cmd_take_info(args: argparse.Namespace) -> int:
    from .take import take_info

    info = take_info(args.take)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    state = "complete" if info["complete"] else f"unfinished, recovered ({info['error']})"
    started = f", started {info['started_utc']}" if info.get("started_utc") else ""
    print(f"{info['path']}: {info['duration_s']:.3f} s, {len(info['devices'])} devices, "
          f"{len(info['topics'])} topics{started}, {state}")
    for alias, d in info["devices"].items():
        print(f"  {alias}  {d['url']}  {d['samples']} samples  {d['rate_hz']:.1f} Hz  "
              f"{len(d['channels'])} channels")
        for ch, n in d["channels"].items():
            print(f"    {alias}.{ch}  {n}")
    for topic, t in info["topics"].items():
        print(f"  {topic}  ({t['schema']})  {t['messages']} messages  {t['rate_hz']:.1f} Hz")
    return 0


# -- replay -------------------------------------------------------------------
def cmd_replay(args: argparse.Namespace) -> int:
    from .base import ChannelStore
    from .outputs import open_output
    from .schemes.replay import ReplayDevice

    if args.speed < 0:
        raise ValueError(f"--speed {args.speed}: expected a factor >= 0")
    from .take import read_take

    take = read_take(args.take)  # fail here, with the file's name, rather than on the replay thread
    sender = open_output(args.to) if args.to else None
    dev = ReplayDevice(f"replay://{args.take}", args.take, args.speed, args.loop, "", store=ChannelStore())
    dev.batches = take.batches
    if sender is not None:
        dev.subscribe(sender.send)
    else:
        dev.subscribe(lambda alias, samples: print("\n".join(
            f"{s.host_ns} {alias}.{s.channel} {s.value}" for s in samples)))
    dev.retry_max = 0.0
    try:
        dev.open()
        while not dev.wait_ended(0.2):
            if dev.last_error:
                break
    except KeyboardInterrupt:
        pass
    finally:
        dev.close()
        if sender is not None:
            sender.close()
    if dev.last_error:
        raise DeviceError(f"replay of {args.take} failed: {dev.last_error}")
    if sender is not None:
        print(f"sent {sender.sent} messages to {args.to} ({sender.errors} send errors)", file=sys.stderr)
    return 0


# -- bench --------------------------------------------------------------------
def print_report(result: dict, as_json: bool) -> int:
    """A benchmark's result: JSON for scripts, or one ``key: value`` line each; returns 0."""
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


def cmd_bench_ingest(args: argparse.Namespace) -> int:
    from .bench import run

    result = run(messages=args.messages)
    return print_report(result, args.json)


def cmd_bench_soak(args: argparse.Namespace) -> int:
    from .soak import soak

    result = soak(args.minutes, rate=args.rate, devices=args.devices, fps=args.fps, take=args.take)
    return print_report(result, args.json)
