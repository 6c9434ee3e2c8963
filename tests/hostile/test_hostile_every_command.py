"""Every subcommand that reads a file, given a bad one: one line on stderr, exit 2.

The subcommands are enumerated from the CLI's own parser (what ``mimesys --help`` and
each ``mimesys X --help`` list), so a new subcommand fails here until it is either
given a bad-file case in `READERS` or listed in `NO_FILE_INPUT` with the reason.
"""

from __future__ import annotations

import argparse

import pytest

from tests.hostile import files
from tests.hostile.runner import run_cli

# {name}: a file made by the `bad` fixture; each case is (argv, the file its line must name)
READERS: dict[str, tuple[str, str]] = {
    "render": ("render {rig} {bomb} --output null://", "{bomb}"),
    "rig check": ("rig check {deep_rig}", "{deep_rig}/rig.toml"),
    "rig sheet": ("rig sheet {deep_rig} -o {out}/sheet.png", "{deep_rig}/rig.toml"),
    "rig path": ("rig path {deep_rig}", "{deep_rig}/rig.toml"),
    "library import": ("library import {obj} {obj} -o {out}/lib.glb", "{obj}"),
    "library info": ("library info {glb}", "{glb}"),
    "library check": ("library check {glb} --no-validator", "{glb}"),
    "library merge": ("library merge {glb} {glb} -o {out}/merged.glb", "{glb}"),
    "perform": ("perform {rig} --mapping {chain} --output null:// --duration 0", "{chain}"),
    "calibrate": ("calibrate {deep_rig} --input g=sim://glove", "{deep_rig}/rig.toml"),
    "evolve": ("evolve {mesh_rig} --auto --line l --target {obj} --budget 1", "{mesh_rig}/mesh.glb"),
    "record": ("record --input a=replay://{empty} -o {out}/r.mcap --duration 1 --quiet", "{empty}"),
    "take info": ("take info {bomb}", "{bomb}"),
    "take import": ("take import {csv} -o {out}/t.mcap", "{csv}"),
    "take export": ("take export {empty} -o {out}/t.csv", "{empty}"),
    "replay": ("replay {bomb}", "{bomb}"),
    "bench blend": ("bench blend --rig {mesh_rig} --quick --json", "{mesh_rig}/mesh.glb"),
    "bench material": ("bench material {deep_rig} --motions 1", "{deep_rig}/rig.toml"),
    "bench studio": ("bench studio {deep_rig}", "{deep_rig}/rig.toml"),
    "bench lod": ("bench lod --rig {mesh_rig} --frames 1 --json", "{mesh_rig}/mesh.glb"),
}
NO_FILE_INPUT = {
    "demo": "the bundled Frog only",
    "devices": "lists hardware; --channels takes a URL, not a file",
    "bench latency": "the bundled Frog only",
    "bench soak": "the bundled Frog and simulated devices (--take is an output)",
    "bench ingest": "synthetic packets only",
    "bench flood": "the bundled Frog and synthetic packets",
    "bench gpu": "runs bench blend, latency and studio on the bundled Frog",
}
REPORTS = {"rig check"}
"""Commands whose problems are their report: printed as ``problem: ...`` on stdout, exit 2."""


def leaf_commands(parser: argparse.ArgumentParser, prefix: tuple = ()) -> list[str]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [" ".join(prefix)]
    out = []
    for name, sub in subs[0].choices.items():
        out += leaf_commands(sub, prefix + (name,))
    return out


def test_every_subcommand_is_covered():
    """Catches a subcommand added without a bad-file case here (or a stated reason it reads none)."""
    from runtime.cli import build_parser

    commands = leaf_commands(build_parser())
    top = run_cli("--help", memory=None)  # the real CLI lists the same top-level commands
    assert top.returncode == 0 and {c.split()[0] for c in commands} <= set(top.stdout.split()), top.stdout
    missing = [c for c in commands if c not in READERS and c not in NO_FILE_INPUT]
    assert not missing, f"subcommands with no bad-file case in {__name__}: {missing}"
    stale = [c for c in [*READERS, *NO_FILE_INPUT] if c not in commands]
    assert not stale, f"cases for subcommands that no longer exist: {stale}"


@pytest.fixture(scope="module")
def bad(tmp_path_factory, rig):
    from tests.hostile.runner import MAPPING, rig_with

    d = tmp_path_factory.mktemp("bad")
    paths = {"rig": rig, "out": d / "out"}
    paths["out"].mkdir()
    for name, content in {"bomb.mcap": files.mcap_zstd_bomb(), "empty.mcap": b"",
                          "obj.obj": files.obj_index_overflow(), "glb.glb": files.gltf_negative_stride(),
                          "csv.csv": files.livelink_csv_huge_field()}.items():
        (d / name).write_bytes(content)
        paths[name.split(".")[0]] = d / name
    paths["chain"] = d / "chain.toml"
    paths["chain"].write_text(MAPPING.replace('input = "g.thumb"', f'input = "{files.long_chain()}"'))
    paths["deep_rig"] = rig_with(rig, d / "deep_rig", {"rig.toml": 'mesh = "mesh.obj"\n' + files.deep_toml()})
    paths["mesh_rig"] = rig_with(rig, d / "mesh_rig", {
        "mesh.glb": files.gltf_negative_stride(),
        "rig.toml": 'mesh = "mesh.glb"\nlibrary = "motions.glb"\n[lines.l]\nanchors = [0, 1]\n'})
    return paths


@pytest.mark.parametrize("command", sorted(READERS))
def test_bad_file_is_one_line_and_exit_2(bad, command):
    argv, named = READERS[command]
    r = run_cli(*argv.format(**bad).split())
    if command in REPORTS:
        assert r.returncode == 2 and r.stderr == "", r.stderr
        problems = [line for line in r.stdout.splitlines() if line.startswith("problem:")]
        assert len(problems) == 1 and named.format(**bad) in problems[0], r.stdout
        return
    r.one_line_error(command, named.format(**bad))
