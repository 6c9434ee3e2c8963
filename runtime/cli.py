"""The ``mimesys`` command line.

Each package contributes its own commands: a module in ``COMMAND_MODULES`` has
``register(subparsers)`` adding top-level commands, and may have
``register_bench(bench_subparsers)`` adding ``mimesys bench KIND``. A command's
parser sets ``func(args) -> int``. Every MimesysError (and ValueError from URL
parsing) becomes one clear line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except (MimesysError, ValueError, FileNotFoundError) as exc:
        print(f"mimesys {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mimesys {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `mimesys library info X | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
