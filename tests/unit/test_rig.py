"""Rig directories: parsing, containment, and bundled names."""

import pytest

from runtime.errors import RigError
from runtime.rig import load_rig, resolve_rig


def test_a_stray_folder_does_not_hide_a_bundled_rig(tmp_path, monkeypatch):
    (tmp_path / "frog").mkdir()  # e.g. someone's renders, no rig.toml
    monkeypatch.chdir(tmp_path)
    assert (resolve_rig("frog") / "rig.toml").is_file()
    assert resolve_rig("frog").parent != tmp_path


@pytest.mark.parametrize(
    "toml, message",
    [
        ('library = "l.glb"\n', "'mesh' is required"),
        ('mesh = "../../etc/passwd"\n', "escapes the rig directory"),
        ('mesh = "m.obj"\n[material]\nstiffness = 1\n', "unknown [material] key 'stiffness'"),
        ('mesh = "m.obj"\n[material]\nsamples = 0\n', "samples must be >= 1"),
        ('mesh = "m.obj"\n[lines.brow]\nanchors = [1]\n', "needs at least 2 anchors"),
        ('mesh = "m.obj"\n[lines.brow]\nanchors = ["a", 2]\n', "anchors must be a list of vertex ids"),
        ('mesh = "m.obj"\nsymmetry = { axis = "w" }\n', "symmetry must be"),
        ('mesh = = 1\n', "not valid TOML"),
        ('mesh = "m.obj"\ncloseup = "mouth"\n', "closeup must be a list of line names"),
        ('mesh = "m.obj"\ncloseup = ["mouth"]\n[lines.lip]\nanchors = [1, 2]\n',
         "closeup names lines the rig does not have: ['mouth']"),
    ],
)
def test_bad_rig_toml_names_the_problem(tmp_path, toml, message):
    (tmp_path / "rig.toml").write_text(toml)
    with pytest.raises(RigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_rig(tmp_path)


def test_defaults_and_lines(tmp_path):
    (tmp_path / "rig.toml").write_text(
        'mesh = "m.obj"\nsymmetry = { axis = "x" }\n[material]\nelasticity = 0.2\n'
        '[lines.lip]\nanchors = [3, 9, 4]\nclosed = true\n'
    )
    rig = load_rig(tmp_path)
    assert rig.material == {"elasticity": 0.2, "mu": 2.0, "inner": 0.5, "samples": 4}
    assert rig.lines["lip"].anchors == [3, 9, 4] and rig.lines["lip"].closed
    assert rig.symmetry == {"axis": "x", "center": 0.0}
    assert rig.name == tmp_path.name


def test_old_builds_of_a_bundled_rig_are_pruned_and_others_kept(tmp_path):
    """Each upgrade builds the Frog again (~64 MB): builds unused for a day and half-made ones whose
    process is gone are removed when a new one is made; the new one, recent ones, builds in progress
    and anything else in the folder stay."""
    import os
    import subprocess
    import sys

    from runtime.rig import STALE_BUILD_S, prune_builds

    now = 1_000_000_000.0
    keep = tmp_path / "frog-aaaaaaaaaaaa"
    old = tmp_path / "frog-bbbbbbbbbbbb"
    recent = tmp_path / "frog-cccccccccccc"
    other_rig = tmp_path / "toad-dddddddddddd"
    stray = tmp_path / "frog-notes"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()  # a pid that has exited
    half_dead = tmp_path / f"frog-eeeeeeeeeeee.tmp{dead}"
    half_live = tmp_path / f"frog-ffffffffffff.tmp{os.getpid()}"
    for d in (keep, old, recent, other_rig, stray, half_dead, half_live):
        d.mkdir()
        (d / "rig.toml").write_text("")
    for d in (old, other_rig, stray, half_live):
        os.utime(d, (now - STALE_BUILD_S - 10, now - STALE_BUILD_S - 10))
    os.utime(recent, (now - STALE_BUILD_S + 10, now - STALE_BUILD_S + 10))
    removed = prune_builds("frog", keep, now=now)
    assert sorted(removed) == sorted([old, half_dead])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in (keep, recent, other_rig, stray, half_live))


def test_two_processes_starting_at_once_build_a_bundled_rig_once(tmp_path, monkeypatch):
    """Catches two shows (or two test workers) started together on a fresh install each building the Frog
    (the build takes a core for most of a minute): the second waits on the first's build lock, then finds
    the build made and uses it. A builder that blocks until the second one is at the lock proves the order."""
    import fcntl
    import importlib
    import threading

    import runtime.rig as rig_mod

    monkeypatch.setattr(rig_mod, "cache_dir", lambda: tmp_path)
    monkeypatch.setattr(rig_mod, "build_key", lambda name: "ab" * 32)
    monkeypatch.delitem(rig_mod._BUILD_KEYS, "fakerig", raising=False)
    inside, at_lock, builds = threading.Event(), threading.Event(), []
    real_flock, real_import = fcntl.flock, importlib.import_module

    def flock(fh, op):
        if op == fcntl.LOCK_EX and inside.is_set():
            at_lock.set()  # the second builder is about to wait for the first
        return real_flock(fh, op)

    class Builder:
        @staticmethod
        def build(out):
            builds.append(out)
            inside.set()
            assert at_lock.wait(60), "the second process never came to the lock"
            (out / "rig.toml").write_text('mesh = "m.obj"\n')

    monkeypatch.setattr(fcntl, "flock", flock)
    monkeypatch.setattr(rig_mod.importlib, "import_module",
                        lambda name, *a: Builder if name == "rigs.fakerig.build" else real_import(name, *a))
    got = []
    first = threading.Thread(target=lambda: got.append(rig_mod._build_bundled("fakerig")))
    first.start()
    assert inside.wait(60)
    second = threading.Thread(target=lambda: got.append(rig_mod._build_bundled("fakerig")))
    second.start()
    first.join(60), second.join(60)
    assert len(builds) == 1, builds  # built once
    assert got == [tmp_path / "rigs" / f"fakerig-{'ab' * 6}"] * 2 and (got[0] / "rig.toml").is_file()
    assert not [p for p in (tmp_path / "rigs").iterdir() if ".tmp" in p.name]  # no half-made build left


def test_rig_path_prints_the_directory(tmp_path, capsys):
    from runtime.cli import main

    (tmp_path / "rig.toml").write_text('mesh = "m.obj"\n')
    assert main(["rig", "path", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path)
