"""Small builders shared by tests (no fixtures with hidden state), and the one way a test says
that its environment lacks something (`missing`): a skip on a developer's run, a failure in CI."""

from __future__ import annotations

import contextlib
import os
import socket

import numpy as np


def in_ci() -> bool:
    """True where the environment variable CI says so (``CI=true``: `.ci/run`, GitHub, GitLab)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def missing(why: str):
    """The test environment lacks something the test needs (a program, a GL context, a server).

    On a developer's machine the test skips with `why`; in CI (`in_ci`) it fails: CI installs
    everything (./dev test), so a skip there would be a green run that tested nothing."""
    import pytest

    if in_ci():
        pytest.fail(f"{why} [CI is set: a missing test environment fails here, it does not skip]", pytrace=False)
    pytest.skip(why)


def need(condition, why: str):
    """`condition`, or `missing(why)` when it is falsy (``need(shutil.which("oscsend"), "...")``)."""
    if not condition:
        missing(why)
    return condition


def espeak_ng() -> str:
    """The espeak-ng program (speech for the voice's tests; ./dev installs it), or `missing`."""
    import shutil

    return need(shutil.which("espeak-ng"), "espeak-ng is not installed (apt-get install espeak-ng)")


@contextlib.contextmanager
def udp_port():
    """A UDP socket bound to 127.0.0.1 on a port the OS picked, held for the whole block, so no other
    program can take the port between choosing it and using it; yields (socket, port). For a
    receiver the test owns (the code under test sends to it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s, s.getsockname()[1]


def started_shows(monkeypatch) -> list:
    """Every `Show` started while the test runs, in order, as it starts (so a test that runs
    ``main(["perform", ...])`` with ``vmc://127.0.0.1:0`` inputs can read the ports they bound
    from ``show.devices[i].address`` and send there: no port chosen before the show binds it)."""
    from runtime.show.loop import Show

    shows: list = []
    start = Show.start

    def recording_start(self):
        shows.append(self)
        return start(self)

    monkeypatch.setattr(Show, "start", recording_start)
    return shows


def sphere(subdivisions: int = 3, colors: bool = True):
    import trimesh

    from runtime.mesh import Mesh

    ico = trimesh.creation.icosphere(subdivisions)
    col = None
    if colors:
        col = np.ones((len(ico.vertices), 4), np.float32)
        col[:, :3] = [0.4, 0.75, 0.3]
    return Mesh(ico.vertices, ico.faces, colors=col, name="icosphere")


def random_library(mesh, n_motions: int = 9, seed: int = 0, normals: bool = True, radius: float = 0.7):
    """Motions with S in {1, 2, 3, 4}, ball supports, mixed clamps."""
    from runtime.motion import BasicMotion, Library

    rng = np.random.default_rng(seed)
    lib = Library(mesh.n_vertices)
    clamps = [(0.0, 1.0), (-0.5, 1.5), (-1.0, 2.0), (0.2, 0.8)]
    for k in range(n_motions):
        s = 1 + k % 4
        c = mesh.vertices[rng.integers(mesh.n_vertices)]
        d = np.linalg.norm(mesh.vertices - c, axis=1)
        idx = np.flatnonzero(d < radius).astype(np.int32)
        off = rng.normal(0, 0.05, (s, len(idx), 3))
        nrm = rng.normal(0, 0.1, (s, len(idx), 3)) if normals else None
        lib.add(BasicMotion(f"m{k}", idx, off, normal_offsets=nrm, clamp=clamps[k % 4]))
    return lib


def reference_displacement(library, weights) -> np.ndarray:
    """float64 (V, 3) merged displacement from the definitions, written here independently:
    a motion of S segments is the sum of its increment targets Δ_j = p(j/S) − p((j−1)/S)
    (p(0) = 0), target j weighted by S·w − (j−1) limited to [0, 1], except that the first
    target has no lower limit and the last no upper one (so the end segments extrapolate).
    The weight is first limited to the motion's clamp range; a NaN weight leaves the
    motion at rest; ±inf are the ends of the clamp range."""
    out = np.zeros((library.n_vertices, 3))
    for m, w in zip(library, weights):
        w = float(w)
        if w != w:  # NaN: at rest
            continue
        lo, hi = m.clamp
        w = lo if w < lo else hi if w > hi else w
        s = m.segments
        previous = np.zeros((m.support, 3))
        for j in range(1, s + 1):
            sample = m.offsets[j - 1].astype(np.float64)
            x = s * w - (j - 1)
            if j > 1:
                x = max(x, 0.0)
            if j < s:
                x = min(x, 1.0)
            out[m.indices] += x * (sample - previous)
            previous = sample
    return out


def reference_normals(positions, faces) -> np.ndarray:
    """(V, 3) float64 unit area-weighted vertex normals: the sum over a vertex's faces of
    (p1 − p0) × (p2 − p0), normalised; computed in float64 from the positions given."""
    p = np.asarray(positions, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def angles_deg(a, b) -> np.ndarray:
    """(N,) angles in degrees between the rows of a and b (any lengths)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    cos = (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def write_obj(path, verts, faces=None):
    """An OBJ with `v` lines (and 1-based `f` lines); %.9g round-trips float32 exactly."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    if faces is not None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def fetched_blendshapes(relative: str):
    """A file of the real blend-shape sets (tests/data/fetch_blendshapes.sh fetches them into
    the cache on first use). When they cannot be had, a developer's run skips with the
    reason; CI (``CI`` set) fails instead: there a skip would hide the real-data tests."""
    import subprocess
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    fetch = repo / "tests" / "data" / "fetch_blendshapes.sh"
    cache = Path(os.environ.get("MIMESYS_CACHE", repo / ".cache" / "mimesys")) / "blendshapes"
    path = cache / relative
    if not path.exists():
        r = subprocess.run(["bash", str(fetch), str(cache)], capture_output=True, text=True, timeout=600)
        if r.returncode != 0 or not path.exists():
            missing(f"real blend-shape set not available ({fetch.name}: {r.stderr.strip() or r.returncode})")
    return path


def render_positions(rig_dir, names, rows):
    """Run ``mimesys render RIG --positions`` on a timeline with one row per second at --fps 1,
    so frame i is row i exactly; returns positions (frames, V, 3) float32."""
    import subprocess
    import sys

    csv = rig_dir / "weights.csv"
    csv.write_text("time," + ",".join(names) + "\n"
                   + "".join(f"{i}," + ",".join(f"{x:.17g}" for x in row) + "\n" for i, row in enumerate(rows)))
    out = rig_dir / "positions.npz"
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "render", str(rig_dir), "--weights", str(csv),
                        "--output", "null://", "--fps", "1", "--positions", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with np.load(out, allow_pickle=False) as z:
        return z["positions"]


def camera_ndc(cam, points, aspect: float = 1.0):
    """(x, y, depth) of `points` (n, 3): normalised device x and y as `cam` (a runtime Camera: eye, target,
    fov) sees them at `aspect`, projected here in float64 from its eye and target, not by its matrices."""
    import math

    eye = np.asarray(cam.eye, np.float64)
    fwd = np.asarray(cam.target, np.float64) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = np.asarray(points, np.float64) - eye
    depth = rel @ fwd
    t = math.tan(math.radians(cam.fov) / 2.0)
    return (rel @ right) / (depth * t * aspect), (rel @ up) / (depth * t), depth


def srgb_decode(c) -> np.ndarray:
    """sRGB-encoded 0..1 → linear light, from IEC 61966-2-1 (written here, not imported)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def eyeballs(mesh):
    """([(centre, radius, ids)] of a head's eyeballs, the small connected components that are round (not
    the Frog's arms), the character's left (+x) first; the largest component's vertex mask), found from
    the mesh alone: centre the mean of a component's vertices, radius its nearest vertex's distance to it."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = mesh.edges
    labels = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(mesh.n_vertices,) * 2),
                                  directed=False)[1]
    sizes = np.bincount(labels)
    out = []
    for lab in np.argsort(sizes)[:-1]:
        ids = np.flatnonzero(labels == lab)
        v = mesh.vertices[ids].astype(np.float64)
        c = v.mean(axis=0)
        r = np.linalg.norm(v - c, axis=1)
        if r.std() > 1e-3 * r.mean():
            continue  # not a sphere: an arm
        out.append((c, float(r.min()), ids))
    return sorted(out, key=lambda b: -b[0][0]), labels == np.argmax(sizes)
