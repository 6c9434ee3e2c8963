"""The Frog's motions are grown by the evolution core, and their recorded sessions rebuild them bit for bit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runtime.library import read_library
from runtime.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
SESSIONS = ROOT / "rigs" / "frog" / "sessions.csv"


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


@pytest.fixture(scope="module")
def library(rig):
    return read_library(rig.library_path)


def _rebuild_genome(rig, ancestry: list, target_id: int):
    """The genome of individual `target_id`, from nothing but its ancestry and the evolution operators
    (an independent replay: the records as stored in the library, the operators as the core has them)."""
    from evolution.genome import Genome
    from evolution.lines import line_from_rig
    from evolution.operators import LineFrame, mate, mutate, random_genome

    begin, *records = ancestry
    assert begin[1] == "begin"
    S = rig.material["samples"]
    frames = {}

    def frame(name):
        if name not in frames:
            frames[name] = LineFrame.of(rig.mesh, line_from_rig(rig, name), S, rig.symmetry)
        return frames[name]

    genomes = {}
    for ident, op, parents, inputs, seed in records:
        rng = np.random.default_rng(seed) if seed is not None else None
        if op == "random":
            g, _ = random_genome(frame(begin[3]["line"]), rng, inputs.get("shape") or None)
        elif op == "mutate":
            p = genomes[parents[0]]
            g, _ = mutate(p, inputs["q"], frame(p.line), rng, link=inputs.get("link"))
        elif op == "mate":
            ps = [genomes[i] for i in parents]
            g, _ = mate(ps, frame(ps[0].line), rng, weights=inputs["weights"])
        elif op == "mirror":  # reflected in x = 0, onto the mirror line (or the same line, paired points)
            p = genomes[parents[0]]
            paths = [q.mirrored(np.array([1.0, 0.0, 0.0]), np.zeros(3)) for q in p.paths]
            if inputs["line"] == p.line:
                pairs = frame(p.line).pairs
                out = [None] * len(paths)
                for k, j in enumerate(pairs.tolist()):
                    out[j] = paths[k]
                paths = out
            g = Genome(inputs["line"], tuple(paths), p.samples)
        else:
            raise AssertionError(f"unexpected op {op!r} in an ancestry")
        genomes[ident] = g
    return genomes[target_id]


def test_every_motion_rebuilds_bit_for_bit_from_its_genome_and_lineage(rig, library):
    """Catches a motion not made by the operators it claims (a hand-set vertex, a genome edited after
    the fact, an operator whose use of the seed changed): each motion's ancestry replays to its
    genome exactly, and the material function of that genome gives its offsets bit for bit."""
    from evolution.genome import Genome
    from evolution.lines import line_from_rig
    from evolution.material import Material, MaterialParams
    from rigs.frog.replay import carrying_lines, distances_for

    lines = {n: line_from_rig(rig, n) for n in rig.lines}
    dists = distances_for(rig.mesh, lines, rig.symmetry, carry=carrying_lines(rig))
    materials = {}
    ops = set()
    for m in library:
        meta = m.meta
        g = _rebuild_genome(rig, meta["ancestry"], meta["individual"])
        assert g.to_json() == meta["genome"], m.name
        assert Genome.from_json(meta["genome"]).dumps() == g.dumps()
        params = MaterialParams.of(meta["material"])
        key = (meta["line"], params)
        if key not in materials:
            materials[key] = Material(rig.mesh, lines[meta["line"]], dists[meta["line"]], params)
        mat = materials[key]
        np.testing.assert_array_equal(mat.support, m.indices, err_msg=m.name)
        assert mat.offsets(g).tobytes() == m.offsets.tobytes(), m.name
        ops.update(r[1] for r in meta["ancestry"])
        # grown, not written: every motion descends from the random operator through mutations or matings
        assert sum(r[1] == "random" for r in meta["ancestry"]) >= 1
    assert {"random", "mutate", "mate", "mirror"} <= ops
    # the eyes turn on arcs: a look's S = 4 samples leave the straight line to its end
    look = library["eyeLookOutLeft"].offsets.astype(np.float64)
    chord = look[-1] / 4.0 * np.arange(1, 5)[:, None, None]
    assert np.abs(look - chord).max() > 0.002


def test_replay_cli_rebuilds_the_bundled_library_byte_for_byte(rig, tmp_path):
    """Catches a replay that differs from the build (another path through the material function, a
    meta field taken from the environment, a nondeterministic order)."""
    out = tmp_path / "replayed.glb"
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "evolve", "frog", "--replay", "all", "--export", str(out),
                        "--json"], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["identical"] is True and info["motions"] == len(rig.library)
    assert out.read_bytes() == rig.library_path.read_bytes()


def test_one_session_replays_alone_to_the_same_motions(rig, library, tmp_path):
    """Catches sessions that depend on each other's state (a shared generator, a cache keyed wrong)."""
    from rigs.frog.replay import replay

    lib, where = replay(rig, rig.file("sessions"), ["eyeBlinkLeft", "mouthSmileLeft"])
    assert sorted(lib.names) == sorted(["eyeBlinkLeft", "eyeBlinkRight", "mouthSmileLeft", "mouthSmileRight"])
    for m in lib:
        assert m.offsets.tobytes() == library[m.name].offsets.tobytes(), m.name
    assert where["eyeBlinkRight"][0] == "eyeBlinkLeft"


@pytest.mark.parametrize("row, message", [
    ("x,1,random,,shape=lift,5", "session 'x' has no begin row"),
    ("blink,1,jump,,,5", "unknown op 'jump'"),
    ("blink,1,random,,shape=lift,", "a random needs a seed"),
    ("blink,1,mutate,1,q=0.5;a,7", "q='0.5;a' is not a number"),
    ("blink,one,random,,,5", "id, parents and seed must be integers"),
    ("blink,1,random,,shape=lift", "expected 6 columns"),
])
def test_malformed_logs_are_refused_with_file_and_line(tmp_path, row, message):
    """Catches a log error that replays silently into other genomes instead of naming its row."""
    from rigs.frog.replay import ReplayError, read_log

    log = tmp_path / "s.csv"
    begin = "blink,0,begin,,line=eye_l|e=0.04,\n" if not row.startswith("x,") else ""
    log.write_text("# a log\nsession,id,op,parents,inputs,seed\n" + begin + row + "\n")
    with pytest.raises(ReplayError, match=message) as exc:
        read_log(log)
    assert f"{log}:{4 if begin else 3}" in str(exc.value)


def test_replay_refuses_a_parent_it_has_not_made(rig, tmp_path):
    """Catches a log whose lineage points at a missing individual (a truncated or merged file)."""
    from rigs.frog.replay import ReplayError, replay

    log = tmp_path / "s.csv"
    log.write_text("session,id,op,parents,inputs,seed\nb,0,begin,,line=brow_l,\nb,1,mutate,7,q=0.5;1;1,3\n")
    with pytest.raises(ReplayError, match=r"s.csv:3: parent 7 does not exist"):
        replay(rig, log)


def test_the_log_round_trips_exactly(tmp_path):
    """Catches inputs that change on the way through the file (a quality printed with fewer digits
    would make the replayed mutation step differently)."""
    from rigs.frog.replay import read_log, write_log, Action

    acts = [Action("s", 0, "begin", (), {"line": "mouth", "e": 0.09, "mu": 2.0, "inner": 0.4}, None),
            Action("s", 1, "random", (), {"shape": "mirror"}, 123),
            Action("s", 2, "mutate", (1,), {"q": [0.8123, 1.0, 0.1 + 0.2], "link": "mirrored"}, 999999),
            Action("s", 3, "mate", (1, 2), {"weights": "shared"}, 0),
            Action("s", 0, "save", (3,), {"name": "m", "clamp": [-0.25, 1.3]}, None)]
    write_log(tmp_path / "l.csv", acts, "header")
    s = read_log(tmp_path / "l.csv")["s"]
    assert s.line == "mouth" and s.material == {"e": 0.09, "mu": 2.0, "inner": 0.4}
    assert [a.inputs for a in s.actions] == [a.inputs for a in acts[1:]]
    assert [a.seed for a in s.actions] == [123, 999999, 0, None]
    assert s.actions[1].inputs["q"][2] == 0.1 + 0.2  # 0.30000000000000004, every digit kept
