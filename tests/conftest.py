"""Shared fixtures. GL tests take `gl_ctx`; it skips with the reason when no EGL context can be made."""

from __future__ import annotations

import os

import pytest

try:  # fuzzing explores new inputs on developers' runs; CI replays a fixed set, so a
    # landing never fails on an input nobody saw (put new finds in byte-literal tests)
    from hypothesis import settings as _hsettings

    _hsettings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        _hsettings.load_profile("ci")
except ImportError:  # pragma: no cover
    pass

if os.environ.get("CI"):  # CI installs every extra: a missing optional library there is a failure, not a skip
    _importorskip = pytest.importorskip

    def _required_in_ci(modname, *args, **kwargs):
        try:
            return _importorskip(modname, *args, **kwargs)
        except pytest.skip.Exception as exc:
            pytest.fail(f"{modname} is missing in CI (./dev test installs mimesys[all,test]): {exc}",
                        pytrace=False)

    pytest.importorskip = _required_in_ci

os.environ.setdefault("MIMESYS_CACHE", os.path.join(os.path.dirname(__file__), "..", ".cache", "mimesys"))


@pytest.fixture(scope="session")
def gl_ctx():
    moderngl = pytest.importorskip("moderngl")
    try:
        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"no headless GL context: {exc}")
    yield ctx
    ctx.release()
