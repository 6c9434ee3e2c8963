"""The top-level handler of `runtime.cli.main`: which exceptions become one line and exit 2,
and which stay tracebacks (bugs)."""

from __future__ import annotations

import errno

import pytest

import runtime.cli as cli_module
from devices.errors import DeviceError, ProtocolError
from evolution.errors import EvolutionError
from runtime.errors import LibraryError, MimesysError


def _failing(monkeypatch, exc: BaseException):
    import devices.cli

    def boom(args):
        raise exc

    monkeypatch.setattr(devices.cli, "cmd_devices", boom)


@pytest.mark.parametrize("exc, words", [
    (MimesysError("x.glb: broken"), "x.glb: broken"),
    (LibraryError("lib.glb: accessor out of bounds"), "lib.glb: accessor out of bounds"),
    (EvolutionError("s.sqlite: damaged"), "s.sqlite: damaged"),
    (DeviceError("take t.mcap: bad chunk"), "take t.mcap: bad chunk"),
    (ProtocolError("bad frame"), "bad frame"),
    (ValueError("osc://x: unknown option 'y'"), "unknown option"),
    (FileNotFoundError(errno.ENOENT, "No such file or directory", "/a/b.csv"), "/a/b.csv: No such file or directory"),
    (OSError(errno.ENOSPC, "No space left on device", "/mnt/x.npz"), "/mnt/x.npz: No space left on device"),
    (OSError(errno.ENOSPC, "No space left on device"), "No space left on device"),
    (PermissionError(errno.EACCES, "Permission denied", "/a", None, "/b"), "/a -> /b: Permission denied"),
    (MemoryError(), "out of memory"),
])
def test_known_families_are_one_line_and_exit_2(monkeypatch, capsys, exc, words):
    _failing(monkeypatch, exc)
    assert cli_module.main(["devices"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mimesys devices: error: ") and words in err, err


def test_multiline_messages_become_one_line(monkeypatch, capsys):
    _failing(monkeypatch, MimesysError("first line\n  second line"))
    assert cli_module.main(["devices"]) == 2
    err = capsys.readouterr().err
    assert err == "mimesys devices: error: first line; second line\n"


def test_the_subcommand_is_named_in_full(monkeypatch, capsys, tmp_path):
    missing = tmp_path / "missing.mcap"
    assert cli_module.main(["take", "info", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mimesys take info: error: ") and str(missing) in err, err


@pytest.mark.parametrize("exc", [KeyError("a bug"), TypeError("a bug"), AttributeError("a bug"),
                                 RecursionError("maximum recursion depth exceeded"), ZeroDivisionError("a bug"),
                                 IndexError("a bug"), AssertionError("a bug")])
def test_bugs_keep_their_traceback(monkeypatch, exc):
    """Catches a blanket `except Exception` in main(): an exception outside the known families is a
    bug (a reader that forgot a check) and must propagate to the interpreter's traceback, exit 1.
    RecursionError is one of them: every parser bounds its depth, so one that escapes is a bug."""
    _failing(monkeypatch, exc)
    with pytest.raises(type(exc)):
        cli_module.main(["devices"])


def test_debug_environment_shows_the_traceback_of_a_known_error(monkeypatch):
    monkeypatch.setenv("MIMESYS_TRACEBACK", "1")
    _failing(monkeypatch, LibraryError("lib.glb: broken"))
    with pytest.raises(LibraryError):
        cli_module.main(["devices"])
