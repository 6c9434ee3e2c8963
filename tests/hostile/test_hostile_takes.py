"""Hostile takes (MCAP): inflate bombs, spans of centuries, JSON of the wrong shape or depth.

The files are made with the mcap library's record writers (or its Writer, for takes whose
framing is sound and whose content is not), never with our Recorder.
"""

from __future__ import annotations

import json

import pytest

from tests.hostile import files

pytest.importorskip("mcap")
pytest.importorskip("zstandard")


@pytest.fixture(scope="module")
def bombs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bombs")
    (d / "honest.mcap").write_bytes(files.mcap_zstd_bomb())            # says 1 GiB, is 1 GiB
    (d / "lying.mcap").write_bytes(files.mcap_zstd_bomb(declared=4096))  # says 4 KiB, is 1 GiB
    return d


@pytest.mark.parametrize("name", ["honest", "lying"])
def test_zstd_bomb_take_info(cli, bombs, name):
    """Catches a 33 KB take whose zstd chunk inflates to 1 GiB being inflated (minutes of
    parsing, 1 GiB of memory): the chunk's declared size is checked before inflating, and the
    inflation stops at the declared size."""
    p = bombs / f"{name}.mcap"
    assert p.stat().st_size < 40_000
    r = cli("take", "info", p)
    r.one_line_error("take info", str(p), "chunk")


def test_zstd_bomb_render(cli, bombs, rig):
    p = bombs / "honest.mcap"
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p), "chunk")


def test_frame_span_of_centuries_is_refused(cli, tmp_path, rig):
    """Catches `render` building 1.4·10^11 frame times for a 3.5 KB take whose two batches are
    2^62 ns (146 years) apart."""
    p = tmp_path / "gap.mcap"
    files.write_take(p, [("glove", 0, files.samples()), ("glove", 2**62, files.samples())])
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p), "24 h")


def test_recorded_frames_spanning_centuries_resampled(cli, tmp_path, rig):
    """The same span in a show's recorded frames, resampled with --fps."""
    p = tmp_path / "frames.mcap"
    frame = json.dumps({"frame": 0, "t": 0.0, "weights": {"m0": 0.5}}).encode()
    files.write_take(p, [("/mimesys/show", 0, files.show_info()), ("/mimesys/weights", 0, frame),
                         ("/mimesys/weights", 2**62, frame)],
                     topics={"/mimesys/show": "mimesys.Show", "/mimesys/weights": "mimesys.Weights"})
    r = cli("render", rig, p, "--output", "null://", "--fps", "30")
    r.one_line_error("render", str(p), "24 h")


@pytest.mark.parametrize("fps", [1e-300, 1e300, -30, "30"])
def test_show_fps_out_of_range(cli, tmp_path, rig, fps):
    """Catches ZeroDivisionError (1e-300 → a Fraction of 0), OverflowError, or a string taken for a
    rate, from the /mimesys/show message's fps."""
    p = tmp_path / "fps.mcap"
    files.write_take(p, [("/mimesys/show", 0, files.show_info(fps=fps)), ("glove", 0, files.samples()),
                         ("glove", 10**9, files.samples())], topics={"/mimesys/show": "mimesys.Show"})
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p), "fps")


@pytest.mark.parametrize("weights", [[0.5], {"m0": "half"}, {"m0": [1]}])
def test_recorded_weights_of_the_wrong_shape(cli, tmp_path, rig, weights):
    """Catches AttributeError ('list' object has no attribute 'items') and friends from a frame's
    weights."""
    p = tmp_path / "weights.mcap"
    frame = json.dumps({"frame": 0, "t": 0.0, "weights": weights}).encode()
    files.write_take(p, [("/mimesys/show", 0, files.show_info()), ("/mimesys/weights", 0, frame)],
                     topics={"/mimesys/show": "mimesys.Show", "/mimesys/weights": "mimesys.Weights"})
    r = cli("render", rig, p, "--output", "null://", "--recorded-weights")
    r.one_line_error("render", str(p), "weights")


@pytest.mark.parametrize("topic", ["glove", "/mimesys/show", "/mimesys/weights"])
def test_deep_json_in_a_take_message(cli, tmp_path, rig, topic):
    """Catches RecursionError from json.loads of a message (a device batch, the show's set-up, a
    frame), or its being taken for the take's truncated tail."""
    p = tmp_path / "deep.mcap"
    deep = ('{"samples":' + files.deep_json() + "}").encode() if topic == "glove" else files.deep_json().encode()
    msgs = [("glove", 0, files.samples())]
    if topic != "/mimesys/show":
        msgs.append(("/mimesys/show", 0, files.show_info()))
    msgs.append((topic, 1000, deep))
    files.write_take(p, msgs, topics={"/mimesys/show": "mimesys.Show", "/mimesys/weights": "mimesys.Weights"})
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p), "nested")


@pytest.mark.parametrize("data", [b'{"samples": 5}', b'{"samples": [{"channel": 1, "value": 0}]}',
                                  b'{"samples": [{"channel": "a", "value": "x"}]}', b"[]", b"\xff"])
def test_samples_of_the_wrong_shape(cli, tmp_path, data):
    """Catches a malformed batch being reported as a truncated tail ('unfinished, recovered'), exit 0,
    with every later message dropped — or a TypeError later."""
    p = tmp_path / "shape.mcap"
    files.write_take(p, [("glove", 0, files.samples()), ("glove", 1000, data)])
    r = cli("take", "info", p)
    r.one_line_error("take info", str(p))


def test_empty_take_render(cli, tmp_path, rig):
    """Catches a DeviceError escaping `render` as a traceback (exit 1)."""
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p))


def test_bad_clock_offset_metadata(cli, tmp_path, rig):
    """Catches int('soon') from the take's mimesys.take metadata (a ValueError without the file)."""
    from mcap.writer import Writer

    p = tmp_path / "offset.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="hostile")
        w.add_metadata("mimesys.take", {"monotonic_offset_ns": "soon"})
        sid = w.register_schema("mimesys.Samples", "jsonschema", b"{}")
        cid = w.register_channel("glove", "json", sid)
        w.add_message(cid, log_time=0, publish_time=0, data=files.samples())
        w.finish()
    r = cli("render", rig, p, "--output", "null://")
    r.one_line_error("render", str(p), "monotonic_offset_ns")


def test_livelink_export_of_a_take_spanning_centuries(cli, tmp_path):
    """Catches `take export` filling the gap between two face rows 2^62 ns apart with count-0 rows
    at the row period (10^11 lines in memory)."""
    p = tmp_path / "face.mcap"
    t = [0, 10**7, 2 * 10**7, 2**62]
    files.write_take(p, [("face", x, files.samples(channel="jawOpen")) for x in t], devices=("face",))
    r = cli("take", "export", p, "-o", tmp_path / "face.csv")
    r.one_line_error("take export", str(p), "24 h")
    assert not (tmp_path / "face.csv").exists()
