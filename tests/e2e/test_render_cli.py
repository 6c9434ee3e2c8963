"""`mimesys render` end to end: golden positions for testers, clear errors for bad input."""

import subprocess
import sys

import numpy as np
import pytest

from runtime.library import write_library
from runtime.motion import Library
from tests.helpers import angles_deg, random_library, reference_displacement, reference_normals, sphere

CLI = [sys.executable, "-m", "runtime.cli"]


def run(*args, cwd=None):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    mesh = sphere(3)
    lib = random_library(mesh, 6, seed=11)
    write_library(d / "mesh.glb", Library(mesh.n_vertices), mesh)
    write_library(d / "lib.glb", lib, mesh)
    (d / "rig.toml").write_text('name = "ball"\nmesh = "mesh.glb"\nlibrary = "lib.glb"\n')
    (d / "t.csv").write_text("time,m0,m1,m3,m5\n0,0,0,0,0\n1,1,0.5,-0.7,2\n2,0.25,1.7,1,-1\n")
    return d, mesh, lib


@pytest.mark.parametrize("output", ["null://", "png://frames/"])
def test_positions_match_the_reference_at_every_frame(rig, tmp_path, output):
    """Catches a wrong frame time, weight interpolation or blend in the golden positions, and
    normals in the file that are not those of the blended surface (or missing)."""
    d, mesh, lib = rig
    r = run("render", d, "--weights", d / "t.csv", "--output", output, "--fps", 4,
            "--positions", tmp_path / "pos.npz", "--size", "160x90", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "blend: cpu" in r.stdout
    with np.load(tmp_path / "pos.npz", allow_pickle=False) as z:
        pos, nrm = z["positions"], z["normals"]
    assert pos.shape == nrm.shape == (9, mesh.n_vertices, 3) and pos.dtype == nrm.dtype == np.float32
    keys = {"m0": [0, 1, 0.25], "m1": [0, 0.5, 1.7], "m3": [0, -0.7, 1], "m5": [0, 2, -1]}
    for i in range(9):
        t = i / 4
        w = np.zeros(len(lib))
        for name, vals in keys.items():
            w[lib.index(name)] = np.interp(t, [0, 1, 2], vals)
        ref = mesh.vertices + reference_displacement(lib, w)
        assert np.abs(pos[i] - ref).max() <= 1e-6 * mesh.d_max
        assert angles_deg(nrm[i], reference_normals(ref, mesh.faces)).max() <= 0.1
    if output.startswith("png"):
        assert len(list((tmp_path / "frames").glob("frame_*.png"))) == 9


@pytest.mark.parametrize(
    "args, message",
    [
        (["--output", "vdeo://x.mp4"], "unknown output scheme 'vdeo'"),
        (["--output", "video://x.mp4?crff=3"], "crff"),
        (["--output", "null://", "--size", "12x"], "WIDTHxHEIGHT"),
        (["--output", "null://", "--blend", "tpu"], "invalid choice: 'tpu'"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(rig, tmp_path, args, message):
    d, _, _ = rig
    r = run("render", d, "--weights", d / "t.csv", *args, cwd=tmp_path)
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_motion_and_missing_rig(rig, tmp_path):
    d, _, _ = rig
    bad = tmp_path / "bad.csv"
    bad.write_text("time,m0,nose_wiggle\n0,0,0\n")
    r = run("render", d, "--weights", bad, "--output", "null://")
    assert r.returncode == 2 and "['nose_wiggle'] name no motion" in r.stderr
    r = run("render", tmp_path / "nowhere", "--weights", bad, "--output", "null://")
    assert r.returncode == 2 and "no such rig directory" in r.stderr


def test_rig_check_reports_each_problem(rig, tmp_path):
    d, mesh, _ = rig
    r = run("rig", "check", d)
    assert r.returncode == 0 and "ok" in r.stdout
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "rig.toml").write_text(
        'mesh = "../escape.obj"\n'
    )
    r = run("rig", "check", bad)
    assert r.returncode == 2 and "escapes the rig directory" in r.stdout
    (bad / "rig.toml").write_text(
        'mesh = "m.glb"\nlibrary = "missing.glb"\n[lines.brow]\nanchors = [0, 99999]\n'
    )
    write_library(bad / "m.glb", Library(mesh.n_vertices), mesh)
    r = run("rig", "check", bad, "--json")
    assert r.returncode == 2
    assert "library file 'missing.glb' not found" in r.stdout
    assert "line brow: anchor(s) [99999] are not vertices" in r.stdout


def _first_frame(path):
    import av

    with av.open(str(path)) as c:
        return next(c.decode(c.streams.video[0])).to_ndarray(format="rgba")


def test_keyfill_straight_and_premultiplied_fills_differ_as_a_keyer_expects(rig, tmp_path):
    """Catches a key with only hard 0/255 edges (so straight and premultiplied fills would be the
    same file), and a premultiplied fill that is not colour × alpha of the straight one."""
    pytest.importorskip("av")
    d, _, _ = rig
    straight, premul = tmp_path / "straight.mov", tmp_path / "premul.mov"
    r = run("render", d, "--weights", d / "t.csv", "--fps", 2, "--size", "160x90",
            "--output", f"keyfill://{straight}?codec=png", "--output", f"keyfill://{premul}?codec=png&fill=premultiplied")
    assert r.returncode == 0, r.stderr
    assert "anti-aliasing: 2x supersampling" in r.stdout or "MSAA" in r.stdout
    s, p = _first_frame(straight), _first_frame(premul)
    assert s.shape == p.shape == (90, 160, 4)
    assert s[0, 0, 3] == 0 and s[0, -1, 3] == 0  # the studio background is keyed out (the top corners: the camera fits the character)
    assert s[45, 80, 3] == 255  # the character is opaque
    np.testing.assert_array_equal(s[..., 3], p[..., 3])  # one key for both fills
    a = s[..., 3:4].astype(np.int64)
    partial = (a[..., 0] > 0) & (a[..., 0] < 255)
    assert partial.sum() > 100  # soft edges along the outline
    expect = (s[..., :3].astype(np.int64) * a + 127) // 255  # round(c·a/255), written out here
    assert np.abs(p[..., :3].astype(np.int64) - expect).max() <= 1
    assert (np.abs(p[..., :3].astype(int) - s[..., :3])[partial].max(axis=1) > 8).mean() > 0.5


@pytest.mark.parametrize("args, message", [
    (["--msaa", "x"], "--msaa takes a sample count"),
    (["--supersample", "0.5"], "expected a factor from 1 (off) to 16"),
])
def test_bad_anti_aliasing_arguments(rig, tmp_path, args, message):
    """Catches AA options that crash or are silently ignored when malformed."""
    d, _, _ = rig
    r = run("render", d, "--weights", d / "t.csv", "--output", "null://", *args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_msaa_and_supersample_reach_the_renderer(rig, tmp_path):
    """Catches --msaa / --supersample parsed but not used."""
    d, _, _ = rig
    r = run("render", d, "--weights", d / "t.csv", "--fps", 1, "--size", "64x36", "--output",
            f"png://{tmp_path}/f/", "--msaa", "0", "--supersample", "4")
    assert r.returncode == 0, r.stderr
    assert "anti-aliasing: 4x supersampling (128x72)" in r.stdout
    r = run("render", d, "--weights", d / "t.csv", "--fps", 1, "--size", "64x36", "--output",
            f"png://{tmp_path}/g/", "--msaa", "0")
    assert r.returncode == 0 and "anti-aliasing: off" in r.stdout


MAXRSS = """
import resource, sys
from runtime.cli import main
rc = main(sys.argv[1:])
print("maxrss_kb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(rc)
"""


def test_positions_stream_to_disk_in_flat_memory(tmp_path_factory):
    """Catches --positions holding every frame in memory: 20x the frames (140 MB more data)
    must not raise the render's peak RSS by more than 40 MB."""
    d = tmp_path_factory.mktemp("bigrig")
    mesh = sphere(5)  # 10,242 vertices: 246 KB of positions and normals a frame
    write_library(d / "mesh.glb", Library(mesh.n_vertices), mesh)
    write_library(d / "lib.glb", random_library(mesh, 4, seed=2, normals=False, radius=0.5), mesh)
    (d / "rig.toml").write_text('mesh = "mesh.glb"\nlibrary = "lib.glb"\n')
    (d / "t.csv").write_text("time,m0,m1\n0,0,0\n1,1,0.5\n2,0,1\n")
    peak = {}
    for seconds in (0.5, 10):
        out = d / f"p{seconds}.npz"
        r = subprocess.run([sys.executable, "-c", MAXRSS, "render", str(d), "--weights", str(d / "t.csv"),
                            "--output", "null://", "--fps", "60", "--duration", str(seconds), "--positions", str(out)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        peak[seconds] = int(r.stdout.split("maxrss_kb")[1]) / 1024
        with np.load(out, allow_pickle=False) as z:
            assert z["positions"].shape == z["normals"].shape == (int(seconds * 60) + 1, mesh.n_vertices, 3)
    print(f"peak RSS: {peak[0.5]:.0f} MB for 31 frames, {peak[10]:.0f} MB for 601 frames")
    assert peak[10] - peak[0.5] < 40


def test_a_positions_request_too_big_for_the_disk_is_one_line_and_exit_2(rig, tmp_path):
    """Catches a huge --positions request ending in a MemoryError traceback (or a full disk)."""
    d, _, _ = rig
    r = run("render", d, "--weights", d / "t.csv", "--output", "null://", "--duration", "1e9", "--fps", "60",
            "--positions", tmp_path / "huge.npz")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "GiB while writing" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fps, message", [("nan", "--fps nan: expected 0.01 to 1000"),
                                          ("1e-9", "--fps 1e-9: expected 0.01 to 1000"),
                                          ("inf", "--fps inf: expected")])
def test_bad_fps_is_one_clear_line(rig, fps, message):
    """Catches --fps nan / 1e-9 / inf ending in a traceback or an encoder's obscure error."""
    d, _, _ = rig
    r = run("render", d, "--weights", d / "t.csv", "--output", "null://", "--fps", fps)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_a_mesh_with_its_vertices_permuted_is_refused(rig, tmp_path):
    """Catches render/perform comparing only vertex counts: the same surface with its vertices in
    another order would play every motion on the wrong vertices with exit 0."""
    from tests.helpers import write_obj

    d, mesh, lib = rig
    perm = np.random.default_rng(4).permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
    inverse = np.argsort(perm)
    bad = tmp_path / "permuted"
    bad.mkdir()
    write_obj(bad / "mesh.obj", mesh.vertices[perm], inverse[mesh.faces])
    (bad / "lib.glb").write_bytes((d / "lib.glb").read_bytes())
    (bad / "rig.toml").write_text('mesh = "mesh.obj"\nlibrary = "lib.glb"\n')
    r = run("render", bad, "--weights", d / "t.csv", "--output", "null://")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "library lib.glb's base mesh differs from the mesh" in r.stderr and "wrong vertices" in r.stderr
    r = run("rig", "check", bad)
    assert r.returncode == 2 and "base mesh differs" in r.stdout
    # the same mesh through another format (float32 exact in OBJ text) is the same mesh
    good = tmp_path / "same"
    good.mkdir()
    write_obj(good / "mesh.obj", mesh.vertices, mesh.faces)
    (good / "lib.glb").write_bytes((d / "lib.glb").read_bytes())
    (good / "rig.toml").write_text('mesh = "mesh.obj"\nlibrary = "lib.glb"\n')
    r = run("render", good, "--weights", d / "t.csv", "--output", "null://", "--fps", 1)
    assert r.returncode == 0, r.stderr
