"""The studio engineer's journey over NDI: `mimesys perform frog --output ndi://frog ...` as a real
process, and an NDI receiver of the test's own (the binding's receiver API in another process,
`tests/journeys/ndi_receiver.py`, nothing of the project's sender code) that finds the source on
this machine as a vision mixer would, and must receive >= 95 % of the show's frames from the one it
connected at (a live source keeps nothing for late receivers).

This machine has no multicast, so both sides read an ndi-config.v1.json (loopback, no discovery
server) from NDI_CONFIG_DIR, as a studio without mDNS would configure its machines.

NDI's codec (SpeedHQ, 4:2:2:4) is lossy, so a received picture is not the PNG of the same frame
bit for bit (a few code values on detail, tens on hard edges: printed). What the show must get
exactly right is everything before the codec: the frame, its colour and key, its timecode. So a
received frame is compared with the same frame's PNG sent through NDI by the test's own sender:
equal within 1 LSB in colour and alpha means the show handed the SDK that very picture.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from tests.journeys.journey import Perform, mimesys

pytestmark = [pytest.mark.slow]

if os.environ.get("CI"):
    import NDIlib  # noqa: F401  (CI installs mimesys[all]: the binding must be there)
else:
    pytest.importorskip("NDIlib")

RECEIVER = str(Path(__file__).with_name("ndi_receiver.py"))
FPS, SIZE, SECONDS = 15, "160x120", 12  # small, so the show keeps up on two shared cores
RGBA = int.from_bytes(b"RGBA", "little")  # NDI's FourCC values are the four letters, little-endian


@pytest.fixture
def ndi_env(tmp_path) -> dict:
    """NDI_CONFIG_DIR for discovery without multicast: look for sources on this machine only."""
    folder = tmp_path / "ndi-config"
    folder.mkdir()
    config = {"ndi": {"networks": {"ips": "127.0.0.1", "discovery": ""},
                      "multicast": {"send": {"enable": False}}}}
    (folder / "ndi-config.v1.json").write_text(json.dumps(config))
    return {"NDI_CONFIG_DIR": str(folder)}


def ndi_tool(*args: str, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, RECEIVER, *args], env={**os.environ, **env},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, f"receiver exit {proc.returncode}:\n{out}\n{err[-3000:]}"
    return out


def perform(tmp_path, *outputs: str, env: dict, seconds: float = SECONDS, size: str = SIZE) -> Perform:
    argv = mimesys() + ["perform", "frog", *[a for o in outputs for a in ("--output", o)],
                        "--duration", str(seconds), "--size", size, "--fps", str(FPS),
                        "--stats", str(tmp_path / "show.json"), "--quiet"]
    return Perform(argv, tmp_path, env)


def test_an_independent_receiver_gets_the_frogs_frames_with_their_key_and_timecodes(tmp_path, ndi_env):
    """Catches: no NDI source `frog` on the machine; frames lost or queued up on the way; colour or key
    changed before the codec (channels swapped, premultiplied, fill without key, another frame's
    picture); timecodes or frame rate not those of the show's frames."""
    from PIL import Image

    rx = ndi_tool("receive", "frog", str(tmp_path / "rx.npz"), "--idle", "4", env=ndi_env)
    pngs = tmp_path / "png"
    with perform(tmp_path, "ndi://frog", f"png://{pngs}/", env=ndi_env) as show:
        assert show.wait(300) == 0, "\n".join(show.err[-30:])
    out = finish(rx)
    assert "found " in out and out.split("found ", 1)[1].split("\n", 1)[0].endswith(" (frog)"), out

    stats = json.loads((tmp_path / "show.json").read_text())
    ndi_stats = next(o for o in stats["outputs"] if o["url"] == "ndi://frog")
    offered = ndi_stats["frames"] + ndi_stats["dropped"]  # every frame the show rendered
    got = np.load(tmp_path / "rx.npz")
    index, timecode = got["index"], got["timecode"]
    assert (index >= 0).all() and (np.diff(index) > 0).all(), "frames out of order, repeated or unnamed"
    first = int(index[0])
    share = len(index) / (offered - first)
    print(f"ndi: {len(index)} of {offered} frames received ({100 * share:.1f} % of those sent after the "
          f"receiver connected at frame {first}); the show: {stats['frames']} frames, {stats['dropped']} dropped")
    # A live source does not keep frames for receivers still connecting, and discovery here (unicast
    # polling of 127.0.0.1, no mDNS) takes 0.1-5.5 s: the share counts from the first frame received.
    assert offered - first >= 4 * FPS, f"the receiver connected only at frame {first} of {offered}"
    assert share >= 0.95

    # the show's frame rate and timecodes: one frame period (in 100 ns) per frame step
    assert {tuple(r) for r in got["rate"]} == {(FPS, 1)}
    assert set(got["fourcc"].tolist()) == {RGBA}, "no key: the stream was sent without alpha"
    steps = np.diff(timecode) - np.diff(index) * 10_000_000 // FPS
    assert np.abs(steps).max() <= 1, f"timecodes do not step by a frame per frame: {np.diff(timecode)[:10]}"
    # (the slots step by more than one where the show dropped a slot: a loaded machine's, not NDI's loss,
    # which the share above counts)

    # pixels: the same frame's PNG through the test's own NDI sender
    names = {int(p.name[6:12]): p for p in pngs.glob("frame_*.png")}
    both = [k for k, i in enumerate(index) if int(i) in names]
    assert len(both) >= 0.9 * len(index)
    picks = [both[j] for j in np.linspace(0, len(both) - 1, 6).astype(int)]
    rt = ndi_tool("roundtrip", str(tmp_path / "rt.npz"), *[str(names[int(index[k])]) for k in picks], env=ndi_env)
    finish(rt)
    through = np.load(tmp_path / "rt.npz")["frames"].astype(int)
    for j, k in enumerate(picks):
        received = got["frames"][k].astype(int)
        png = np.array(Image.open(names[int(index[k])]).convert("RGBA")).astype(int)
        alpha = png[..., 3]
        assert (alpha == 0).any() and (alpha == 255).any(), "the PNG has no transparent background to key"
        diff = np.abs(received - through[j])
        assert diff.max() <= 1, f"frame {index[k]}: {diff.reshape(-1, 4).max(0)} LSB from its PNG through NDI"
        raw = np.abs(received - png)
        mse = float((raw[..., :3] ** 2).mean())
        psnr = 10 * np.log10(255 ** 2 / mse) if mse else float("inf")
        print(f"frame {index[k]}: vs the NDI round trip of its PNG max {diff.reshape(-1, 4).max(0).tolist()}; "
              f"vs the PNG itself (the codec) colour max {raw[..., :3].max()} p99 "
              f"{np.percentile(raw[..., :3], 99):.0f} mean {raw[..., :3].mean():.2f} PSNR {psnr:.1f} dB, "
              f"alpha max {raw[..., 3].max()}")
        assert psnr > 30 and np.percentile(raw[..., 3], 99) <= 2


def test_an_ndi_library_that_cannot_load_is_one_line_and_the_show_goes_on(tmp_path, ndi_env):
    """Catches: a broken NDI runtime stopping the show (exit 2, a traceback), saying nothing, saying
    it on every frame, or taking the other outputs down with it."""
    broken = tmp_path / "lib"
    broken.mkdir()
    (broken / "libndi.so.6").write_bytes(b"not a shared library")  # found before the wheel's own copy
    env = {**ndi_env, "LD_LIBRARY_PATH": f"{broken}:{os.environ.get('LD_LIBRARY_PATH', '')}".rstrip(":")}
    pngs = tmp_path / "png"
    with perform(tmp_path, "ndi://frog", f"png://{pngs}/", env=env, seconds=2, size="64x48") as show:
        assert show.wait(300) == 0, "\n".join(show.err[-30:])
    said = [ln for ln in show.err if "NDI" in ln]
    assert len(said) == 1, show.err
    assert said[0].startswith("output ndi://frog cannot start: the NDI library did not load")
    assert "libndi.so.6" in said[0] and said[0].endswith("the show goes on without it")
    start = next(k for k, ln in enumerate(show.err) if ln.startswith("perform: frog,"))
    assert show.err.index(said[0]) < start, "not said at start"
    stats = json.loads((tmp_path / "show.json").read_text())
    png = next(o for o in stats["outputs"] if o["url"].startswith("png://"))
    # one file per slot (a slot the show dropped repeats the previous picture)
    assert png["frames"] >= 0.9 * stats["frames"] > 0
    assert len(list(pngs.glob("frame_*.png"))) == png["frames"] + png["repeated"]


def test_ip_registers_the_source_with_that_discovery_server(tmp_path, ndi_env):
    """Catches: ?ip= not reaching the SDK (the source never contacts the discovery server it names)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    server.settimeout(1.0)
    port = server.getsockname()[1]
    heard: list[bytes] = []

    def serve() -> None:
        while not heard:
            try:
                conn, _ = server.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            conn.settimeout(5)
            try:
                heard.append(conn.recv(4096))
            except OSError:
                heard.append(b"")
            conn.close()

    threading.Thread(target=serve, daemon=True).start()
    try:
        with perform(tmp_path, f"ndi://frog?ip=127.0.0.1:{port}", "null://", env=ndi_env, seconds=60,
                     size="64x48") as show:
            show.until(lambda: heard, timeout=180, what="a connection to the discovery server")
            show.line("perform: frog,", timeout=180)  # running (the sender connects during start-up)
            assert show.ctrl_c() == 0, "\n".join(show.err[-30:])
    finally:
        server.close()
    assert heard[0].startswith(b"<"), heard  # the SDK's discovery protocol is XML
