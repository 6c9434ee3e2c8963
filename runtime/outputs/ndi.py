"""``ndi://NAME``: a live NDI source, fill and key in one stream, for a vision mixer or a keyer.

Receivers list the source as ``HOST (NAME)`` (vMix, OBS with DistroAV, CasparCG,
TriCaster, Unreal's NDI plugin, NDI Studio Monitor). Each frame is sent with its
timecode (100 ns units, :func:`ndi_timecode`), the show's exact frame rate
(``frame_rate_N/D``, so 29.97 is 30000/1001) and a little XML metadata naming its
index (``<mimesys frame="K"/>``), which receivers ignore and tests match on.

Colour and key: the frames are straight-alpha RGBA and NDI carries straight
(not premultiplied) alpha, so they go to the SDK byte for byte as FourCC
``RGBA``; the SDK itself converts to its 4:2:2:4 Y'CbCr and compresses
(SpeedHQ, intra-only and lossy: a few code values on detail, more on hard
edges). ``?alpha=0`` sends fill only (FourCC ``RGBX``, no key): frames with
a transparent background are composited over black first, as ``video://``
does. With ``alpha=1`` (the default) the show renders its transparent
background, as for ``keyfill://``.

Never blocking the show: ``write()`` only copies the frame into a bounded
queue (``?queue=``, default 2 frames); a worker thread hands frames to the
SDK's asynchronous send, which compresses on the SDK's threads while the next
frame is prepared. A full queue (receivers or CPU behind) drops the frame and
counts it in ``dropped``; late frames are never queued up to add latency.

``?groups=studio-a,graphics`` puts the source in those NDI groups (a sender
setting: only receivers looking at one of the groups list it; the default is
the machine's, normally ``public``). ``?ip=HOST[:PORT]`` registers the source
with that NDI Discovery Server, for networks without mDNS/multicast: the
SDK reads it from an ``ndi-config.v1.json`` in ``NDI_CONFIG_DIR`` (written
here into a private folder, on top of the one ``NDI_CONFIG_DIR`` already names),
so it applies to the whole process and must be the same for every ``ndi://``
of a show. Receivers then use the same server, or add this machine's address
to their own list of extra IPs (a receiver setting; nothing a sender can do).

The binding is ``ndi-python`` (``pip install 'mimesys[ndi]'``, Python >= 3.11),
which bundles the NDI runtime ``libndi.so`` (NDI SDK licence: see the README).
A library that cannot load is one line at start; the output then sends nothing
(``unavailable`` says why) and the show goes on with its other outputs.
"""

from __future__ import annotations

import atexit
import json
import logging
import os
import shutil
import tempfile
import threading
from fractions import Fraction
from pathlib import Path
from types import ModuleType

import numpy as np

from .base import Output, OutputError
from .pixels import premultiplied_rgba

log = logging.getLogger("mimesys.outputs")

CONFIG_NAME = "ndi-config.v1.json"
NDI_TICKS = 10_000_000  # NDI times are in 100 ns units


class NdiUnavailable(Exception):
    """The NDI binding or its runtime library cannot be used here; the message says why and what to do."""


def ndi_timecode(index: int, fps: Fraction) -> int:
    """Frame `index`'s NDI timecode in 100 ns units: index / fps after 00:00:00:00, rounded (the output
    passes the slot's SMPTE timecode as a frame count, `FrameInfo.tc_frames`)."""
    num = 2 * index * NDI_TICKS * fps.denominator + fps.numerator
    return num // (2 * fps.numerator)


# -- the binding ------------------------------------------------------------------
_lock = threading.Lock()
_binding: ModuleType | None = None
_failure: str | None = None
_discovery: str | None = None  # the ?ip= the library was initialised with ("" = none)


def load_binding(discovery: str = "") -> ModuleType:
    """The initialised ``NDIlib`` module, loaded once per process; NdiUnavailable says why not.

    discovery : ``?ip=`` (a discovery server, "" for none): written into the SDK's configuration
                before the library first starts, so it cannot change afterwards.
    """
    global _binding, _failure, _discovery
    with _lock:
        if _binding is None and _failure is None:
            if discovery:
                _point_config_at(discovery)
            try:
                _binding = _import_and_initialise()
                _discovery = discovery
            except NdiUnavailable as exc:
                _failure = str(exc)
        if _failure is not None:
            raise NdiUnavailable(_failure)
        if discovery != _discovery:
            raise ValueError(f"ndi://?ip={discovery or '(none)'}: the NDI library of this show already started "
                             f"with ip={_discovery or '(none)'}; every ndi:// output of a show needs the same ?ip=")
        return _binding


def _import_and_initialise() -> ModuleType:
    import sys

    if sys.version_info < (3, 11):
        raise NdiUnavailable("the ndi-python binding needs Python 3.11 or newer")
    try:
        import NDIlib as ndi
    except ModuleNotFoundError as exc:
        if exc.name != "NDIlib":
            raise NdiUnavailable(f"the NDI binding did not load: {exc}") from None
        raise NdiUnavailable("the NDI binding is not installed: pip install 'mimesys[ndi]'") from None
    except (ImportError, OSError) as exc:  # libndi.so (or libavahi-client.so.3, which it needs) missing/broken
        raise NdiUnavailable(f"the NDI library did not load: {exc}") from None
    if not ndi.initialize():
        raise NdiUnavailable("the NDI library did not start (NDIlib_initialize failed: this CPU lacks SSE4.2?)")
    return ndi


def discovery_config(discovery: str, base: dict | None = None) -> dict:
    """An NDI configuration (``ndi-config.v1.json``) = `base` with its discovery server set to `discovery`."""
    cfg = json.loads(json.dumps(base or {}))
    if not isinstance(cfg.get("ndi"), dict):
        cfg["ndi"] = {}
    nets = cfg["ndi"].get("networks")
    if not isinstance(nets, dict):
        nets = cfg["ndi"]["networks"] = {}
    nets["discovery"] = discovery
    return cfg


def _point_config_at(discovery: str) -> None:
    """Write the configuration for ``?ip=`` into a private folder and point ``NDI_CONFIG_DIR`` at it."""
    base = None
    old = os.environ.get("NDI_CONFIG_DIR")
    if old and (Path(old) / CONFIG_NAME).is_file():
        try:
            base = json.loads((Path(old) / CONFIG_NAME).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"ndi://?ip={discovery}: cannot read {Path(old) / CONFIG_NAME} "
                             f"(NDI_CONFIG_DIR): {exc}") from None
    folder = Path(tempfile.mkdtemp(prefix="mimesys-ndi-"))
    atexit.register(shutil.rmtree, folder, True)
    (folder / CONFIG_NAME).write_text(json.dumps(discovery_config(discovery, base), indent=2), encoding="utf-8")
    os.environ["NDI_CONFIG_DIR"] = str(folder)


# -- the output ---------------------------------------------------------------------
class NdiOutput(Output):
    """An NDI sender named ``spec.name``; see the module docstring for colour, queue and options."""

    def __init__(self, spec, **kw):
        super().__init__(spec, **kw)
        if "block" not in spec.given:
            self.block = False  # a live feed never makes the show wait, whatever the caller's default
        opts = spec.options
        self.name = spec.name
        self.send_alpha = bool(opts["alpha"])
        self.groups = opts["groups"]
        self.unavailable: str | None = None  # why nothing is sent (the library did not load); not a failure: exit 0
        self._ndi: ModuleType | None = None
        self._sender = None
        self.sent = 0  # frames handed to the SDK (worker thread)
        self._structs: list = []        # two VideoFrameV2 structs, used in turn (see _encode)
        self._held: list = [None, None]  # the pixels each struct points at, alive until the SDK is done
        try:
            self._ndi = load_binding(opts["ip"])
        except NdiUnavailable as exc:
            self.unavailable = str(exc)
            log.error("output %s cannot start: %s; the show goes on without it", spec.url, exc)
            return
        self._open_sender()

    def _open_sender(self) -> None:
        ndi = self._ndi
        create = ndi.SendCreate()
        create.ndi_name = self.name
        if self.groups:
            create.groups = self.groups
        create.clock_video = False  # the show's clock paces the frames; the SDK must not wait on its own
        create.clock_audio = False
        sender = ndi.send_create(create)
        if sender is None:
            raise OutputError(f"{self.url}: the NDI library could not create the sender {self.name!r}")
        self._sender = sender
        fourcc = ndi.FOURCC_VIDEO_TYPE_RGBA if self.send_alpha else ndi.FOURCC_VIDEO_TYPE_RGBX
        for _ in range(2):
            vf = ndi.VideoFrameV2()
            vf.FourCC = fourcc
            vf.frame_rate_N, vf.frame_rate_D = self.fps.numerator, self.fps.denominator
            vf.frame_format_type = ndi.FRAME_FORMAT_TYPE_PROGRESSIVE
            self._structs.append(vf)

    @property
    def source_name(self) -> str | None:
        """The name receivers list, ``HOST (NAME)`` (None when nothing is sent)."""
        if self._sender is None:
            return None
        return self._ndi.send_get_source_name(self._sender).ndi_name

    def write(self, frame: np.ndarray | None, info=None) -> bool:
        if self.unavailable is not None:
            if info is None or not info.repeated:
                self._check(frame)
            return False  # nothing to send to: not a drop of a live sender
        return super().write(frame, info)

    @staticmethod
    def frame_timecode(info) -> int:
        """The NDI timecode of a slot (100 ns units): its SMPTE timecode (the pump's `FrameInfo`: the
        wall clock at the show's first slot or ``--timecode``), as a time of day."""
        return ndi_timecode(info.tc_frames, info.rate)

    def pixels(self, frame: np.ndarray) -> np.ndarray:
        """What goes to the SDK for `frame`: its straight RGBA as is, or without a key its colour over black."""
        if not self.send_alpha and self.alpha:
            return premultiplied_rgba(frame)  # colour over black; the X byte is ignored
        return frame

    def _write(self, frame: np.ndarray, info, source) -> None:
        """Each new picture of the show, sent at once; a repeated slot (the show dropped it) is not sent:
        a live receiver shows the last frame until the next, and resending would only add delay."""
        if info.repeated:
            return
        # The asynchronous send returns at once and the SDK reads the pixels (and the frame's
        # metadata string) until the next send returns; so two structs are used in turn, each
        # holding its pixels, and a struct is refilled only after the send that followed it.
        turn = self.sent & 1  # by sends, not by slot: dropped slots must not make a struct come twice
        vf = self._structs[turn]
        pixels = np.ascontiguousarray(self.pixels(frame))
        vf.data = pixels
        vf.timecode = self.frame_timecode(info)
        vf.metadata = f'<mimesys frame="{info.slot}"/>'
        self._held[turn] = pixels
        self._ndi.send_send_video_async_v2(self._sender, vf)
        self.sent += 1

    def _flush(self) -> None:
        if self._sender is not None:
            self._ndi.send_send_video_async_v2(self._sender, None)  # waits until the SDK has let go of the last frame
            self._ndi.send_destroy(self._sender)
            self._sender = None
            self._held = [None, None]

    def _finish(self) -> list[Path]:
        self._flush()
        return []

    def _discard(self) -> None:
        self._flush()
