"""Recorded sessions are bound to a mesh by a signature that float rounding does not change, and the
bundled rig's cache key covers every source and library version that shapes the build."""

from __future__ import annotations

import numpy as np
import pytest

from runtime.mesh import Mesh, signature_mismatch


@pytest.fixture(scope="module")
def mesh():
    from evolution.synthetic import head

    return head(10)


def _moved(mesh, vertices):
    return Mesh(vertices, mesh.faces, name="moved")


def test_signature_tolerates_float_rounding_and_catches_another_mesh(mesh):
    """Catches a fingerprint of raw float32 bits (another CPU or numpy build moves a vertex by an
    ulp, and the session would be refused) and one too loose to tell meshes apart."""
    sig = mesh.signature
    ulp = _moved(mesh, np.nextafter(mesh.vertices, np.float32(np.inf)))
    assert ulp.content_hash != mesh.content_hash
    assert signature_mismatch(sig, ulp) is None
    assert signature_mismatch(sig, ulp.signature) is None  # the same from the signature string alone
    v = mesh.vertices.copy()
    v[: len(v) // 8] += np.float32(1e-3 * mesh.d_max)  # a region moved by a thousandth of the size
    assert "vertices moved" in signature_mismatch(sig, _moved(mesh, v))
    faces = mesh.faces.copy()
    faces[0] = faces[0][::-1]
    assert "other faces" in signature_mismatch(sig, Mesh(mesh.vertices, faces))
    fewer = Mesh(mesh.vertices[:-1], mesh.faces[(mesh.faces < mesh.n_vertices - 1).all(axis=1)])
    assert "vertices" in signature_mismatch(sig, fewer)
    assert "unreadable" in signature_mismatch("mesh-v1 1 2 3", mesh)


def test_older_records_of_the_exact_content_hash_are_still_accepted(mesh):
    """Catches sessions recorded before the signature (they stored content_hash) refused on the very mesh."""
    assert signature_mismatch(mesh.content_hash, mesh) is None
    other = _moved(mesh, np.nextafter(mesh.vertices, np.float32(np.inf)))
    assert "content hash" in signature_mismatch(other.content_hash, mesh)


def test_a_session_opens_on_the_mesh_rebuilt_with_rounding_but_not_on_another(mesh, tmp_path):
    """Catches a studio or --auto session refused on another machine's build of the same character,
    or one that opens on a reshaped mesh (its genomes would move other vertices)."""
    from evolution.errors import EvolutionError
    from evolution.session import Session

    with Session(tmp_path / "s", meta={"mesh": mesh.signature}):
        pass
    ulp = _moved(mesh, np.nextafter(mesh.vertices, np.float32(-np.inf)))
    with Session(tmp_path / "s", meta={"mesh": ulp.signature}):
        pass
    v = mesh.vertices.copy()
    v[: len(v) // 8] *= np.float32(1.01)
    with pytest.raises(EvolutionError, match="the session was made with mesh"):
        Session(tmp_path / "s", meta={"mesh": _moved(mesh, v).signature})
    with Session(tmp_path / "old", meta={"mesh": mesh.content_hash}):  # an older session's record
        pass
    with Session(tmp_path / "old", meta={"mesh": mesh.signature}):
        pass


def test_frog_log_header_accepts_its_mesh_and_the_older_form_and_refuses_others(tmp_path):
    """Catches a log check that accepts a log of other lines or another body, or refuses a log whose
    header is of the older exact-hash form but matches."""
    from rigs.frog.studio import _header, _old_mesh_lines, check_log
    from runtime.rig import load_rig

    rig = load_rig("frog")
    body = "session,id,op,parents,inputs,seed\n"
    good = tmp_path / "good.csv"
    good.write_text("".join(f"# {ln}\n" for ln in _header(rig).splitlines()) + body, encoding="utf-8")
    assert check_log(rig, good) is None
    old = tmp_path / "old.csv"
    old.write_text(f"# mesh+lines {_old_mesh_lines(rig)}\n" + body, encoding="utf-8")
    assert check_log(rig, old) is None
    old.write_text("# mesh+lines 0123456789abcdef\n" + body, encoding="utf-8")
    assert "another mesh or other lines" in check_log(rig, old)
    header = _header(rig).splitlines()
    assert header[2].startswith("lines ")
    lines = tmp_path / "lines.csv"
    lines.write_text(good.read_text(encoding="utf-8").replace(header[2], "lines 0123456789abcdef"), encoding="utf-8")
    assert "other Active Lines" in check_log(rig, lines)
    other = tmp_path / "other.csv"
    sig = rig.mesh.signature.split()
    sig[3] = "0123456789abcdef"
    other.write_text(good.read_text(encoding="utf-8").replace(rig.mesh.signature, " ".join(sig)), encoding="utf-8")
    assert "other faces" in check_log(rig, other)


def test_build_key_covers_sources_libraries_and_the_rig_folder(tmp_path, monkeypatch):
    """Catches a cache key that leaves a stale Frog after a change to evolution/, runtime/ or a
    library (it once hashed rigs/frog/* only)."""
    import importlib.metadata
    import importlib.resources

    import runtime.rig as rigmod

    listed = {f"{pkg}/{rel}" for pkg in rigmod.BUILD_PACKAGES
              for rel, _ in rigmod._package_files(importlib.resources.files(pkg))}
    for path in ("evolution/material.py", "evolution/products.py", "runtime/library.py", "runtime/mesh.py",
                 "devices/recording.py", "rigs/frog/body.py", "rigs/frog/sessions.csv", "rigs/frog/mapping.toml"):
        assert path in listed, path
    key = rigmod.build_key("frog")
    # a source edit: a package of our own whose module changes
    pkg = tmp_path / "fakepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(rigmod, "BUILD_PACKAGES", rigmod.BUILD_PACKAGES + ("fakepkg",))
    with_pkg = rigmod.build_key("frog")
    (pkg / "__init__.py").write_text("X = 2\n")
    assert rigmod.build_key("frog") != with_pkg != key
    # a library upgrade
    real = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "999" if name == "numpy" else real(name))
    assert rigmod.build_key("frog") not in (key, with_pkg)
