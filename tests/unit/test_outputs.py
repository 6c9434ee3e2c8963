"""Outputs by URL: every file output is written, closed, decoded back and compared.

Frames are a moving gradient with an alpha ramp, at 1280x720 and at a small odd
size. Lossy H.264 is compared by cell means; ProRes alpha within 1 LSB;
lossless codecs and PNG bit-exactly.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from runtime.outputs import OutputError, open_output, parse_output_url
from tests.helpers import need

av = pytest.importorskip("av")
Image = pytest.importorskip("PIL.Image")

SIZES = [(1280, 720), (37, 21)]


def gradient(width: int, height: int, i: int) -> np.ndarray:
    """Frame i: red ramps left→right and moves with i, green top→bottom, alpha ramps left→right."""
    x = np.arange(width, dtype=np.float32)[None, :] / max(width - 1, 1)
    y = np.arange(height, dtype=np.float32)[:, None] / max(height - 1, 1)
    f = np.empty((height, width, 4), np.uint8)
    f[..., 0] = np.clip(30 + 180 * x + 6 * i, 0, 255)
    f[..., 1] = np.clip(20 + 200 * y, 0, 255)
    f[..., 2] = 60 + 10 * (i % 8)
    f[..., 3] = np.rint(255 * x)
    return f


def decode(path: Path, fmt: str = "rgba"):
    """(frames as arrays, stream) of the first video stream; frames in presentation order."""
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        frames = [(fr.pts, fr.to_ndarray(format=fmt)) for fr in c.decode(stream)]
        info = dict(rate=stream.average_rate, time_base=stream.time_base, codec=stream.codec_context.name,
                    width=stream.codec_context.width, height=stream.codec_context.height)
    frames.sort(key=lambda p: p[0])
    return [a for _, a in frames], [p for p, _ in frames], info


def cell_means(img: np.ndarray, cells: int = 4) -> np.ndarray:
    h, w = img.shape[:2]
    rows = np.array_split(np.arange(h), min(cells, h))
    cols = np.array_split(np.arange(w), min(cells, w))
    return np.array([[img[r[0]:r[-1] + 1, c[0]:c[-1] + 1].reshape(-1, img.shape[2]).mean(0) for c in cols]
                     for r in rows])


def write_all(url: str, width: int, height: int, n: int, fps=30, alpha=True, **kw) -> tuple[list[Path], list]:
    frames = [gradient(width, height, i) for i in range(n)]
    with open_output(url, width=width, height=height, fps=fps, alpha=alpha, **kw) as out:
        for f in frames:
            assert out.write(f)
    files = out.close()
    assert out.frames == n and out.dropped == 0
    for p in files:
        assert not Path(str(p) + ".partial").exists()
    assert not list(files[0].parent.glob("*.partial")) if files else True
    return files, frames


def premultiplied(f: np.ndarray) -> np.ndarray:
    return np.rint(f[..., :3].astype(np.float64) * f[..., 3:4] / 255).astype(np.uint8)


# -- video:// -----------------------------------------------------------

@pytest.mark.parametrize("width,height", SIZES)
def test_video_h264_round_trip(tmp_path, width, height):
    n = 12
    files, frames = write_all(f"video://{tmp_path}/sub/dir/take.mp4?preset=ultrafast", width, height, n, alpha=False)
    assert files == [tmp_path / "sub/dir/take.mp4"]
    got, pts, info = decode(files[0], "rgb24")
    assert info["codec"] == "h264" and info["rate"] == 30
    assert len(got) == n and pts == [round(i / (30 * info["time_base"])) for i in range(n)]
    ew, eh = width + width % 2, height + height % 2  # yuv420p: odd sizes padded by one
    assert got[0].shape == (eh, ew, 3)
    for want, have in zip(frames, got):
        have = have[:height, :width].astype(np.float64)
        # 4:2:0 chroma on a 37x21 frame costs more than on 720p: 3 levels of mean, 6 per cell
        assert np.abs(have.reshape(-1, 3).mean(0) - want[..., :3].reshape(-1, 3).mean(0)).max() < 3.0
        assert np.abs(cell_means(have) - cell_means(want[..., :3].astype(np.float64))).max() < 6.0


def test_video_odd_pad_repeats_edge_and_odd_error(tmp_path):
    files, frames = write_all(f"video://{tmp_path}/o.mkv?crf=0&preset=ultrafast", 9, 7, 2, alpha=False)
    got, _, info = decode(files[0], "rgb24")
    assert (info["width"], info["height"]) == (10, 8)
    assert np.abs(got[0][:, 9].astype(int) - got[0][:, 8]).max() <= 3  # padded column repeats the edge
    with pytest.raises(ValueError, match=r"even width and height, got 9x7.*\?odd=pad"):
        open_output(f"video://{tmp_path}/e.mp4?odd=error", width=9, height=7, fps=30)
    assert not (tmp_path / "e.mp4.partial").exists()


def test_video_alpha_composites_over_black(tmp_path):
    files, frames = write_all(f"video://{tmp_path}/a.mp4?crf=10", 64, 32, 3, alpha=True)
    got, _, _ = decode(files[0], "rgb24")
    assert np.abs(cell_means(got[1].astype(float)) - cell_means(premultiplied(frames[1]).astype(float))).max() < 4


def test_video_ntsc_rate_and_overwrite(tmp_path):
    target = tmp_path / "n.mov"
    target.write_bytes(b"old")
    files, _ = write_all(f"video://{target}", 32, 16, 4, fps=29.97, alpha=False)
    _, pts, info = decode(files[0], "rgb24")
    assert info["rate"] == Fraction(30000, 1001)
    assert pts == [round(i * Fraction(1001, 30000) / info["time_base"]) for i in range(4)]
    assert target.stat().st_size > 3


def test_video_abort_on_exception_leaves_only_partial(tmp_path):
    with pytest.raises(RuntimeError, match="render crashed"):
        with open_output(f"video://{tmp_path}/c.mp4", width=32, height=16, fps=30) as out:
            out.write(gradient(32, 16, 0))
            raise RuntimeError("render crashed")
    assert not (tmp_path / "c.mp4").exists()
    assert (tmp_path / "c.mp4.partial").exists()
    assert out.close() == []


def test_keyboard_interrupt_finishes_the_take(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with open_output(f"video://{tmp_path}/k.mp4", width=32, height=16, fps=30) as out:
            out.write(gradient(32, 16, 0))
            raise KeyboardInterrupt
    assert (tmp_path / "k.mp4").exists() and not (tmp_path / "k.mp4.partial").exists()
    assert len(decode(tmp_path / "k.mp4")[0]) == 1


# -- keyfill:// ---------------------------------------------------------

@pytest.mark.parametrize("width,height", SIZES)
def test_keyfill_prores_4444_carries_alpha(tmp_path, width, height):
    n = 4
    files, frames = write_all(f"keyfill://{tmp_path}/k.mov", width, height, n)
    assert files == [tmp_path / "k.mov"]
    got, pts, info = decode(files[0], "rgba")
    assert info["codec"] == "prores" and info["rate"] == 30 and len(got) == n
    assert (info["width"], info["height"]) == (width, height)  # 4:4:4 takes odd sizes as they are
    for want, have in zip(frames, got):
        assert np.abs(have[..., 3].astype(int) - want[..., 3]).max() <= 1  # alpha within 1 LSB
        assert np.abs(cell_means(have[..., :3].astype(float)) - cell_means(want[..., :3].astype(float))).max() < 1.5
    with av.open(str(files[0])) as c:  # the stored alpha is exact: 8-bit alpha back by correct rounding
        assert c.streams.video[0].codec_context.codec_tag == "ap4h"
        fr = next(c.decode(video=0))
        assert fr.format.name == "yuva444p12le"
        plane = fr.planes[3]
        a12 = np.frombuffer(plane, np.uint16).reshape(plane.height, -1)[:, :plane.width]
        np.testing.assert_array_equal(np.rint(a12.astype(np.int64) * 255 / 4095), frames[0][..., 3])


@pytest.mark.parametrize("codec", ["qtrle", "png"])
def test_keyfill_lossless_alpha_codecs_are_exact(tmp_path, codec):
    files, frames = write_all(f"keyfill://{tmp_path}/l.mov?codec={codec}", 37, 21, 3)
    got, _, info = decode(files[0], "rgba")
    assert info["codec"] == codec and len(got) == 3
    for want, have in zip(frames, got):
        np.testing.assert_array_equal(have, want)


@pytest.mark.parametrize("width,height", SIZES)
def test_keyfill_pair_prores_key_luma_is_alpha(tmp_path, width, height):
    n = 3
    files, frames = write_all(f"keyfill://{tmp_path}/show.mov?mode=pair", width, height, n)
    assert files == [tmp_path / "show.mov", tmp_path / "show_A.mov"]
    # rgb48le: swscale's 10-bit -> rgb24 path reads about 2 levels dark (the Y' samples are exact)
    fill, _, finfo = decode(files[0], "rgb48le")
    fill = [f / 257.0 for f in fill]
    key, kinfo = prores_key_luma(files[1])
    assert len(fill) == len(key) == n and finfo["rate"] == kinfo["rate"] == 30
    assert fill[0].shape[:2] == (height, width + width % 2)  # 4:2:2 pads an odd width
    for want, f, k in zip(frames, fill, key):
        # luma = alpha: Y' = 64 + 876·a/255 exactly (10-bit limited range), Cb = Cr = 512
        assert np.abs(k["y"][:, :width] - (64 + want[..., 3].astype(float) * 876 / 255)).max() <= 0.5
        assert (k["c"] == 512).all()
        assert np.abs(cell_means(f[:, :width].astype(float)) - cell_means(want[..., :3].astype(float))).max() < 1.5


def prores_key_luma(path: Path):
    """Raw Y' and chroma samples of a yuv422p10le key file (no swscale rounding in between)."""
    out = []
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        info = dict(rate=stream.average_rate)
        for fr in c.decode(stream):
            assert fr.format.name == "yuv422p10le"
            planes = [np.frombuffer(p, np.uint16).reshape(p.height, -1)[:, :p.width] for p in fr.planes]
            out.append(dict(y=planes[0].astype(int), c=np.stack(planes[1:])))
    return out, info


@pytest.mark.parametrize("codec", ["qtrle", "png"])
def test_keyfill_pair_lossless_and_premultiplied_fill(tmp_path, codec):
    files, frames = write_all(f"keyfill://{tmp_path}/p.mov?mode=pair&codec={codec}&fill=premultiplied", 37, 21, 2)
    fill, _, _ = decode(files[0], "rgb24")
    key, _, _ = decode(files[1], "gray")
    for want, f, k in zip(frames, fill, key):
        np.testing.assert_array_equal(k, want[..., 3])
        np.testing.assert_array_equal(f, premultiplied(want))


def test_keyfill_pair_odd_error(tmp_path):
    with pytest.raises(ValueError, match=r"ProRes 422 needs an even width, got 37"):
        open_output(f"keyfill://{tmp_path}/x.mov?mode=pair&odd=error", width=37, height=21, fps=30)


# -- png:// -------------------------------------------------------------

@pytest.mark.parametrize("width,height", SIZES)
def test_png_frames_bit_exact(tmp_path, width, height):
    files, frames = write_all(f"png://{tmp_path}/frames/", width, height, 3, alpha=True)
    assert [p.name for p in files] == ["frame_000000.png", "frame_000001.png", "frame_000002.png"]
    for want, p in zip(frames, files):
        with Image.open(p) as im:
            assert im.mode == "RGBA"
            np.testing.assert_array_equal(np.asarray(im), want)


def test_png_rgb_every_and_stale_frames_removed(tmp_path):
    d = tmp_path / "seq"
    d.mkdir()
    (d / "frame_000099.png").write_bytes(b"stale")
    (d / "notes.txt").write_text("mine")
    files, frames = write_all(f"png://{d}?every=2&compress=9", 16, 8, 5, alpha=False)
    assert [p.name for p in files] == ["frame_000000.png", "frame_000002.png", "frame_000004.png"]
    assert sorted(p.name for p in d.iterdir()) == [p.name for p in files] + ["notes.txt"]
    with Image.open(files[1]) as im:
        assert im.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(im), frames[2][..., :3])


def test_png_dir_that_is_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is not a directory"):
        open_output(f"png://{tmp_path}/f", width=4, height=4, fps=30)


# -- null:// and the interface -------------------------------------------

def test_null_counts_and_close_is_idempotent():
    out = open_output("null://", width=8, height=4, fps=60)
    for i in range(5):
        assert out.write(np.zeros((4, 8, 4), np.uint8))
    assert out.frames == 5
    assert out.close() == [] and out.close() == []
    with pytest.raises(OutputError, match="write\\(\\) after close\\(\\)"):
        out.write(np.zeros((4, 8, 4), np.uint8))


def test_close_twice_returns_the_same_files(tmp_path):
    out = open_output(f"video://{tmp_path}/t.mp4", width=16, height=16, fps=30)
    out.write(gradient(16, 16, 0))
    first = out.close()
    assert first == [tmp_path / "t.mp4"] and out.close() == first


@pytest.mark.parametrize("frame,shown", [
    (np.zeros((4, 8, 3), np.uint8), r"\(4, 8, 3\) uint8"),
    (np.zeros((8, 4, 4), np.uint8), r"\(8, 4, 4\) uint8"),
    (np.zeros((4, 8, 4), np.float32), r"\(4, 8, 4\) float32"),
    ([[0]], r"numpy array of shape"),
])
@pytest.mark.parametrize("url", ["null://", "video://{tmp}/b.mp4", "png://{tmp}/b/"])
def test_bad_frame_names_expected_shape(tmp_path, url, frame, shown):
    out = open_output(url.format(tmp=tmp_path), width=8, height=4, fps=30)
    with pytest.raises(ValueError, match=shown) as info:
        out.write(frame)
    assert "(4, 8, 4) uint8 RGBA" in str(info.value)
    out.close()


@pytest.mark.parametrize("kw,message", [
    (dict(width=0, height=4, fps=30), "width must be an integer 1..16384, got 0"),
    (dict(width=4, height=2.5, fps=30), "height must be an integer 1..16384, got 2.5"),
    (dict(width=4, height=4, fps=0), r"fps must be in \(0, 1000\], got 0"),
    (dict(width=4, height=4, fps=float("nan")), "fps must be a positive number"),
])
def test_bad_size_or_rate(kw, message):
    with pytest.raises(ValueError, match=message):
        open_output("null://", **kw)


def test_window_is_parsed_but_not_opened():
    spec = parse_output_url("window://?title=Frog%20live&vsync=0&fullscreen=yes")
    assert spec.kind == "window" and spec.path is None
    assert dict(spec.options) == {"title": "Frog live", "vsync": False, "fullscreen": True}
    assert dict(parse_output_url("window://").options) == {"title": "Mimesys", "vsync": True, "fullscreen": False}
    with pytest.raises(ValueError, match="the renderer opens windows"):
        open_output("window://", width=8, height=8, fps=30)


def test_premultiply_is_exact_for_every_colour_and_alpha():
    from runtime.outputs.pixels import premultiplied_rgba

    a, c = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    f = np.stack([c, 255 - c, c, a], axis=-1).astype(np.uint8)
    got = premultiplied_rgba(f)
    np.testing.assert_array_equal(got[..., 3], a)
    np.testing.assert_array_equal(got[..., 0], np.rint(c * a / 255))
    np.testing.assert_array_equal(got[..., 1], np.rint((255 - c) * a / 255))
    np.testing.assert_array_equal(premultiplied_rgba(f[:, ::2]), premultiplied_rgba(np.ascontiguousarray(f[:, ::2])))


def test_views_are_copied_so_the_renderer_may_reuse_its_buffer(tmp_path):
    """A GL readback is bottom-up; a flipped view goes in as is, and the buffer is reused."""
    buf = gradient(16, 8, 0)[::-1]  # non-contiguous view
    want = buf.copy()
    out = open_output(f"png://{tmp_path}/v/", width=16, height=8, fps=30, alpha=True)
    out.write(buf)
    buf[...] = 0  # the renderer overwrites its buffer for the next frame
    (path,) = out.close()
    with Image.open(path) as im:
        np.testing.assert_array_equal(np.asarray(im), want)


def test_open_output_takes_a_parsed_spec(tmp_path):
    spec = parse_output_url(f"keyfill://{tmp_path}/s.mov?codec=png")
    files, frames = write_all(spec, 8, 6, 2)
    got, _, _ = decode(files[0])
    np.testing.assert_array_equal(got[1], frames[1])


def test_video_hevc(tmp_path):
    need("libx265" in av.codecs_available, "FFmpeg built without libx265 (PyAV's wheels have it)")
    files, frames = write_all(f"video://{tmp_path}/h.mp4?codec=hevc&preset=ultrafast", 64, 32, 3, alpha=False)
    got, _, info = decode(files[0], "rgb24")
    assert info["codec"] == "hevc" and len(got) == 3
    assert np.abs(cell_means(got[2].astype(float)) - cell_means(frames[2][..., :3].astype(float))).max() < 6


def test_importing_outputs_loads_no_codec_library():
    import subprocess
    import sys

    code = ("import sys, runtime.outputs as o; o.parse_output_url('video://x.mp4');"
            "o.open_output('null://', width=2, height=2, fps=30).close();"
            "print(sorted(m for m in ('av', 'PIL') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.stdout.strip() == "[]"
