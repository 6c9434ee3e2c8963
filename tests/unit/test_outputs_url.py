"""Output URL parsing: defaults, path resolution, and a message for every bad URL."""

from __future__ import annotations

import threading
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from runtime.outputs import Output, OutputError, open_output, parse_output_url
from runtime.outputs.base import frame_rate

FORMS = "expected one of png://DIR/, video://OUT.mp4, keyfill://OUT.mov, ndi://NAME, window://, preview://, null://"


def test_defaults_and_given():
    spec = parse_output_url("video:///tmp/x/take.mp4?crf=23")
    assert spec.kind == "video" and spec.path == Path("/tmp/x/take.mp4")
    assert dict(spec.options) == {"crf": 23, "preset": "veryfast", "codec": "h264", "odd": "pad",
                                  "vfr": False, "frag": None, "audio": True, "block": True, "queue": 8}
    assert spec.given == {"crf"}
    k = parse_output_url("keyfill://a.mov")
    assert (k.options["mode"], k.options["codec"], k.options["fill"]) == ("alpha", "prores", "straight")
    p = parse_output_url("png://frames/?every=5")
    assert p.options["every"] == 5 and p.options["compress"] == 1
    assert parse_output_url("null://").path is None and dict(parse_output_url("null://").options) == {}


def test_relative_paths_resolve_against_cwd_and_parents_are_created(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert parse_output_url("png://out/frames/").path == tmp_path / "out/frames"
    assert parse_output_url("video://my%20take.mp4").path == tmp_path / "my take.mp4"
    out = open_output("video://deep/er/t.mp4", width=16, height=16, fps=30)
    out.write(np.zeros((16, 16, 4), np.uint8))
    assert out.close() == [tmp_path / "deep/er/t.mp4"]


def test_scheme_is_case_insensitive_and_bools_take_words():
    assert parse_output_url("VIDEO://a.mp4").kind == "video"
    assert parse_output_url("png://d/?block=off").options["block"] is False
    assert parse_output_url("png://d/?block=Yes").options["block"] is True


@pytest.mark.parametrize("url,message", [
    ("vdeo://x.mp4", "unknown output scheme 'vdeo' in 'vdeo://x.mp4': " + FORMS),
    ("out.mp4", "output 'out.mp4' is not a URL: " + FORMS),
    ("", "output '' is not a URL: " + FORMS),
    ("osc://127.0.0.1:9000", "unknown output scheme 'osc'"),
    ("video://", "video:// needs a file in 'video://': expected video://OUT.mp4"),
    ("video://?crf=3", "video:// needs a file"),
    ("video://out/", "video:// needs a file, not the directory 'out/'"),
    ("video://x.avi", r"video:// file 'x.avi' in 'video://x.avi' has the wrong extension: "
                      r"expected video://OUT.mp4 \(.mp4, .mov, .mkv\)"),
    ("keyfill://x.mp4", r"has the wrong extension: expected keyfill://OUT.mov \(.mov\)"),
    ("png://", "png:// needs a directory in 'png://': expected png://DIR/"),
    ("null://x", "null:// takes no path, got 'x' in 'null://x': expected null://"),
    ("window://main", "window:// takes no path, got 'main'"),
    ("video://x.mp4?crff=20", "unknown option 'crff' in 'video://x.mp4\\?crff=20': "
                              "video:// takes crf, preset, codec, odd, vfr, frag, audio, block, queue"),
    ("null://?fps=3", "unknown option 'fps' in 'null://\\?fps=3': null:// takes no options"),
    ("png://d/?crf=2", "unknown option 'crf'.*png:// takes every, compress, vfr, block, queue"),
    ("keyfill://k.mov?alpha=1", "unknown option 'alpha'.*keyfill:// takes mode, codec, fill, odd, vfr, frag, audio, block, queue"),
    ("window://?size=3", "unknown option 'size'.*window:// takes title, vsync, fullscreen"),
    ("video://x.mp4?crf=abc", "bad value 'abc' for option 'crf' in 'video://x.mp4\\?crf=abc': expected an integer 0..51"),
    ("video://x.mp4?crf=52", "bad value '52' for option 'crf'.*expected an integer 0..51"),
    ("video://x.mp4?preset=turbo", "bad value 'turbo' for option 'preset'.*expected one of ultrafast\\|superfast"),
    ("video://x.mp4?codec=vp9", "bad value 'vp9' for option 'codec'.*expected one of h264\\|hevc"),
    ("video://x.mp4?odd=crop", "bad value 'crop' for option 'odd'.*expected one of pad\\|error"),
    ("keyfill://k.mov?mode=split", "bad value 'split' for option 'mode'.*expected one of alpha\\|pair"),
    ("keyfill://k.mov?codec=dnxhr", "bad value 'dnxhr' for option 'codec'.*expected one of prores\\|qtrle\\|png"),
    ("keyfill://k.mov?fill=shaped", "bad value 'shaped' for option 'fill'.*expected one of straight\\|premultiplied"),
    ("png://d/?every=0", "bad value '0' for option 'every'.*expected an integer >= 1"),
    ("png://d/?compress=10", "bad value '10' for option 'compress'.*expected an integer 0..9"),
    ("png://d/?queue=0", "bad value '0' for option 'queue'.*expected an integer 1..256"),
    ("png://d/?block=maybe", "bad value 'maybe' for option 'block'.*expected 1\\|0"),
    ("window://?vsync=2", "bad value '2' for option 'vsync'.*expected 1\\|0"),
    ("window://?fullscreen=", "bad value '' for option 'fullscreen'"),
    ("video://x.mp4?crf", "option 'crf' in 'video://x.mp4\\?crf' has no value: expected crf=<an integer 0..51>"),
    ("video://x.mp4?crf=1&crf=2", "option 'crf' given twice in"),
])
def test_bad_url_message(url, message):
    with pytest.raises(ValueError, match=message):
        parse_output_url(url)


def test_bad_url_is_also_refused_by_open_output(tmp_path):
    with pytest.raises(ValueError, match="unknown output scheme 'vdeo'"):
        open_output(f"vdeo://{tmp_path}/x.mp4", width=4, height=4, fps=30)
    assert list(tmp_path.iterdir()) == []


def test_non_string_url():
    with pytest.raises(ValueError, match="output URL must be a string, not int"):
        parse_output_url(3)


@pytest.mark.parametrize("fps,rate", [(30, Fraction(30)), (29.97, Fraction(30000, 1001)),
                                      (59.94, Fraction(60000, 1001)), (23.976, Fraction(24000, 1001)),
                                      (25.0, Fraction(25)), (Fraction(50, 2), Fraction(25)), (12.5, Fraction(25, 2))])
def test_frame_rate(fps, rate):
    assert frame_rate(fps) == rate


# -- queueing, dropping, errors on the worker ------------------------------

class GatedOutput(Output):
    """An output whose encoder waits for a gate: lets a test fill the queue deterministically."""

    def __init__(self, url, **kw):
        super().__init__(parse_output_url(url), width=4, height=2, fps=30, **kw)
        self.started, self.gate = threading.Event(), threading.Event()
        self.encoded: list[int] = []
        self.values: list[int] = []

    def _encode(self, frame, index):
        self.started.set()
        assert self.gate.wait(10)
        if frame[0, 0, 0] == 99:
            raise OSError("disk full")
        self.encoded.append(index)
        self.values.append(int(frame[0, 0, 0]))


def frame(value: int = 0) -> np.ndarray:
    return np.full((2, 4, 4), value, np.uint8)


def test_live_mode_repeats_the_last_picture_when_the_queue_is_full():
    """Catches: a full live queue that loses slots (the file runs short of the show) or that waits."""
    out = GatedOutput("png://unused/?queue=1&block=0")
    assert out.write(frame(1))          # taken by the worker, which now waits at the gate
    assert out.started.wait(10)
    assert out.write(frame(2))          # fills the queue (size 1)
    assert not out.write(frame(3))      # not taken: its slot repeats picture 2
    assert not out.write(frame(4))
    out.gate.set()
    out.close()
    assert (out.frames, out.dropped, out.repeated) == (2, 2, 2)
    assert out.encoded == [0, 1, 2, 3]  # one frame per slot, a later frame would be 4
    assert out.values == [1, 2, 2, 2]


def test_vfr_live_mode_drops_and_counts_when_the_queue_is_full():
    out = GatedOutput("png://unused/?queue=1&block=0&vfr=1")
    assert out.write(frame(1))
    assert out.started.wait(10)
    assert out.write(frame(2))
    assert not out.write(frame(3))      # dropped
    out.gate.set()
    out.close()
    assert (out.frames, out.dropped, out.repeated) == (2, 1, 1)
    assert out.encoded == [0, 1, 2]     # slots are time stamps; the last picture is written again at the
    assert out.values == [1, 2, 2]      # last slot handed in, so the file lasts to the show's end


def test_url_block_option_wins_over_the_callers_default():
    assert GatedOutput("png://unused/?block=1", block=False).block is True
    assert GatedOutput("png://unused/", block=False).block is False
    assert GatedOutput("png://unused/").block is True


def test_worker_error_surfaces_on_write_or_close_with_frame_index():
    out = GatedOutput("png://unused/")
    out.gate.set()
    out.write(frame(99))
    with pytest.raises(OutputError, match=r"png://unused/: writing frame 0 failed: disk full"):
        for _ in range(1000):  # the worker reports the error on a later call
            out.write(frame())
    with pytest.raises(OutputError, match="writing frame 0 failed"):
        out.close()
    with pytest.raises(OutputError, match=r"write\(\) after close\(\)"):
        out.write(frame())


def test_error_on_close_and_close_after_error():
    out = GatedOutput("png://unused/")
    out.gate.set()
    out.write(frame(99))
    with pytest.raises(OutputError, match="writing frame 0 failed: disk full"):
        out.close()
    assert out.close() == []


def test_final_name_appears_only_on_close(tmp_path):
    out = open_output(f"keyfill://{tmp_path}/k.mov?codec=qtrle", width=8, height=8, fps=30)
    for i in range(3):
        out.write(np.full((8, 8, 4), i, np.uint8))
    assert (tmp_path / "k.mov.partial").exists() and not (tmp_path / "k.mov").exists()
    out.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.mov"]


def test_unwritable_destination_is_an_output_error(tmp_path):
    (tmp_path / "f").write_text("a file, not a directory")
    with pytest.raises(OutputError, match="cannot open"):
        open_output(f"video://{tmp_path}/f/x.mp4", width=8, height=8, fps=30)
