"""Frame outputs and the show's slots: one frame per slot (repeats), presentation times (vfr), the
timecode track, and a fragmented movie that a failing disk leaves readable. Files are read back with
PyAV (frames, packets, stream metadata) and the file system (PNG names and links)."""

from __future__ import annotations

import errno
import os
from fractions import Fraction

import numpy as np
import pytest

from runtime.outputs import FrameInfo, OutputError, open_output
from runtime.timecode import Timecode

av = pytest.importorskip("av")
pytest.importorskip("PIL.Image")

RATE = Fraction(30)
START = Timecode.parse("01:00:00:00", RATE)


def picture(value: int, w: int = 32, h: int = 16) -> np.ndarray:
    f = np.zeros((h, w, 4), np.uint8)
    f[..., 0] = value
    f[..., 1] = np.arange(w, dtype=np.uint8)[None, :] * 4
    f[..., 3] = 255
    return f


def write_slots(url: str, slots: list[int], *, end: int | None = None, w: int = 32, h: int = 16, **kw):
    """Pictures at `slots` (value 40·i for the i-th), then repeats up to `end` (exclusive); returns the output."""
    out = open_output(url, width=w, height=h, fps=RATE, alpha=True, **kw)
    for i, k in enumerate(slots):
        out.write(picture(40 * i + 20, w, h), FrameInfo.at(k, RATE, START))
    for k in range(slots[-1] + 1, end or slots[-1] + 1):
        out.write(None, FrameInfo.at(k, RATE, START, repeated=True))
    out.close()
    return out


def decoded(path):
    with av.open(str(path)) as c:
        vs = c.streams.video[0]
        frames = [(float(f.pts * vs.time_base), f.to_ndarray(format="rgba")) for f in c.decode(vs)]
        tc = [dict(s.metadata).get("timecode") for s in c.streams]
    return frames, tc


@pytest.mark.parametrize("url", ["video://{d}/v.mp4", "keyfill://{d}/k.mov", "keyfill://{d}/k.mov?codec=qtrle",
                                 "video://{d}/v.mov?frag=1", "keyfill://{d}/k.mov?frag=1"])
def test_a_gap_in_the_slots_is_filled_with_the_picture_before_it(tmp_path, url):
    """Catches: a movie that numbers the pictures it got (a dropped slot shifts everything after it
    earlier), a repeat that shows the wrong picture, or no timecode track."""
    out = write_slots(url.format(d=tmp_path), [0, 1, 4, 5], end=8)
    frames, tc = decoded(out.files[0])
    assert [round(t * 30, 6) for t, _ in frames] == list(range(8))
    reds = [int(np.median(f[..., 0])) for _, f in frames]
    assert [round((r - 20) / 40) for r in reds] == [0, 1, 1, 1, 2, 3, 3, 3], reds  # pictures 20, 60, 100, 140
    assert set(tc) == {"01:00:00:00"} and len(tc) == 2  # the video and its tmcd track
    assert (out.frames, out.repeated, out.slots) == (4, 4, 8)


def test_prores_repeats_are_the_pictures_own_packets(tmp_path):
    """Catches: repeats encoded again (ProRes costs ~10 ms a frame: a show that drops slots because the
    machine is busy would then spend more on repeats) or muxed out of order behind the frame threads."""
    out = write_slots(f"keyfill://{tmp_path}/k.mov", [0, 3], end=6, w=64, h=32)
    with av.open(str(out.files[0])) as c:
        packets = [bytes(p) for p in c.demux(c.streams.video[0]) if p.size]
    assert len(packets) == 6
    assert packets[1] == packets[2] == packets[0] and packets[4] == packets[5] == packets[3] != packets[0]
    assert (out._writers[0].encoded, out._writers[0].written) == (2, 6)  # two pictures encoded, six frames


def test_vfr_stamps_each_picture_with_its_slots_time(tmp_path):
    """Catches: ?vfr=1 writing repeats anyway, or pictures at their count instead of their slot's time,
    or a file that ends at its last picture instead of the show's last slot."""
    out = write_slots(f"video://{tmp_path}/v.mp4?vfr=1", [0, 1, 4], end=7)
    frames, tc = decoded(out.files[0])
    assert [round(t * 30, 6) for t, _ in frames] == [0, 1, 4, 6]  # the last picture again at the last slot
    assert tc[0] == "01:00:00:00"


def test_png_slots_are_file_names_and_repeats_are_links(tmp_path):
    """Catches: an image sequence numbered by picture (a gap in the show closes up) or repeats that
    encode the picture again."""
    out = write_slots(f"png://{tmp_path}/f/", [0, 1, 4], end=6)
    names = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert names == [f"frame_{k:06d}.png" for k in range(6)]
    ino = {k: os.stat(tmp_path / "f" / f"frame_{k:06d}.png").st_ino for k in range(6)}
    assert ino[1] == ino[2] == ino[3] != ino[0] and ino[4] == ino[5] != ino[1]
    assert (out.frames, out.repeated) == (3, 3)
    vfr = write_slots(f"png://{tmp_path}/g/?vfr=1", [0, 1, 4], end=6)
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == [f"frame_{k:06d}.png" for k in (0, 1, 4, 5)]
    assert vfr.repeated == 1


def test_a_write_error_leaves_a_fragmented_movie_readable_up_to_its_last_whole_fragment(tmp_path, monkeypatch):
    """Catches: a full disk mid-recording leaving a movie with a torn end (or, unfragmented, with no
    index at all: unplayable), an output that goes on writing after the error, or one that keeps the
    file under its .partial name."""
    from runtime.outputs import stream

    real_write, calls = os.write, []
    FULL = 12  # ftyp, moov, then 1 MB writes: about three fragments go out whole before the disk fills

    def write(fd, data):
        calls.append(len(data))
        if len(calls) == FULL:  # the disk is full from this write on
            real_write(fd, bytes(data)[: len(data) // 3])  # part of it went out, as on a real disk
            raise OSError(errno.ENOSPC, "No space left on device")
        if len(calls) > FULL:
            raise AssertionError("written to after the failure")
        return real_write(fd, data)

    monkeypatch.setattr(stream.os, "write", write)
    rng = np.random.default_rng(1)
    out = open_output(f"keyfill://{tmp_path}/k.mov", width=160, height=120, fps=RATE, alpha=True, live=True)
    assert out.fragmented
    for k in range(600):  # noise: about 115 kB a frame, a fragment of 3.4 MB a second, written 1 MB at a time
        try:
            out.write(rng.integers(0, 256, (120, 160, 4), dtype=np.uint8), FrameInfo.at(k, RATE, START))
        except OutputError:
            break
    assert out.failure and "No space left on device" in out.failure
    with pytest.raises(OutputError, match="No space left on device"):
        out.close()
    kept = tmp_path / "k.mov"
    assert out.files == [kept] and not (tmp_path / "k.mov.partial").exists()
    frames, tc = decoded(kept)
    assert len(frames) >= 30 and len(frames) % 30 == 0  # whole one-second fragments
    assert [round(t * 30, 6) for t, _ in frames] == list(range(len(frames)))
    assert tc[0] == "01:00:00:00"


def test_a_movie_starts_at_its_first_slot_and_carries_that_slots_timecode(tmp_path):
    """Catches: a file opened before the show's first slot (a take punched in at slot 90) starting with a
    black gap, or stamped with the show's slot-0 timecode."""
    out = write_slots(f"video://{tmp_path}/v.mov", [90, 91, 93], end=95)
    frames, tc = decoded(out.files[0])
    assert [round(t * 30, 6) for t, _ in frames] == [0, 1, 2, 3, 4]
    assert tc[0] == "01:00:03:00"
