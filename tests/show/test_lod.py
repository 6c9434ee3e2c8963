"""Levels of detail (``--lod``): a reduced mesh bound to the full one by barycentric coordinates. The
full mesh, its motions and the positions a tester reads never change; the reduced mesh follows it."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from tests.helpers import need, random_library, reference_displacement, sphere

# in CI (mimesys[all]) the lod extra must be there: a skip would be a green run that tested no LOD
need(importlib.util.find_spec("fast_simplification"), "fast-simplification is not installed (pip install mimesys[lod])")

from runtime.lod import KEEP, build_lod, choose_level, parse_lod  # noqa: E402


def _rig():
    mesh = sphere(3, colors=False)
    return mesh, random_library(mesh, n_motions=8, seed=4, normals=False)


def _weights(lib, rng):
    w = rng.uniform(-0.6, 1.6, len(lib))
    w[1], w[2] = np.inf, -np.inf  # the ends of their clamp ranges
    return w


@pytest.mark.parametrize("level", sorted(KEEP))
def test_the_reduced_mesh_stays_on_its_bound_triangles_of_the_full_mesh(level):
    """Catches: a reduced mesh that drifts off the full surface as the motions play (morph targets
    decimated on their own instead of bound, a wrong barycentric weight, a support missing a vertex
    whose triangle moves), or one that was not reduced at all."""
    from runtime.blend import Blender

    mesh, lib = _rig()
    lod = build_lod(mesh, lib, level)
    d_max = mesh.d_max
    assert lod.mesh.n_faces <= 1.2 * KEEP[level] * mesh.n_faces
    assert lod.library.names == lib.names and [m.clamp for m in lod.library] == [m.clamp for m in lib]
    # the binding: barycentric coordinates of the bound face's corners
    assert (lod.bary >= -1e-12).all() and np.abs(lod.bary.sum(axis=1) - 1).max() < 1e-12
    np.testing.assert_array_equal(np.sort(lod.triangles, axis=1), np.sort(mesh.faces[lod.faces], axis=1))
    rng = np.random.default_rng(7)
    blender = Blender(lod.mesh, lod.library, backend="cpu")
    full = mesh.vertices.astype(np.float64)
    for _ in range(6):
        w = _weights(lib, rng)
        x = full + reference_displacement(lib, w)  # the full mesh posed, float64 from the definitions
        tri = x[lod.triangles]  # (n, 3, 3) the bound triangles, posed
        on = np.einsum("nk,nkc->nc", lod.bary, tri)
        blender.update(w)
        got = blender.positions().astype(np.float64)
        assert np.abs(got - on).max() <= 1e-6 * d_max
        # and on the triangle's plane: the distance along its normal
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        assert np.abs(np.einsum("nc,nc->n", got - tri[:, 0], n)).max() <= 1e-6 * d_max
    blender.release()


def test_a_reduced_motion_is_the_binding_of_the_full_motion():
    """Catches: reduced morph targets that are not B times the full ones (the GPU blends them directly,
    so any other deltas put the reduced mesh off the full one at some weights)."""
    mesh, lib = _rig()
    lod = build_lod(mesh, lib, 1)
    for m, r in zip(lib, lod.library):
        dense = np.zeros((m.segments, mesh.n_vertices, 3))
        dense[:, m.indices] = m.offsets.astype(np.float64)
        want = np.einsum("nk,snkc->snc", lod.bary, dense[:, lod.triangles])  # (S, n, 3)
        got = np.zeros_like(want)
        got[:, r.indices] = r.offsets
        assert np.abs(got - want).max() <= 1e-6 * mesh.d_max
        assert set(r.indices) == set(np.flatnonzero(np.isin(lod.triangles, m.indices).any(axis=1)))


def test_lod_choices():
    """Catches: an --lod value taken that is no level, or auto reducing the mesh where nothing is drawn."""
    assert parse_lod("auto") == "auto" and parse_lod("2") == 2
    with pytest.raises(ValueError, match="--lod"):
        parse_lod("3")
    mesh, _ = _rig()
    assert choose_level("auto", None, mesh)[0] == 0
    assert choose_level(2, None, mesh)[0] == 2


@pytest.mark.gl
def test_a_take_renders_the_same_full_mesh_positions_with_and_without_a_lod(tmp_path, capsys):
    """Catches: --positions that are the drawn (reduced) mesh's, or full-mesh positions that change when a
    level of detail is drawn (the full blend skipped, or the weights fed to one blender only)."""
    need(importlib.util.find_spec("mcap"), "mcap is not installed (pip install mimesys[record])")
    from tests.show.rig_dirs import make_rig

    from runtime.cli import main
    from runtime.rig import load_rig
    from runtime.show.loop import Show
    from runtime.show.mapping import parse_mapping

    rig_dir = make_rig(tmp_path / "ball")
    rig = load_rig(str(rig_dir))
    text = ('[devices]\nglove = "sim://glove?seed=3&rate=120"\n'
            + "".join(f'[[motion]]\nname = "m{k}"\ninput = "glove.{f} * 1.3"\n'
                      for k, f in enumerate(("thumb", "index", "middle", "ring", "pinky", "index"))))
    mapping = parse_mapping(text, rig.library.names)
    take = tmp_path / "take.mcap"
    show = Show(rig.mesh, rig.library, mapping, inputs=mapping.devices, outputs=[], fps=30, record=str(take),
                live_line=False)
    show.start().run(1.0)
    show.close()
    got = {}
    for level in ("0", "1", "2"):
        out = tmp_path / f"pos{level}.npz"
        rc = main(["render", str(rig_dir), str(take), "--output", f"png://{tmp_path}/png{level}/",
                   "--size", "96x64", "--positions", str(out), "--lod", level])
        assert rc == 0
        text_out = capsys.readouterr().out
        assert (f"level of detail: {level}" in text_out) == (level != "0"), text_out
        with np.load(out) as z:
            got[level] = (z["positions"].copy(), z["normals"].copy())
    assert got["0"][0].shape[1] == rig.mesh.n_vertices and np.ptp(got["0"][0][:, :, 0], axis=0).max() > 1e-3
    for level in ("1", "2"):
        np.testing.assert_array_equal(got[level][0], got["0"][0])  # identical, bit for bit
        np.testing.assert_array_equal(got[level][1], got["0"][1])


@pytest.mark.gl
def test_a_show_draws_its_level_of_detail_and_maps_the_full_library():
    """Catches: perform --lod that is ignored (the full mesh drawn), or one that hands the reduced mesh's
    library to the mapping (weights of other motions) instead of only to what is drawn."""
    from runtime.show.loop import Show
    from runtime.show.mapping import parse_mapping

    mesh, lib = _rig()
    mapping = parse_mapping('[[motion]]\nname = "m3"\ninput = "0.5"\n', lib.names)
    show = Show(mesh, lib, mapping, inputs={}, outputs=["null://"], fps=30, size=(64, 48), live_line=False,
                lod=2)
    frames = []
    show.on_frame.append(lambda f: frames.append(f.weights.copy()))
    show.start()
    try:
        show.run(0.4)
        assert show.lod_level == 2 and show.drawn_mesh is build_lod(mesh, lib, 2).mesh
        assert show.blender.mesh is show.drawn_mesh and show.renderer is not None
    finally:
        show.close()
    assert frames and len(frames[-1]) == len(lib) and frames[-1][3] == pytest.approx(0.5)


def _head_and_eyes():
    """A head (a sphere, one green) with two small eyeballs (spheres painted white with a black pupil)
    and a small one-coloured button: what a level of detail must not smear, and what it may reduce."""
    from runtime.mesh import Mesh

    head, eye = sphere(5, colors=False), sphere(3, colors=False)
    parts, colours, faces, n = [], [], [], 0
    for piece, at, scale, paint in ((head, (0, 0, 0), 1.0, "green"), (eye, (0.4, 0.5, 0.8), 0.2, "eye"),
                                    (eye, (-0.4, 0.5, 0.8), 0.2, "eye"), (eye, (0, -0.5, 0.9), 0.15, "green")):
        v = piece.vertices * scale + np.array(at)
        c = np.tile([0.2, 0.6, 0.1, 1.0], (len(v), 1))
        if paint == "eye":
            c[:] = [0.9, 0.9, 0.9, 1.0]
            c[piece.vertices[:, 2] > 0.8] = [0.02, 0.02, 0.02, 1.0]  # the pupil, round the +z pole
        parts.append(v), colours.append(c), faces.append(piece.faces + n)
        n += len(v)
    return Mesh(np.concatenate(parts), np.concatenate(faces), colors=np.concatenate(colours).astype(np.float32))


def test_small_pieces_painted_with_detail_are_drawn_whole():
    """Catches a level of detail that decimates an eyeball with the head (its pupil smeared into a
    blotch by the few vertices left), or one that keeps every small piece whole (a one-coloured
    button has nothing to smear): the painted eyeballs' triangles are all there, on their own vertices,
    coloured as they were; the head and the button are reduced; auto counts the whole pieces."""
    from runtime.lod import AUTO_TRIANGLES, kept_whole, level_triangles
    from runtime.mesh import Mesh
    from runtime.parts import components

    mesh = _head_and_eyes()
    comp = components(mesh)
    assert kept_whole(mesh).tolist() == [False, True, True, False]
    lib = random_library(mesh, n_motions=3, seed=2, normals=False)
    lod = build_lod(mesh, lib, 2)
    lod_comp = components(mesh)[lod.triangles[:, 0]]
    for piece in (1, 2):
        full_faces = mesh.faces[comp[mesh.faces[:, 0]] == piece]
        mine = lod.mesh.faces[lod_comp[lod.mesh.faces[:, 0]] == piece]
        assert len(mine) == len(full_faces)
        own = np.flatnonzero(lod_comp == piece)
        # each of its vertices is a vertex of the full piece (bound with weight 1 to a corner)
        assert np.allclose(lod.bary[own].max(axis=1), 1.0)
        np.testing.assert_allclose(lod.mesh.colors[own], mesh.colors[lod.triangles[own, lod.bary[own].argmax(1)]],
                                   atol=1e-6)
    drawn = np.bincount(lod_comp[lod.mesh.faces[:, 0]], minlength=4)
    full = np.bincount(comp[mesh.faces[:, 0]], minlength=4)
    assert (drawn[[0, 3]] < 0.25 * full[[0, 3]]).all()  # head and button reduced, the button too
    assert drawn[[0, 3]].sum() <= 1.2 * KEEP[2] * full[[0, 3]].sum()
    whole = 2 * len(sphere(3).faces)
    assert level_triangles(mesh, 2) == whole + round(KEEP[2] * (mesh.n_faces - whole))
    assert abs(lod.mesh.n_faces - level_triangles(mesh, 2)) <= 0.05 * level_triangles(mesh, 2)

    class Llvmpipe:
        info = {"GL_RENDERER": "llvmpipe (LLVM 15.0.7, 256 bits)"}

    big = Mesh(np.concatenate([mesh.vertices, mesh.vertices + 3]), np.concatenate([mesh.faces, mesh.faces + mesh.n_vertices]),
               colors=np.concatenate([mesh.colors, mesh.colors]))
    assert big.n_faces > AUTO_TRIANGLES
    level, why = choose_level("auto", Llvmpipe(), big)
    assert level == next(k for k in sorted(KEEP) if level_triangles(big, k) <= AUTO_TRIANGLES), why
