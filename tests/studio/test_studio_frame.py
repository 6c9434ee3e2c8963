"""What the studio's UI frame saves must not change what it shows: the window backgrounds drawn as
the clear colour (``backdrop``) give ImGui's own pixels, and the view's overlay projected once per
motion, weight, camera and locks is where the camera and the weight put it now."""

from __future__ import annotations

import json
import types
from collections import OrderedDict

import numpy as np
import pytest
from PIL import Image

from evolution.session import Session
from runtime.render import Camera
from runtime.rig import load_rig
from tests.studio.scripted import run_studio


def _style_colours():
    """(WindowBg, TitleBg, TitleBgActive) RGBA float64 of the theme the studio's runner applies."""
    from imgui_bundle import hello_imgui, imgui

    ctx = imgui.create_context()
    try:
        hello_imgui.apply_theme(hello_imgui.RunnerParams().imgui_window_params.tweaked_theme.theme)
        style = imgui.get_style()
        return [np.array(list(style.color_(c)), np.float64)
                for c in (imgui.Col_.window_bg, imgui.Col_.title_bg, imgui.Col_.title_bg_active)]
    finally:
        imgui.destroy_context(ctx)


def _over_black(rgba: np.ndarray) -> np.ndarray:
    """RGB 0..255 float64 of a colour blended over (0, 0, 0): the equation, not the rasterizer."""
    return 255.0 * rgba[:3] * rgba[3]


def test_the_clear_colour_is_the_window_background_blended_over_the_old_clear():
    """Catches: a clear colour that is the background's colour without its alpha (every window a shade
    lighter than ImGui draws it), or one that forgets the clear colour under it."""
    from evolution.studio.backdrop import composite

    rng = np.random.default_rng(3)
    for _ in range(200):
        rgba8 = rng.integers(0, 256, 4)
        clear = tuple(rng.integers(0, 256, 4) / 255.0) if rng.random() < 0.5 else (0.0, 0.0, 0.0, 0.0)
        packed = int(rgba8[0] | rgba8[1] << 8 | rgba8[2] << 16 | rgba8[3] << 24)  # ImGui's ABGR
        a = rgba8[3] / 255.0
        want = rgba8[:3] * a + 255.0 * np.asarray(clear[:3]) * (1.0 - a)
        got = 255.0 * np.asarray(composite(packed, clear))
        assert np.all(np.abs(got[:3] - want) <= 0.5 + 1e-9), (rgba8, clear, got, want)
        assert abs(got[3] - (rgba8[3] + 255.0 * clear[3] * (1.0 - a))) <= 1.0


@pytest.mark.gl
@pytest.mark.slow
def test_window_backgrounds_and_title_bars_show_imgui_s_own_colours(tmp_path, display, head_rig):
    """Catches: window backgrounds drawn twice (the clear colour and ImGui's quad: darker windows), the
    clear colour wrong, or the translucent title bars blended over the background instead of the clear
    colour they were drawn over."""
    out = run_studio(head_rig, tmp_path / "session", [{"frames": 2}], tmp_path / "shots", display)
    img = np.asarray(Image.open(out["shots"] / "final.png").convert("RGB")).astype(np.float64)
    bg, title, title_active = _style_colours()
    # empty space at the bottom of the four windows (left, grid column, its lower panel, view)
    h = img.shape[0]
    for x, y in ((160, h - 12), (935, 300), (640, h - 12), (1450, h - 12)):
        assert np.all(np.abs(img[y, x] - _over_black(bg)) <= 1.0), ((x, y), img[y, x], _over_black(bg))
    # a title bar's empty part (right of its name): the title colour over the old clear colour
    for x in (250, 800, 1500):
        pixel = img[6, x]
        assert min(np.abs(pixel - _over_black(c)).max() for c in (title, title_active)) <= 1.0, (x, pixel)


def test_the_overlay_follows_the_camera_the_weight_and_the_locks(tmp_path, head_rig):
    """Catches: the overlay's cache showing the main points and lines where an earlier camera, weight or
    set of locks put them (a stale key), so a click grabs nothing where the point is drawn."""
    from evolution.studio import viewport
    from evolution.studio.model import Studio, session_meta

    rig = load_rig(head_rig)
    mesh = rig.mesh
    with Session(tmp_path / "session", meta=session_meta(rig)) as session:
        studio = Studio(rig, session)
        studio.set_line("mouth")
        ident = studio.random()[0]
        motion, work = studio.motions([ident])[0], studio.work(ident)
        st = types.SimpleNamespace(studio=studio, overlays=OrderedDict())
        rect = (40.0, 30.0, 640.0, 480.0)
        cam = Camera(target=mesh.vertices.mean(0).astype(np.float64), distance=3.0 * mesh.d_max, yaw=10.0,
                     pitch=5.0, radius=0.5 * mesh.d_max)

        def expected(cam, w, vertices):
            at = mesh.vertices[vertices].astype(np.float64) + motion.dense(mesh.n_vertices, w)[vertices]
            m = cam.projection(rect[2] / rect[3]).astype(np.float64) @ cam.view().astype(np.float64)
            clip = np.c_[at, np.ones(len(at))] @ m.T
            ndc = clip[:, :2] / clip[:, 3:4]
            return np.c_[rect[0] + (ndc[:, 0] + 1) * 0.5 * rect[2], rect[1] + (1 - ndc[:, 1]) * 0.5 * rect[3]]

        def check(cam, w, locked):
            segments, points = viewport._overlay_of(st, cam, rect, motion, work, w)
            want = expected(cam, w, work.space.slots)
            got = np.array([q for _, q, _ in points])
            assert np.abs(got - want).max() < 1e-6 * rect[2], (got, want)
            assert [c for _, _, c in points] == [viewport.RED if k in locked else viewport.CYAN
                                                 for k in range(len(points))]
            line = work.lines[0]
            ends = expected(cam, w, line.vertices)
            starts = np.array([a for a, _, _, _ in segments[:len(line.vertices) - 1]])
            assert np.abs(starts - ends[:len(starts)]).max() < 1e-6 * rect[2]

        check(cam, 1.0, set())
        check(cam, 1.0, set())  # the same again: from the cache
        cam.orbit(25.0, -10.0)
        check(cam, 1.0, set())
        cam.target = cam.target + np.array([0.05, 0.0, 0.0]) * mesh.d_max
        check(cam, 1.0, set())
        check(cam, 0.5, set())
        studio.locks_of(work.key)[1] = True
        check(cam, 0.5, {1})


@pytest.mark.gl
@pytest.mark.slow
def test_bench_studio_times_the_studio_and_a_bare_frame_in_turn_in_one_window(display, head_rig, monkeypatch):
    """Catches: the bench's floor timed in another process under another load (the ratio swinging with the
    machine's load, not with the studio), bare frames counted as the studio's, or a ratio of other figures."""
    from evolution.studio import bench

    monkeypatch.setenv("DISPLAY", display)
    out = bench._ui(str(head_rig), "mouth", 1.5)
    assert out.get("ui_skipped") is None, out
    studio, bare = out["ui_frame_ms"], out["bare_imgui_frame_ms"]
    # blocks of BARE_BLOCK frames in turn, two of each block left out: about as many of each
    assert studio["n"] >= bench.BARE_BLOCK - 2 and bare["n"] >= bench.BARE_BLOCK - 2, out
    assert abs(studio["n"] - bare["n"]) <= bench.BARE_BLOCK, out
    assert out["ui_gui_ms"]["n"] == studio["n"]
    assert out["ui_ratio_to_bare"] == pytest.approx(studio["p50"] / bare["p50"], abs=0.01)
    window = out["bare_imgui_window_frame_ms"]
    assert window["n"] > 0 and out["ui_ratio_to_bare_window"] == pytest.approx(studio["p50"] / window["p50"], abs=0.01)


@pytest.mark.gl
@pytest.mark.slow
def test_pictures_copied_into_the_window_are_the_pixels_imgui_draws_of_them(tmp_path, display, head_rig, monkeypatch):
    """The thumbnails and the 3D view are copied into the window's framebuffer (`pictures`), scissored,
    before ImGui draws over them; the reference is ImGui's own textured quads (``MIMESYS_STUDIO_BLIT=0``)
    in the same scripted session: every pixel of the nine tiles and of the view — one picture, then two
    side by side (compare), the overlay drawn over them, then in a smaller window where the view's window
    cuts its pictures — is the same. Catches: a copy a row off or turned over, the wrong texture in a tile,
    an overlay hidden under its picture, a picture not where the layout says it is, a copy placed by the
    window's first size or drawn past its window's edge."""
    events = [{"click": "op.random"}, {"settle": 60}, {"key": "end"}, {"screenshot": "grid.png"},
              {"click": "compare.rest"}, {"frames": 3}, {"screenshot": "compare.png"},
              # a smaller window: the windows laid out again, the view's pictures cut at its window's edge
              {"resize": [1360, 760]}, {"frames": 3}, {"screenshot": "resized.png"}]
    shots = {}
    for blit in ("1", "0"):
        monkeypatch.setenv("MIMESYS_STUDIO_BLIT", blit)
        out = run_studio(head_rig, tmp_path / f"session{blit}", events, tmp_path / f"shots{blit}", display)
        shots[blit] = out["shots"]
    for name in ("grid.png", "compare.png", "resized.png"):
        got, want = (np.asarray(Image.open(shots[b] / name).convert("RGB")).astype(int) for b in ("1", "0"))
        widgets = json.loads((shots["1"] / (name[:-4] + ".layout.json")).read_text())["widgets"]
        assert widgets == json.loads((shots["0"] / (name[:-4] + ".layout.json")).read_text())["widgets"]
        window = json.loads((shots["1"] / (name[:-4] + ".layout.json")).read_text())["window"]
        assert list(got.shape[1::-1]) == window == ([1360, 760] if name == "resized.png" else [1600, 900])
        rects = [widgets[f"grid.{c}"] for c in range(9)] + [widgets["view"]]
        for x0, y0, x1, y1 in rects:
            a = got[int(y0):int(y1), int(x0):int(x1)]
            b = want[int(y0):int(y1), int(x0):int(x1)]
            assert a.size and len(np.unique(a.reshape(-1, 3), axis=0)) > 50  # a picture, not a blank tile
            assert np.array_equal(a, b), (name, (x0, y0, x1, y1), int(np.abs(a - b).max()), int((a != b).any(-1).sum()))


def test_the_window_is_not_multisampled_unless_asked(monkeypatch):
    """hello_imgui multisamples its window 8x unless told otherwise; the studio tells it 0 (what the bench
    and the UI frame times assume), or MIMESYS_STUDIO_MSAA's samples, and refuses a value that is not one."""
    from evolution.errors import EvolutionError
    from evolution.studio.app import ui_samples

    monkeypatch.delenv("MIMESYS_STUDIO_MSAA", raising=False)
    assert ui_samples() == 0
    monkeypatch.setenv("MIMESYS_STUDIO_MSAA", "4")
    assert ui_samples() == 4
    for bad in ("lots", "-2"):
        monkeypatch.setenv("MIMESYS_STUDIO_MSAA", bad)
        with pytest.raises(EvolutionError, match="MIMESYS_STUDIO_MSAA"):
            ui_samples()
