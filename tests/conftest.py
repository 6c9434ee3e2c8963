"""Shared fixtures: `gl_ctx` (a headless EGL context) and `display` (an X server for window tests).

Each says what is missing through `tests.helpers.missing`: a skip on a developer's run, a
failure in CI (``CI=true``), where ./dev test has installed everything."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess

import pytest

from tests.helpers import in_ci, missing

try:  # fuzzing explores new inputs on developers' runs; CI replays a fixed set, so a
    # landing never fails on an input nobody saw (put new finds in byte-literal tests)
    from hypothesis import settings as _hsettings

    _hsettings.register_profile("ci", derandomize=True, print_blob=True)
    if in_ci():
        _hsettings.load_profile("ci")
except ImportError:  # pragma: no cover
    pass

if in_ci():  # CI installs every extra: a missing optional library there is a failure, not a skip
    _importorskip = pytest.importorskip

    def _required_in_ci(modname, *args, **kwargs):
        try:
            return _importorskip(modname, *args, **kwargs)
        except pytest.skip.Exception as exc:
            pytest.fail(f"{modname} is missing in CI (./dev test installs mimesys[all,test]): {exc}",
                        pytrace=False)

    pytest.importorskip = _required_in_ci

# A suite started in the background by a non-interactive shell (`./dev test &`, nohup, some CI
# runners) inherits SIGINT ignored, and so does every child it starts: a `mimesys perform` then never
# sees the Ctrl-C a test sends it and runs until the test times out. A caught signal is reset to its
# default over exec, an ignored one is not, so catching it here gives every child a real Ctrl-C.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Under xdist (`./dev test` runs the suite on two workers, `--dist loadgroup`) each test file goes to one
# worker as a whole (its module fixtures made once, its tests in their order), and the files that send or
# receive NDI sources share one: NDI finds sources by name on the whole machine, and two shows each sending
# "frog" at once would each see the other's.
SAME_WORKER = {
    "ndi": ("tests/e2e/test_bench_latency_ndi.py", "tests/journeys/test_on_air_ndi.py",
            "tests/unit/test_outputs_ndi.py", "tests/unit/test_outputs_url.py"),
}


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config, items):
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    group_of = {path: name for name, paths in SAME_WORKER.items() for path in paths}
    for item in items:
        path = item.nodeid.split("::", 1)[0]
        item.add_marker(pytest.mark.xdist_group(group_of.get(path, path)))


os.environ.setdefault("MIMESYS_CACHE", os.path.join(os.path.dirname(__file__), "..", ".cache", "mimesys"))


@pytest.fixture(scope="session")
def gl_ctx():
    moderngl = pytest.importorskip("moderngl")
    try:
        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # pragma: no cover - depends on the machine
        missing(f"no headless GL context: {exc}")
    yield ctx
    ctx.release()


XVFB_SCREEN = "2400x1400x24"  # larger than any test window: the studio's pointer starts outside it


@pytest.fixture(scope="session")
def display():
    """An X display for window tests: $MIMESYS_TEST_DISPLAY, or one private Xvfb for the session (on a free
    display it picks itself, up before any test uses it: `runtime.render.xvfb`)."""
    if os.environ.get("MIMESYS_TEST_DISPLAY"):
        yield os.environ["MIMESYS_TEST_DISPLAY"]
        return
    if not shutil.which("Xvfb"):
        missing("Xvfb is not installed (./dev test installs it)")
    from runtime.render.xvfb import start_xvfb

    try:
        proc, name = start_xvfb(XVFB_SCREEN)
    except RuntimeError as exc:
        missing(str(exc))
    yield name
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
