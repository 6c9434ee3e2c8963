"""The latency bench's NDI receiver: when each frame of the show's ``ndi://`` output arrives.

A receiver in the bench's own process (the SDK's receive API, decoding every frame to RGBA as a
vision mixer does) connected by name to the show's source; ``arrivals`` maps each frame's index
(its ``<mimesys frame="K"/>`` metadata) to the monotonic time it was received.

Discovery: without ``NDI_CONFIG_DIR`` the bench points the SDK at a loopback configuration (this
machine only, no discovery server, no multicast), so it measures on machines without mDNS too.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import shutil
import tempfile
import threading
import time
from pathlib import Path

META = re.compile(r'<mimesys frame="(\d+)"')
LOOPBACK = {"ndi": {"networks": {"ips": "127.0.0.1", "discovery": ""}, "multicast": {"send": {"enable": False}}}}


def use_loopback_config() -> None:
    """Point NDI_CONFIG_DIR at a loopback configuration unless the environment names one."""
    if os.environ.get("NDI_CONFIG_DIR"):
        return
    folder = Path(tempfile.mkdtemp(prefix="mimesys-bench-ndi-"))
    atexit.register(shutil.rmtree, folder, True)
    (folder / "ndi-config.v1.json").write_text(json.dumps(LOOPBACK), encoding="utf-8")
    os.environ["NDI_CONFIG_DIR"] = str(folder)


class NdiArrivals:
    """Receives the source `name` (``HOST (NAME)``) on a thread until close()."""

    def __init__(self, ndi, name: str):
        self.ndi = ndi
        self.arrivals: dict[int, int] = {}
        self.connected = threading.Event()  # set on the first frame
        self._stop = threading.Event()
        create = ndi.RecvCreateV3()
        create.color_format = ndi.RECV_COLOR_FORMAT_RGBX_RGBA
        create.bandwidth = ndi.RECV_BANDWIDTH_HIGHEST
        self._recv = ndi.recv_create_v3(create)
        source = ndi.Source()
        source.ndi_name = name
        ndi.recv_connect(self._recv, source)
        self._thread = threading.Thread(target=self._run, name="bench ndi receiver", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        ndi = self.ndi
        while not self._stop.is_set():
            kind, video, _, _ = ndi.recv_capture_v2(self._recv, 100)  # the GIL is released while it waits
            if kind != ndi.FRAME_TYPE_VIDEO:
                continue
            now = time.monotonic_ns()
            m = META.search(video.metadata or "")
            ndi.recv_free_video_v2(self._recv, video)
            if m:
                self.arrivals.setdefault(int(m.group(1)), now)
                self.connected.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.ndi.recv_destroy(self._recv)
