"""The ``mimesys`` command line.

Each package contributes its own commands: a module in ``COMMAND_MODULES`` has
``register(subparsers)`` adding top-level commands, and may have
``register_bench(bench_subparsers)`` adding ``mimesys bench KIND``. A command's
parser sets ``func(args) -> int``.

`main` is the one place where errors meet the user. Each known family becomes one
line, ``mimesys SUBCOMMAND: error: MESSAGE``, and exit status 2 (`KNOWN_ERRORS`):
the packages' own errors (MimesysError, with RigError, LibraryError, MappingError,
EvolutionError...; the devices' DeviceError), ValueError (bad URLs and options, by
the design's contract), OSError with its file name (a missing file, a full disk) and
MemoryError. Readers raise their package's error naming the file themselves; this is
not a catch-all: any other exception (KeyError, TypeError, RecursionError — every
parser bounds its own depth, so one that escapes is a missing check) is a bug and
keeps its traceback. ``MIMESYS_TRACEBACK=1`` shows the traceback of a known one too.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from devices.errors import DeviceError

from .errors import MimesysError

# Modules are imported when the parser is built; each imports its heavy
# dependencies inside its command functions so `mimesys --help` stays fast.
COMMAND_MODULES = [
    "runtime.commands",
    "runtime.library_cli",
    "runtime.show.cli",
    "evolution.cli",
    "devices.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mimesys",
        description="Realtime performance animation: evolve Basic Motions, perform them live.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = sub.add_parser("bench", help="benchmarks printing JSON (blend, material, ingest, latency, soak, ...)")
    bench_sub = bench.add_subparsers(dest="bench_kind", metavar="KIND")
    bench.set_defaults(func=lambda a: (bench.print_help(), 2)[1])
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that part is not built yet
                continue
            raise
        if hasattr(mod, "register"):
            mod.register(sub)
        if hasattr(mod, "register_bench"):
            mod.register_bench(bench_sub)
    return parser


def _version() -> str:
    from . import __version__

    return f"mimesys {__version__}"


KNOWN_ERRORS = (MimesysError, DeviceError, ValueError, OSError, MemoryError)
"""What `main` turns into one line and exit 2; everything else is a bug with its traceback."""


def error_line(exc: BaseException) -> str:
    """One line for a known error: its message (several lines joined by "; "), an OSError's file
    names first."""
    if isinstance(exc, MemoryError):
        text = "out of memory" + (f" ({exc})" if str(exc) else "")
    elif isinstance(exc, OSError) and exc.strerror and not isinstance(exc, (MimesysError, DeviceError)):
        names = " -> ".join(str(n) for n in (exc.filename, exc.filename2) if n is not None)
        text = f"{names}: {exc.strerror}" if names else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def command_name(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """The subcommand as typed: ``take info``, ``library check``, ``render``."""
    parts = []
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        chosen = getattr(args, subs[0].dest, None) if subs else None
        if chosen is None:
            return " ".join(parts)
        parts.append(chosen)
        parser = subs[0].choices[chosen]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    name = command_name(parser, args)
    try:
        rc = args.func(args)
    except BrokenPipeError:  # `mimesys library info X | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KNOWN_ERRORS as exc:
        if os.environ.get("MIMESYS_TRACEBACK"):
            raise
        print(f"mimesys {name}: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mimesys {name}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
