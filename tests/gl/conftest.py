import pytest


@pytest.fixture(autouse=True)
def gl_error_free(request):
    """Every GL test starts and ends with no pending GL error (as moderngl-window's tests do)."""
    if "gl_ctx" not in request.fixturenames:
        yield
        return
    ctx = request.getfixturevalue("gl_ctx")
    assert ctx.error == "GL_NO_ERROR", "a GL error was pending before this test"
    yield
    assert ctx.error == "GL_NO_ERROR", "this test left a GL error"
