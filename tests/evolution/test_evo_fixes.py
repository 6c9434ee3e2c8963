"""Issue 12, point 5: the session and operator fixes found in review, one test (or more) per fix.

Each test names the bug it catches; each failed on the code before its fix (the report of
issue 12 lists how).
"""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import Genome, MainPath
from evolution.operators import LineFrame, mutate, random_genome
from evolution.session import SESSION_FILE, NewIndividual, Session
from evolution.synthetic import mirror_map, nearest_vertex, write_obj, write_rig
from evolution.user import SimulatedUser
from runtime.cli import main

SYMMETRY = {"axis": "x", "center": 0.0}


def _new(frame, rng, n=1):
    return [NewIndividual(g, "random", p) for g, p in (random_genome(frame, rng) for _ in range(n))]


# ---------------------------------------------------------------------------------------------
# 1. a damaged session file: one clear error, the file left untouched, never appended to


def _damaged_session(tmp_path, frame, rng) -> Path:
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(frame, rng, 300))  # several pages of individuals
        s.set_population(ids[:4])
        s._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")  # everything in the main file
    path = tmp_path / "s" / SESSION_FILE
    for extra in ("-wal", "-shm"):
        Path(str(path) + extra).unlink(missing_ok=True)
    data = bytearray(path.read_bytes())
    assert len(data) >= 8 * 4096
    page = 4096 * (len(data) // 4096 // 2)  # a page in the middle of the file (individuals' rows)
    data[page + 100 : page + 900] = bytes(range(256)) * 3 + bytes(32)
    path.write_bytes(bytes(data))
    return path


def test_a_damaged_session_file_is_one_clear_error_and_left_untouched(tmp_path, mouth_frame, rng):
    # before: it opened; count() said 300 or raised a bare sqlite3.DatabaseError, and the next
    # add() wrote into the damaged file
    path = _damaged_session(tmp_path, mouth_frame, rng)
    before = path.read_bytes()
    with pytest.raises(EvolutionError) as info:
        Session(tmp_path / "s", meta={"line": "mouth"})
    message = str(info.value)
    assert str(path) in message and "damaged" in message and "untouched" in message
    assert "--session" in message and len(message.splitlines()) == 1
    assert path.read_bytes() == before  # not a byte written


def test_database_errors_after_opening_are_evolution_errors(tmp_path, mouth_frame, rng):
    # before: a read that met damage (or a locked file) raised sqlite3.DatabaseError itself
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 2))

        class Broken:
            def execute(self, *a, **k):
                raise sqlite3.DatabaseError("database disk image is malformed")

            def close(self):
                pass

        s._db = Broken()
        for call in (lambda: s.individual(ids[0]), lambda: s.count(), lambda: s.population, lambda: s.saved()):
            with pytest.raises(EvolutionError, match=re.escape(str(s.path)) + ".*malformed"):
                call()


def test_an_intact_session_still_opens(tmp_path, mouth_frame, rng):
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 3))
    with Session(tmp_path / "s") as s:
        assert s.count() == 3 and s.descendants == ids


# ---------------------------------------------------------------------------------------------
# 2. the session records distances, seed, target and budget; one rig however it is spelt;
#    rerunning resumes instead of duplicating


@pytest.fixture
def rig_dir(tmp_path, head_mesh, mouth_anchors):
    return write_rig(tmp_path / "rig", head_mesh, {"mouth": (mouth_anchors, False)}, symmetry=SYMMETRY)


def _target(mouth_material, tmp_path, seed=100, shape="lift"):
    frame = LineFrame.of(mouth_material.mesh, mouth_material.line, 4, SYMMETRY)
    hidden, _ = random_genome(frame, np.random.default_rng(seed), shape)
    path = tmp_path / f"target{seed}.obj"
    write_obj(path, mouth_material.mesh.vertices + mouth_material.dense(hidden))
    return path


def _evolve(capsys, rig, target, session, *extra):
    argv = ["evolve", str(rig), "--auto", "--user", "oracle", "--line", "mouth", "--target", str(target), "--session", str(session),
            "--json", "--goal", "0", *extra]
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_the_session_records_distances_seed_target_budget_and_the_resolved_rig(rig_dir, mouth_material, tmp_path,
                                                                               capsys, monkeypatch):
    # before: meta held the rig as typed and no distances; nothing recorded seed, target or budget
    target = _target(mouth_material, tmp_path)
    _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "12", "--seed", "3")
    with Session(tmp_path / "s") as s:
        meta, runs = s.meta(), s.runs()
    assert meta["rig"] == str(rig_dir.resolve()) and meta["distances"] == "heat"
    assert len(runs) == 1 and runs[0]["key"]["seed"] == 3 and runs[0]["params"]["budget"] == 12
    positions = np.loadtxt([ln[2:] for ln in target.read_text().splitlines() if ln.startswith("v ")])
    import hashlib

    want = hashlib.sha256(np.ascontiguousarray(positions - mouth_material.mesh.vertices.astype(np.float64),
                                               "<f8").tobytes()).hexdigest()[:16]
    assert runs[0]["key"]["target"] == want and runs[0]["params"]["target_path"] == str(target.resolve())
    assert len(runs[0]["individuals"]) == 12
    # the same rig spelt relative to the working directory is the same rig (before: "made with rig = ...")
    monkeypatch.chdir(rig_dir.parent)
    out = _evolve(capsys, Path("rig"), target, tmp_path / "s", "--budget", "12", "--seed", "3")
    assert out["resumed"] == 12


def test_rerunning_resumes_instead_of_duplicating(rig_dir, mouth_material, tmp_path, capsys):
    # before: every rerun added another copy of the run's individuals to the session
    target = _target(mouth_material, tmp_path)
    first = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    with Session(tmp_path / "s") as s:
        count, history = s.count(), s.history()
    assert count == 15
    again = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    assert again["resumed"] == 15 and (again["error_rel"], again["best"]) == (first["error_rel"], first["best"])
    with Session(tmp_path / "s") as s:
        assert s.count() == count and s.history() == history  # nothing written at all
    # a larger budget continues the stored run: the same as one run with that budget from scratch
    more = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "25")
    fresh = _evolve(capsys, rig_dir, target, tmp_path / "fresh", "--budget", "25")
    assert more["resumed"] == 15 and (more["individuals"], more["error_rel"]) == (25, fresh["error_rel"])
    with Session(tmp_path / "s") as s, Session(tmp_path / "fresh") as f:
        assert s.count() == 25
        assert [s.individual(i).genome for i in range(1, 26)] == [f.individual(i).genome for i in range(1, 26)]
        assert [s.individual(i).parents for i in range(1, 26)] == [f.individual(i).parents for i in range(1, 26)]
        assert s.population == f.population
    # a smaller budget reports the run as it stood then, writing nothing
    less = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    assert (less["error_rel"], less["best"], less["resumed"]) == (first["error_rel"], first["best"], 15)
    # another seed is another run, stored beside the first
    other = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "10", "--seed", "1")
    assert other["resumed"] == 0
    with Session(tmp_path / "s") as s:
        assert s.count() == 35 and len(s.runs()) == 2


def test_a_stored_run_that_this_code_cannot_make_again_is_an_error(rig_dir, mouth_material, tmp_path, capsys):
    target = _target(mouth_material, tmp_path)
    _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "8")
    with Session(tmp_path / "s") as s:  # tamper with one stored genome: the replay no longer matches
        g = Genome("mouth", tuple(MainPath("translation", (0.01 * j, 0.0, 0.0)) for j in range(3)), 4)
        s._db.execute("UPDATE individuals SET genome = ? WHERE id = 3", (g.dumps(),))
    assert main(["evolve", str(rig_dir), "--auto", "--user", "oracle", "--line", "mouth", "--target", str(target), "--session",
                 str(tmp_path / "s"), "--budget", "8", "--goal", "0"]) == 2
    err = capsys.readouterr().err
    assert "#3" in err and "another --session" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# 6. --export without --save fails before the run, not after it


def test_export_without_save_fails_before_the_run(rig_dir, mouth_material, tmp_path, capsys, monkeypatch):
    # before: the whole run was made (and stored), then exit 2 "no saved motions to export"
    target = _target(mouth_material, tmp_path)
    import evolution.user as user_module

    monkeypatch.setattr(user_module.SimulatedUser, "run", lambda *a, **k: pytest.fail("the run started"))
    argv = ["evolve", str(rig_dir), "--auto", "--user", "oracle", "--line", "mouth", "--target", str(target), "--budget", "20",
            "--session", str(tmp_path / "s"), "--export", str(tmp_path / "out.glb")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--save" in err and "no saved motions" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.glb").exists()
    with Session(tmp_path / "s") as s:
        assert s.count() == 0


# ---------------------------------------------------------------------------------------------
# 5. --auto never returns a result worse than the rest pose


def test_the_user_never_returns_worse_than_rest(mouth_material, mouth_frame):
    # before: error_rel 1.32 at budget 10 (this target and seed), worse than no motion at all
    hidden, _ = random_genome(mouth_frame, np.random.default_rng(100), None)
    target = mouth_material.dense(hidden)
    r = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(3)).run(10)
    assert r.individuals == 10 and r.error_rel == 1.0 and r.rest and r.best is None and not r.reached
    assert all(not any(p.T) and p.kind == "translation" for p in r.genome.paths)  # the zero genome
    assert max(r.errors) <= 1.0 and r.errors[-1] == r.error_rel
    assert r.to_json()["rest"] is True and r.to_json()["best"] is None
    # the zero genome's motion is the rest pose: its error against the target is exactly 1
    assert np.linalg.norm(mouth_material.dense(r.genome) - target) / np.linalg.norm(target) == pytest.approx(1.0)
    # with a larger budget it finds better than rest, and says so
    r = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(3)).run(60)
    assert not r.rest and r.best is not None and r.error_rel < 1.0


def test_a_rest_result_through_the_cli_saves_nothing(rig_dir, mouth_material, tmp_path, capsys):
    frame = LineFrame.of(mouth_material.mesh, mouth_material.line, 4, SYMMETRY)
    hidden, _ = random_genome(frame, np.random.default_rng(100), None)
    target = tmp_path / "t.obj"
    write_obj(target, mouth_material.mesh.vertices + mouth_material.dense(hidden))
    out = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "10", "--seed", "3", "--save", "smile")
    assert out["rest"] is True and out["error_rel"] == 1.0 and out["best"] is None and out["saved"] is None
    with Session(tmp_path / "s") as s:
        assert s.saved() == {} and s.count() == 10


# ---------------------------------------------------------------------------------------------
# 4. linked mutation: one direction, but each point's radius follows its own quality


def test_linked_mutation_steps_each_point_by_its_own_quality(mouth_frame):
    # before: every moving point stepped by the first moving point's radius (radii[moving[0]])
    g = random_genome(mouth_frame, np.random.default_rng(5), "free")[0]
    q = np.array([0.2, 0.6, 0.9])
    mean = 0.12 * (1 - q) ** 2 * mouth_frame.d_max  # MUTATE_RADIUS·(1 − q)²·d_max, from the docstring
    rng = np.random.default_rng(21)
    ratios, dirs = [], []
    for _ in range(200):
        child, params = mutate(g, q, mouth_frame, rng, link="linked")
        steps = np.array([np.subtract(c.T, p.T) for c, p in zip(child.paths, g.paths)])
        r = np.linalg.norm(steps, axis=1)
        unit = steps / r[:, None]
        assert np.allclose(unit, unit[0], atol=1e-12)  # one shared direction
        ratios.append(r / mean)
        dirs.append(unit[0])
    ratios = np.array(ratios)
    # one shared draw: the same multiple of each point's own mean (|1 + z/4|) ...
    assert np.allclose(ratios, ratios[:, :1], rtol=1e-12)
    # ... whose mean is ≈ 1 (folded normal N(1, 1/4)): each point's mean step is its own quality's
    assert np.mean(ratios[:, 0]) == pytest.approx(1.0, abs=0.05)
    assert np.linalg.norm(np.mean(dirs, axis=0)) < 0.2  # directions still uniform


def test_linked_mutation_with_equal_qualities_draws_as_before(mouth_frame):
    # the Frog's recorded sessions (linked, equal qualities) replay bit for bit: the same
    # draws in the same order — directions (k×3), one normal per moving point, rotation and
    # pivot directions (2 × k×3), the rotation scale — and the shared radius |m + (m/4)·z₀|
    g = random_genome(mouth_frame, np.random.default_rng(5), "twist")[0]
    for q in ([0.5, 0.5, 0.5], [1.0, 0.3, 0.3]):
        rng, ref = np.random.default_rng(8), np.random.default_rng(8)
        child, params = mutate(g, q, mouth_frame, rng, link="linked")
        ref.normal(size=(3, 3))
        moving = [j for j in range(3) if q[j] < 1.0]
        z = [ref.standard_normal() for _ in moving]
        ref.normal(size=(3, 3)), ref.normal(size=(3, 3)), ref.normal(1.0, 0.25)
        assert rng.bit_generator.state == ref.bit_generator.state
        m = 0.12 * (1 - q[moving[0]]) ** 2 * mouth_frame.d_max
        want = abs(m + 0.25 * m * z[0])
        for j in range(3):
            assert params["radii"][j] * mouth_frame.d_max == pytest.approx(want if j in moving else 0.0, rel=1e-15)


# ---------------------------------------------------------------------------------------------
# 3. a closed line across the mirror plane gets its main points in mirror pairs


def _ring_rig(tmp_path, head_mesh, degrees):
    """A closed ring round the synthetic head at y = -0.3, its first anchor `degrees` left of the front."""
    mm = mirror_map(head_mesh)
    t = np.radians(degrees)
    a0 = nearest_vertex(head_mesh, (-0.8 * np.sin(t), -0.3, 0.9 * np.cos(t)))
    left, back, front = (nearest_vertex(head_mesh, p) for p in ((-0.8, -0.3, 0.0), (0, -0.3, -0.9), (0, -0.3, 0.9)))
    anchors = [a0, left, back, int(mm[left]), int(mm[a0]), front]
    return write_rig(tmp_path / f"ring{degrees}", head_mesh, {"ring": (anchors, True)}, symmetry=SYMMETRY), mm


def test_a_closed_line_across_the_plane_gets_mirror_pairs_of_main_points(tmp_path, head_mesh):
    # before: from a first anchor 22.5° off the front the quarter arcs fell between the plane
    # crossings, LineFrame found no mirror pairs and fell back to the line's own plane
    from evolution.lines import line_from_rig
    from runtime.rig import load_rig

    rig_dir, mm = _ring_rig(tmp_path, head_mesh, 22.5)
    rig = load_rig(rig_dir)
    line = line_from_rig(rig, "ring")
    assert set(mm[line.vertices].tolist()) == set(line.vertices.tolist())  # the ring is its own mirror image
    v = head_mesh.vertices.astype(np.float64)
    main = line.main_vertices
    assert v[main[0], 0] == 0.0 and v[main[2], 0] == 0.0  # on the plane x = 0 (back, front or front, back)
    assert mm[main[1]] == main[3]  # the other two are mirror images
    assert line.vertices[0] == main[0] and line.arc[line.main[2]] == pytest.approx(0.5 * line.length, rel=1e-6)
    frame = LineFrame.of(head_mesh, line, 4, rig.symmetry)
    assert frame.rig_plane and frame.pairs.tolist() == [0, 3, 2, 1] and frame.normal.tolist() == [1.0, 0.0, 0.0]
    # a mirror prior now moves the line as mirror images about x = 0 (the vertex map from the mesh itself)
    mirror = random_genome(frame, np.random.default_rng(2), "mirror")[0]
    samples = frame.geometry.line_samples(mirror)  # (n, S, 3)
    pos = {int(u): i for i, u in enumerate(line.vertices)}
    twin = np.array([pos[int(mm[u])] for u in line.vertices])
    flipped = samples[twin] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(flipped - samples).max() < 1e-9 * frame.d_max and np.abs(samples).max() > 1e-3 * frame.d_max


def test_a_closed_line_already_paired_keeps_its_main_points(head_mesh):
    # a line whose first anchor lies on the plane (as the Frog's mouth, head and throat) is unchanged
    from evolution.lines import trace_line

    mm = mirror_map(head_mesh)
    front, left, back = (nearest_vertex(head_mesh, p) for p in ((0, -0.3, 0.9), (-0.8, -0.3, 0.0), (0, -0.3, -0.9)))
    anchors = [front, left, back, int(mm[left])]
    plain, paired = trace_line(head_mesh, "r", anchors, True), trace_line(head_mesh, "r", anchors, True, SYMMETRY)
    assert np.array_equal(plain.vertices, paired.vertices) and np.array_equal(plain.main, paired.main)
    assert np.array_equal(plain.arc, paired.arc)


def _tube(m: int, phase: float):
    """An open tube of two rings of m vertices (angles phase + 2πk/m) round the y axis, radius 1, height 3."""
    from runtime.mesh import Mesh

    ang = phase + 2 * np.pi * np.arange(m) / m
    ring = np.stack([np.cos(ang), np.zeros(m), np.sin(ang)], axis=1)
    v = np.concatenate([ring, ring + [0.0, 3.0, 0.0]])
    i = np.arange(m)
    j = (i + 1) % m
    f = np.concatenate([np.stack([i, m + i, j], 1), np.stack([j, m + i, m + j], 1)])
    return Mesh(v, f, name=f"tube{m}")


@pytest.mark.parametrize("m,phase", [(8, np.pi / 8), (7, np.pi / 2 + np.pi / 7)])
def test_a_closed_line_crossing_the_plane_through_edges_gets_two_mirror_pairs(tmp_path, m, phase):
    # 8 vertices at 22.5° + 45°k: no vertex on x = 0; 7 vertices: one on the plane, the other
    # crossing through an edge. Either way four main points in two mirror pairs (0↔3, 1↔2)
    # (before: the quarter arcs from vertex 1 paired nothing, and the frame fell back)
    from evolution.lines import line_from_rig
    from runtime.rig import load_rig

    mesh = _tube(m, phase)
    anchors = [1, 1 + m // 3, 1 + 2 * m // 3]
    rig = load_rig(write_rig(tmp_path / "tube", mesh, {"rim": (anchors, True)}, symmetry=SYMMETRY))
    line = line_from_rig(rig, "rim")
    mesh = rig.mesh
    assert sorted(line.vertices.tolist()) == list(range(m))
    frame = LineFrame.of(mesh, line, 4, SYMMETRY)
    assert frame.rig_plane and frame.pairs.tolist() == [3, 2, 1, 0]
    x = mesh.vertices[line.main_vertices, 0].astype(np.float64)
    assert np.all(np.abs(x) > 1e-6) and x[0] == pytest.approx(-x[3], abs=1e-6) and x[1] == pytest.approx(-x[2], abs=1e-6)
