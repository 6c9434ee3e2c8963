"""``ndi://NAME``: what reaches the NDI SDK, and how the output behaves when it cannot.

Most tests put a stand-in for the binding (`FakeNdi`) behind the output: it records every call and
behaves as the SDK's asynchronous send is specified to (it reads a frame's pixels and metadata
until the next send call returns), so a frame changed while the SDK still reads it shows up as
a wrong picture. The last test sends through the real SDK to a receiver of the test's own.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from runtime.outputs import open_output, parse_output_url, wants_alpha
from runtime.outputs import ndi as ndi_out
from runtime.outputs.ndi import NdiOutput, NdiUnavailable, discovery_config, ndi_timecode
from runtime.outputs.pixels import premultiplied_rgba

RECEIVER = Path(__file__).resolve().parents[1] / "journeys" / "ndi_receiver.py"


class FakeNdi:
    """The parts of ``NDIlib`` the output uses, recording what the SDK would have sent."""

    FOURCC_VIDEO_TYPE_RGBA = "RGBA"
    FOURCC_VIDEO_TYPE_RGBX = "RGBX"
    FRAME_FORMAT_TYPE_PROGRESSIVE = "progressive"

    class SendCreate:
        ndi_name = groups = None
        clock_video = clock_audio = True

    class VideoFrameV2:
        FourCC = frame_rate_N = frame_rate_D = frame_format_type = metadata = None
        timecode = 0
        data = None

    def __init__(self):
        self.created: list = []
        self.sent: list[dict] = []     # what the SDK sent, read when it let go of each frame
        self.pending = None           # the frame the SDK is still reading
        self.gate = threading.Event()  # a send waits here (a receiver or the CPU behind)
        self.gate.set()
        self.in_send = threading.Event()
        self.destroyed = 0

    def send_create(self, create):
        self.created.append({"name": create.ndi_name, "groups": create.groups,
                             "clock_video": create.clock_video, "clock_audio": create.clock_audio})
        return "sender"

    def send_send_video_async_v2(self, sender, vf):
        self.in_send.set()
        self.gate.wait()
        if self.pending is not None:  # done with the previous frame: what it points at *now* is what went out
            p = self.pending
            self.sent.append({"data": np.array(p.data, copy=True), "fourcc": p.FourCC, "timecode": p.timecode,
                              "rate": (p.frame_rate_N, p.frame_rate_D), "metadata": p.metadata,
                              "format": p.frame_format_type})
        self.pending = vf

    def send_destroy(self, sender):
        assert self.pending is None, "destroyed while the SDK still reads a frame"
        self.destroyed += 1


@pytest.fixture
def fake(monkeypatch):
    sdk = FakeNdi()
    monkeypatch.setattr(ndi_out, "_binding", sdk)
    monkeypatch.setattr(ndi_out, "_failure", None)
    monkeypatch.setattr(ndi_out, "_discovery", "")
    return sdk


def frames(n: int, h: int = 6, w: int = 8, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (h, w, 4), dtype=np.uint8) for _ in range(n)]


# -- URLs, timecodes, configuration ----------------------------------------------------------
def test_ndi_url_names_the_source_and_defaults_to_a_live_feed_with_key():
    spec = parse_output_url("ndi://Mimesys%20Frog?groups=studio-a,%20graphics")
    assert (spec.kind, spec.name, spec.path) == ("ndi", "Mimesys Frog", None)
    assert dict(spec.options) == {"alpha": True, "groups": "studio-a,graphics", "ip": "", "block": False,
                                  "queue": 2}
    assert wants_alpha(spec) and not wants_alpha(parse_output_url("ndi://frog?alpha=0"))
    assert wants_alpha(parse_output_url("keyfill://x.mov")) and not wants_alpha(parse_output_url("png://d/"))
    assert parse_output_url("ndi://frog?ip=10.0.0.5:5959,ds2").options["ip"] == "10.0.0.5:5959,ds2"


@pytest.mark.parametrize("url,message", [
    ("ndi://", r"ndi:// needs a source name .* in 'ndi://': expected ndi://NAME, e.g. ndi://frog"),
    ("ndi://a/b", "ndi:// needs a source name"),
    ("ndi://a<b", "ndi:// needs a source name"),
    ("ndi://frog?groups=", "bad value '' for option 'groups'"),
    ("ndi://frog?groups=a,,b", "bad value 'a,,b' for option 'groups'"),
    ("ndi://frog?ip=10.0.0.5:0", "bad value '10.0.0.5:0' for option 'ip' .* expected an NDI discovery server"),
    ("ndi://frog?ip=a_b", "bad value 'a_b' for option 'ip'"),
    ("ndi://frog?fill=premultiplied", "unknown option 'fill' .* ndi:// takes alpha, groups, ip, block, queue"),
])
def test_bad_ndi_urls_name_what_is_wrong(url, message):
    with pytest.raises(ValueError, match=message):
        parse_output_url(url)


@pytest.mark.parametrize("fps", [Fraction(30), Fraction(25), Fraction(60), Fraction(30000, 1001),
                                 Fraction(24000, 1001), Fraction(60000, 1001)])
def test_timecodes_are_each_frames_time_rounded_never_drifting(fps):
    ks = np.arange(0, 200_000, 997)
    exact = [Fraction(int(k) * 10_000_000) / fps for k in ks]
    assert [ndi_timecode(int(k), fps) for k in ks] == [round(e) for e in exact]
    steps = np.diff([ndi_timecode(k, fps) for k in range(100)])
    assert set(steps) <= {int(10_000_000 / fps), int(10_000_000 / fps) + 1}
    assert ndi_timecode(0, fps) == 0 and ndi_timecode(int(fps.numerator), fps) == 10_000_000 * fps.denominator


def test_discovery_config_keeps_the_sites_own_settings():
    site = {"ndi": {"groups": {"send": "studio"}, "networks": {"ips": "10.0.0.9", "discovery": "old"}},
            "other": 1}
    cfg = discovery_config("10.0.0.5:5959", site)
    assert cfg == {"ndi": {"groups": {"send": "studio"}, "networks": {"ips": "10.0.0.9", "discovery": "10.0.0.5:5959"}},
                   "other": 1}
    assert site["ndi"]["networks"]["discovery"] == "old"  # a copy
    assert discovery_config("ds", None) == {"ndi": {"networks": {"discovery": "ds"}}}


def test_ip_writes_the_sdk_configuration_on_top_of_the_one_ndi_config_dir_names(tmp_path, monkeypatch):
    (tmp_path / "ndi-config.v1.json").write_text(json.dumps({"ndi": {"multicast": {"send": {"enable": False}}}}))
    monkeypatch.setenv("NDI_CONFIG_DIR", str(tmp_path))
    ndi_out._point_config_at("10.0.0.5")
    folder = Path(os.environ["NDI_CONFIG_DIR"])
    assert folder != tmp_path and folder.name.startswith("mimesys-ndi-")
    assert json.loads((folder / "ndi-config.v1.json").read_text()) == {
        "ndi": {"multicast": {"send": {"enable": False}}, "networks": {"discovery": "10.0.0.5"}}}


def test_every_ndi_output_of_a_show_needs_the_same_ip(fake):
    with pytest.raises(ValueError, match=r"already started with ip=\(none\); every ndi:// output of a show "
                                         r"needs the same \?ip="):
        open_output("ndi://b?ip=10.0.0.5", width=8, height=6, fps=30)


# -- what the SDK gets ----------------------------------------------------------------------------
def test_frames_reach_the_sdk_byte_for_byte_with_timecode_rate_and_index(fake):
    out = open_output("ndi://frog?groups=studio-a&queue=8", width=8, height=6, fps=29.97, alpha=True)
    sent = frames(5)
    for f in sent:
        assert out.write(f)
    assert out.close() == [] and out.close() == []
    assert fake.created == [{"name": "frog", "groups": "studio-a", "clock_video": False, "clock_audio": False}]
    assert len(fake.sent) == 5 and fake.pending is None and fake.destroyed == 1
    for k, (f, got) in enumerate(zip(sent, fake.sent)):
        assert np.array_equal(got["data"], f), f"frame {k} is not the frame written"
        assert got["fourcc"] == "RGBA" and got["format"] == "progressive"
        assert got["rate"] == (30000, 1001)
        assert got["timecode"] == ndi_timecode(k, Fraction(30000, 1001))
        assert got["metadata"] == f'<mimesys frame="{k}"/>'
    assert out.sent == 5 and (out.frames, out.dropped) == (5, 0)


def test_each_slot_goes_out_with_its_timecode_and_a_repeated_slot_is_not_sent(fake):
    """Catches: NDI timecodes counted from 00:00:00:00 instead of the show's (the pump's `FrameInfo`:
    the wall clock at slot 0 or --timecode), and slots the show dropped resent as frames (a live
    receiver holds the last frame; resending only adds delay)."""
    from runtime.outputs import FrameInfo
    from runtime.timecode import Timecode

    rate = Fraction(25)
    start = Timecode.parse("10:00:00:00", rate)
    out = open_output("ndi://frog?queue=8", width=8, height=6, fps=25, alpha=True)
    pics = frames(3)
    assert out.write(pics[0], FrameInfo.at(0, rate, start))
    assert out.write(pics[1], FrameInfo.at(1, rate, start))
    assert out.write(None, FrameInfo.at(2, rate, start, repeated=True))
    assert out.write(pics[2], FrameInfo.at(5, rate, start))  # slots 3 and 4 dropped: repeats, not sent
    out.close()
    assert [g["metadata"] for g in fake.sent] == ['<mimesys frame="0"/>', '<mimesys frame="1"/>',
                                                  '<mimesys frame="5"/>']
    ten_hours = 10 * 3600 * 10_000_000
    assert [g["timecode"] for g in fake.sent] == [ten_hours, ten_hours + 400_000, ten_hours + 5 * 400_000]
    assert np.array_equal(fake.sent[2]["data"], pics[2])


def test_fill_only_composites_a_transparent_frame_over_black_and_sends_no_key(fake):
    keyed = frames(2, seed=3)
    out = open_output("ndi://fill?alpha=0", width=8, height=6, fps=25, alpha=True)  # a keyfill:// beside it
    for f in keyed:
        out.write(f)
    out.close()
    assert [s["fourcc"] for s in fake.sent] == ["RGBX", "RGBX"]
    for f, got in zip(keyed, fake.sent):
        assert np.array_equal(got["data"][..., :3], premultiplied_rgba(f)[..., :3])
    opaque = open_output("ndi://fill2?alpha=0", width=8, height=6, fps=25, alpha=False)  # opaque frames: as they are
    opaque.write(keyed[0])
    opaque.close()
    assert np.array_equal(fake.sent[-1]["data"], keyed[0])


def test_a_sender_that_is_behind_never_blocks_the_show_it_drops_and_counts(fake):
    fake.gate.clear()  # the SDK is stuck in a send
    out = open_output("ndi://frog", width=8, height=6, fps=30, alpha=True, block=True)  # block=True: ignored
    sent = frames(20)
    results: list[bool] = []
    show = threading.Thread(target=lambda: results.extend(out.write(f) for f in sent), daemon=True)
    assert out.write(sent[0]) and fake.in_send.wait(10)  # the worker is now inside the SDK
    show.start()
    show.join(20)
    assert not show.is_alive(), "write() waited for the SDK"
    assert results.count(True) == 2 and out.dropped == 18   # the queue holds 2; the rest are dropped
    fake.gate.set()
    out.close()
    assert [s["metadata"] for s in fake.sent] == [f'<mimesys frame="{k}"/>' for k in (0, 1, 2)]


def test_frames_after_a_drop_do_not_overwrite_one_the_sdk_still_reads(fake):
    """Dropped frames leave gaps in the indices: the structs must alternate by send, not by index."""
    out = open_output("ndi://frog?queue=1", width=8, height=6, fps=30, alpha=True)
    pics = frames(6, seed=5)
    fake.gate.clear()
    out.write(pics[0])
    assert fake.in_send.wait(10)
    out.write(pics[1])                 # queued
    assert not out.write(pics[2])      # dropped: index 2 never sent
    fake.gate.set()
    assert wait_until(lambda: out.sent == 2)
    assert out.write(pics[3])          # index 3 follows index 1: same parity
    assert wait_until(lambda: out.sent == 3)
    assert out.write(pics[4])
    out.close()
    assert [s["metadata"] for s in fake.sent] == [f'<mimesys frame="{k}"/>' for k in (0, 1, 3, 4)]
    for k, got in zip((0, 1, 3, 4), fake.sent):
        assert np.array_equal(got["data"], pics[k]), f"frame {k} went out with another frame's picture"


def wait_until(test, timeout: float = 10.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if test():
            return True
        time.sleep(0.005)
    return bool(test())


def test_a_library_that_cannot_load_is_one_line_and_an_output_that_sends_nothing(monkeypatch, caplog):
    def broken():
        raise NdiUnavailable("the NDI library did not load: libndi.so.6: cannot open shared object file")

    monkeypatch.setattr(ndi_out, "_binding", None)
    monkeypatch.setattr(ndi_out, "_failure", None)
    monkeypatch.setattr(ndi_out, "_import_and_initialise", broken)
    with caplog.at_level(logging.ERROR, logger="mimesys.outputs"):
        out = open_output("ndi://frog", width=8, height=6, fps=30, alpha=True, block=False)
        for f in frames(10):
            assert out.write(f) is False
        assert out.close() == []
    assert [r.getMessage() for r in caplog.records] == [
        "output ndi://frog cannot start: the NDI library did not load: libndi.so.6: cannot open shared object "
        "file; the show goes on without it"]
    assert out.unavailable.startswith("the NDI library did not load") and (out.frames, out.dropped, out.sent) == (0, 0, 0) and out.failure is None
    with pytest.raises(ValueError, match="frame has shape"):
        out.write(np.zeros((2, 2, 4), np.uint8))  # still checks what it is given


def test_a_missing_binding_says_how_to_install_it(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ndi(name, *a, **kw):
        if name == "NDIlib":
            raise ModuleNotFoundError("No module named 'NDIlib'", name="NDIlib")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_ndi)
    with pytest.raises(NdiUnavailable, match=r"not installed: pip install 'mimesys\[ndi\]'"):
        ndi_out._import_and_initialise()


# -- through the real SDK ----------------------------------------------------------------------
SENDER = """
import sys, time, numpy as np
from runtime.outputs import open_output
h, w = 48, 64
pic = np.zeros((h, w, 4), np.uint8)
pic[..., 0], pic[..., 1], pic[..., 2] = 200, 100, 50
pic[:, : w // 2, 3] = 255     # left half opaque, right half half-transparent
pic[:, w // 2 :, 3] = 128
outs = [open_output(u, width=w, height=h, fps=30, alpha=True) for u in ("ndi://keyed", "ndi://fill?alpha=0")]
deadline = time.monotonic() + 60
while time.monotonic() < deadline:
    for o in outs:
        o.write(pic)
    time.sleep(1 / 30)
"""


@pytest.mark.slow
def test_through_the_sdk_the_key_arrives_and_fill_only_arrives_over_black(tmp_path):
    """Catches: a key that does not survive the SDK (FourCC), or ?alpha=0 still sending one."""
    if not os.environ.get("CI"):
        pytest.importorskip("NDIlib")
    folder = tmp_path / "cfg"
    folder.mkdir()
    (folder / "ndi-config.v1.json").write_text(json.dumps(
        {"ndi": {"networks": {"ips": "127.0.0.1", "discovery": ""}, "multicast": {"send": {"enable": False}}}}))
    env = {**os.environ, "NDI_CONFIG_DIR": str(folder), "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    sender = subprocess.Popen([sys.executable, "-c", SENDER], env=env, stderr=subprocess.PIPE, text=True)
    try:
        for name in ("keyed", "fill"):
            r = subprocess.run([sys.executable, str(RECEIVER), "receive", name, str(tmp_path / f"{name}.npz"),
                                "--find", "60", "--max", "3"], env=env, capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr[-2000:]
    finally:
        sender.kill()
        sender.wait()
    keyed, fill = (np.load(tmp_path / f"{n}.npz") for n in ("keyed", "fill"))
    assert set(keyed["fourcc"].tolist()) == {int.from_bytes(b"RGBA", "little")}
    assert set(fill["fourcc"].tolist()) == {int.from_bytes(b"RGBX", "little")}
    k, f = keyed["frames"][-1].astype(int), fill["frames"][-1].astype(int)
    assert np.abs(k[:, :32, 3] - 255).max() <= 1 and np.abs(k[:, 32:, 3] - 128).max() <= 2  # the key
    assert np.abs(k[:, :, :3] - [200, 100, 50]).max() <= 8           # straight colour, not darkened (100, 50, 25)
    assert np.abs(f[:, :28, :3] - [200, 100, 50]).max() <= 8         # opaque half: as it is
    assert np.abs(f[:, 36:, :3] - [100, 50, 25]).max() <= 8          # half transparent: over black


# -- the on-air commands of the README and docs/on-air.md -------------------------------------
def on_air_commands() -> list[str]:
    """Every `mimesys ...` line of the README's "Going on air" and of docs/on-air.md (sh blocks)."""
    import re

    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text(encoding="utf-8")
    section = re.search(r"^## Going on air\n(.*?)(?=^## )", readme, re.S | re.M)
    assert section, "README has no 'Going on air' section"
    texts = [section.group(1), (root / "docs" / "on-air.md").read_text(encoding="utf-8")]
    out = []
    for text in texts:
        for block in re.findall(r"```sh\n(.*?)```", text, re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = re.sub(r"\s+", " ", line.split(" #")[0]).strip()
                line = re.sub(r"^(?:[A-Z_]+=\S+ )+", "", line)  # NDI_CONFIG_DIR=... mimesys ...
                if line.startswith("mimesys "):
                    out.append(line)
    return out


def test_every_on_air_command_of_the_readme_and_the_docs_parses():
    """Catches: an on-air command in the README or docs/on-air.md with a misspelt option or output URL."""
    import shlex

    from runtime.cli import build_parser

    commands = on_air_commands()
    assert len(commands) >= 15 and any("ndi://frog" in c for c in commands)
    parser = build_parser()
    for command in commands:
        argv = shlex.split(command)[1:]
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"does not parse: {command}")
        for url in getattr(args, "output", None) or []:
            if not url.startswith(("osc://", "vmc://")):
                parse_output_url(url)
