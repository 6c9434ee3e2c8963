"""An NDI receiver of its own, for the on-air journeys: the binding's receiver API (``NDIlib``, the
ndi-python wheel), run as a separate process, sharing nothing with the project's sender code.

    python ndi_receiver.py receive NAME OUT.npz [--find S] [--idle S] [--max S]
        finds the source "HOST (NAME)", prints ``found <full name>`` when it does, receives every
        video frame as RGBA until none came for --idle seconds (after the first) or --max passed, and
        saves: frames (n, H, W, 4) uint8, timecode (n,) int64 (100 ns), index (n,) int64 (from the
        frame's ``<mimesys frame="K"/>`` metadata, -1 without), rate (n, 2) (frame_rate_N, _D),
        fourcc (n,) (the FourCC the SDK delivered), arrival_ns (n,) (CLOCK_MONOTONIC).
    python ndi_receiver.py roundtrip OUT.npz PNG...
        sends each PNG (RGBA) once through a sender of its own and receives it back: frames (n, H, W, 4),
        what NDI's codec makes of exactly that picture.

Discovery: set NDI_CONFIG_DIR to a folder with an ndi-config.v1.json (machines without multicast).
"""

from __future__ import annotations

import argparse
import re
import sys
import time

import numpy as np

import NDIlib as ndi

META = re.compile(r'<mimesys frame="(\d+)"')


def find(name: str, timeout: float):
    finder = ndi.find_create_v2(ndi.FindCreate())
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ndi.find_wait_for_sources(finder, 200)
        for source in ndi.find_get_current_sources(finder):
            if source.ndi_name.endswith(f" ({name})"):
                return source
    raise SystemExit(f"no NDI source named {name!r} within {timeout} s")


def receiver(source):
    create = ndi.RecvCreateV3()
    create.color_format = ndi.RECV_COLOR_FORMAT_RGBX_RGBA
    create.bandwidth = ndi.RECV_BANDWIDTH_HIGHEST
    r = ndi.recv_create_v3(create)
    ndi.recv_connect(r, source)
    return r


def capture(r, timeout_ms: int):
    """One video frame (a copy and its fields) or None."""
    kind, video, _, _ = ndi.recv_capture_v2(r, timeout_ms)
    if kind != ndi.FRAME_TYPE_VIDEO:
        return None
    m = META.search(video.metadata or "")
    out = (np.copy(video.data), video.timecode, int(m.group(1)) if m else -1,
           (video.frame_rate_N, video.frame_rate_D), int(video.FourCC), time.monotonic_ns())
    ndi.recv_free_video_v2(r, video)
    return out


def cmd_receive(args) -> None:
    source = find(args.name, args.find)
    print(f"found {source.ndi_name}", flush=True)
    r = receiver(source)
    got = []
    start = last = time.monotonic()
    while time.monotonic() - start < args.max:
        f = capture(r, 100)
        now = time.monotonic()
        if f is not None:
            got.append(f)
            last = now
        elif got and now - last > args.idle:
            break
    ndi.recv_destroy(r)
    if not got:
        raise SystemExit("connected, but no frame came")
    np.savez(args.out, frames=np.stack([g[0] for g in got]), timecode=np.array([g[1] for g in got], np.int64),
             index=np.array([g[2] for g in got], np.int64), rate=np.array([g[3] for g in got], np.int64),
             fourcc=np.array([g[4] for g in got], np.int64), arrival_ns=np.array([g[5] for g in got], np.int64))
    print(f"received {len(got)}", flush=True)


def cmd_roundtrip(args) -> None:
    from PIL import Image

    create = ndi.SendCreate()
    create.ndi_name = "mimesys-test-roundtrip"
    create.clock_video = False
    sender = ndi.send_create(create)
    r = receiver(find("mimesys-test-roundtrip", 20))
    deadline = time.monotonic() + 20
    while ndi.send_get_no_connections(sender, 100) < 1:
        if time.monotonic() > deadline:
            raise SystemExit("the round-trip receiver never connected")
    frame = ndi.VideoFrameV2()
    frame.FourCC = ndi.FOURCC_VIDEO_TYPE_RGBA
    frame.frame_rate_N, frame.frame_rate_D = 30, 1
    out = []
    for path in args.png:
        pixels = np.ascontiguousarray(np.array(Image.open(path).convert("RGBA")))
        frame.data = pixels
        ndi.send_send_video_v2(sender, frame)  # synchronous: the SDK is done with `pixels` on return
        deadline = time.monotonic() + 10
        got = None
        while got is None and time.monotonic() < deadline:
            got = capture(r, 200)
        if got is None:
            raise SystemExit(f"{path}: sent, never received back")
        out.append(got[0])
    ndi.recv_destroy(r)
    ndi.send_destroy(sender)
    np.savez(args.out, frames=np.stack(out))


def main(argv=None) -> None:
    if not ndi.initialize():
        raise SystemExit("NDIlib_initialize failed")
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    rx = sub.add_parser("receive")
    rx.add_argument("name")
    rx.add_argument("out")
    rx.add_argument("--find", type=float, default=120.0)
    rx.add_argument("--idle", type=float, default=3.0)
    rx.add_argument("--max", type=float, default=240.0)
    rt = sub.add_parser("roundtrip")
    rt.add_argument("out")
    rt.add_argument("png", nargs="+")
    args = p.parse_args(argv)
    {"receive": cmd_receive, "roundtrip": cmd_roundtrip}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
