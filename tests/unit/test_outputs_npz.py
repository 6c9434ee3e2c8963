"""Per-frame arrays streamed into an npz: what np.load reads back, written as the frames come."""

import os
from collections import namedtuple

import numpy as np
import pytest

from runtime.outputs.base import OutputError
from runtime.outputs.npz import FrameArrays


def _frames(n, v, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, v, 3)).astype(np.float32), rng.normal(size=(n, v, 3)).astype(np.float32)


def test_np_load_reads_back_every_frame_of_every_array(tmp_path):
    """Catches frames written out of order, a wrong .npy header, or a member missing from the zip."""
    pos, nrm = _frames(7, 50)
    w = FrameArrays(tmp_path / "out.npz", 7, positions=(50, 3), normals=(50, 3))
    for p, n in zip(pos, nrm):
        w.write(positions=p, normals=n)
    assert w.close() == tmp_path / "out.npz"
    with np.load(tmp_path / "out.npz", allow_pickle=False) as z:
        assert sorted(z.files) == ["normals", "positions"]
        assert z["positions"].dtype == np.float32
        np.testing.assert_array_equal(z["positions"], pos)
        np.testing.assert_array_equal(z["normals"], nrm)
    assert sorted(os.listdir(tmp_path)) == ["out.npz"]  # no partial or temporary file left


def test_frames_reach_the_disk_as_they_are_written(tmp_path):
    """Catches a writer that keeps frames in memory until close (10 GB for ten Frog minutes)."""
    v = 20_000
    frame = np.ones((v, 3), np.float32)
    w = FrameArrays(tmp_path / "out.npz", 40, positions=(v, 3), normals=(v, 3))

    def on_disk():
        return sum(f.stat().st_size for f in tmp_path.iterdir())

    for i in range(40):
        w.write(positions=frame, normals=frame)
        if i in (9, 39):
            # zipfile buffers little: nearly all of both arrays' bytes so far are in files
            assert on_disk() >= (i + 1) * 2 * frame.nbytes - 2**20
    w.close()


def test_a_short_count_is_an_error_and_leaves_nothing(tmp_path):
    """Catches an archive that claims more frames than it holds (np.load would fail later)."""
    w = FrameArrays(tmp_path / "out.npz", 3, positions=(4, 3))
    w.write(positions=np.zeros((4, 3)))
    with pytest.raises(OutputError, match="1 frames written, 3 announced"):
        w.close()
    assert os.listdir(tmp_path) == []


def test_a_request_the_disk_cannot_hold_fails_before_any_frame(tmp_path, monkeypatch):
    """Catches a huge render that fills the disk (or memory) before it fails."""
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr("shutil.disk_usage", lambda p: usage(10 * 2**30, 9 * 2**30, 2**30))
    with pytest.raises(OutputError, match=r"216000 frames of positions, normals need .* GiB while writing, 1.0 GiB"):
        FrameArrays(tmp_path / "out.npz", 216_000, positions=(24_000, 3), normals=(24_000, 3))
    assert os.listdir(tmp_path) == []
