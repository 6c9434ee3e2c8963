"""Wire-level network and MIDI performers: a synthetic performer streamed as a real device would.

- `UdpPerformer("face", "vmc://127.0.0.1:39539")`: a face tracker app (VMC Blend/Val
  bundles + Apply); ``"tracker"`` sends ``/VMC/Ext/Bone/Pos Head``; an ``osc://``
  target gets generic OSC (``/glove/index`` ...).
- `JackMidiDesk("mimesys-desk")`: a fader desk on a virtual (JACK) MIDI port,
  sending the glove channels as 14-bit CC pairs on CC 1..5 (+33..37): read it
  with ``midi://mimesys-desk?hires=1-5``.
- `NANOKONTROL2`: a Korg nanoKONTROL2's factory CC layout (control -> CC), which
  uses CC 32-63 as ordinary buttons.

Both run one thread at `rate` frames per second and count what they sent.
"""

from __future__ import annotations

import threading
import time

from ..outputs import open_output
from .performer import Performer


class _Paced:
    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.sent = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self):
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2)
        self._close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self._stop.is_set():
            k = self.sent
            self._frame(k, k / self.rate)
            self.sent = k + 1
            self._stop.wait(max(0.0, t0 + (k + 1) / self.rate - time.monotonic()))

    def _frame(self, k: int, t: float) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        pass


class UdpPerformer(_Paced):
    """Streams a `Performer` to an ``osc://`` or ``vmc://`` URL."""

    def __init__(self, kind: str, url: str, rate: float = 60.0, seed: int = 0, alias: str = "") -> None:
        super().__init__(rate)
        self.performer = Performer(kind, seed)
        self.sender = open_output(url)
        self.alias = alias or kind
        self.vmc = url.startswith("vmc:")

    def _frame(self, k: int, t: float) -> None:
        from ..base import Sample

        vals = self.performer.values(t)
        if self.vmc and self.performer.kind == "tracker":
            from .performer import unity_quaternion

            qx, qy, qz, qw = unity_quaternion(*self.performer.angles(t))
            vals = {"Head.px": vals["s1.x"], "Head.py": vals["s1.y"], "Head.pz": vals["s1.z"],
                    "Head.qx": qx, "Head.qy": qy, "Head.qz": qz, "Head.qw": qw}
        samples = [Sample(ch, v, 0) for ch, v in vals.items()]
        self.sender.send_messages(self.sender.messages(self.alias, samples))

    def _close(self) -> None:
        self.sender.close()


NANOKONTROL2 = {
    # factory scene, CC mode, global MIDI channel 1 (Korg's parameter guide); buttons send 127 / 0
    **{f"slider{k + 1}": k for k in range(8)},
    **{f"knob{k + 1}": 16 + k for k in range(8)},
    **{f"solo{k + 1}": 32 + k for k in range(8)},
    **{f"mute{k + 1}": 48 + k for k in range(8)},
    **{f"rec{k + 1}": 64 + k for k in range(8)},
    "track_prev": 58, "track_next": 59, "cycle": 46, "marker_set": 60, "marker_prev": 61,
    "marker_next": 62, "rewind": 43, "forward": 44, "stop": 42, "play": 41, "record": 45,
}


class JackMidiDesk(_Paced):
    """A virtual MIDI output port (JACK with MIDO_BACKEND=...UNIX_JACK) moving five faders."""

    def __init__(self, name: str = "mimesys-desk", rate: float = 100.0, seed: int = 0) -> None:
        super().__init__(rate)
        import mido

        self.mido = mido
        self.port = mido.open_output(name, virtual=True)
        self.performer = Performer("glove", seed)

    def _frame(self, k: int, t: float) -> None:
        vals = list(self.performer.values(t).values())[:5]
        for i, v in enumerate(vals):
            raw = min(16383, int(v * 16383))
            self.port.send(self.mido.Message("control_change", control=1 + i, value=raw >> 7))
            self.port.send(self.mido.Message("control_change", control=33 + i, value=raw & 0x7F))

    def _close(self) -> None:
        self.port.close()
