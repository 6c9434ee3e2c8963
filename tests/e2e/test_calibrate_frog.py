"""The README's calibration commands on the bundled Frog, with a 5DT glove on a pty (real processes, real bytes)."""

from __future__ import annotations

import math
import shutil
import threading
import time

import pytest

from devices.sim.network import _Paced
from tests.helpers import udp_port
from tests.procs import Lines, mimesys, poll, recorded_frames, show_ports, stop

pytestmark = [pytest.mark.devices, pytest.mark.slow]

SPANS = {"thumb": (0.20, 0.70), "index": (0.10, 0.90), "middle": (0.30, 0.60), "ring": (0.25, 0.75),
         "little": (0.15, 0.80)}
Q = 1 / 255  # the glove's resolution


class Puppeteer:
    """A hand that rests (each finger at the bottom of its span) until told the range phase began, then opens
    and closes every finger through its span; `hold` keeps each finger at a fraction of its span."""

    kind = "glove"

    def __init__(self) -> None:
        self.mode, self.t0, self.at = "rest", 0.0, 0.0

    def range_phase(self) -> None:
        self.mode, self.t0 = "range", time.monotonic()

    def hold(self, at: float) -> None:
        self.mode, self.at = "hold", at

    def values(self, t: float) -> dict:
        out = {"pitch": 90.0, "roll": 90.0}
        for k, (name, (lo, hi)) in enumerate(SPANS.items()):
            if self.mode == "rest":
                f = 0.0
            elif self.mode == "range":
                f = 0.5 - 0.5 * math.cos(2 * math.pi * (0.7 + 0.15 * k) * (time.monotonic() - self.t0))
            else:
                f = self.at
            out[name] = lo + (hi - lo) * f
        return out


@pytest.fixture
def held_port():
    """A UDP port held bound here for the whole test: a weight output the test does not read goes there."""
    with udp_port() as (_, port):
        yield port


def test_readme_calibrate_frog_with_a_glove_then_perform_with_the_profile(tmp_path, held_port):
    """Catches: `mimesys calibrate frog --input glove=...` failing with "no [[motion]] entry reads only glove"
    (the Frog's entries read max(glove.x, face.y)), spans written somewhere perform --profile does not read
    them, the shared entries' ranges changed (they would re-map the face too), the wrist's angles
    calibrated as 0..1 spans, and the profile not applied in the show: a thumb at the performer's full bend
    (0.7) must open the jaw fully (uncalibrated it reads 0.7 of 0..1: 0.89 through the entry's curve)."""
    pytest.importorskip("serial")
    pytest.importorskip("tomlkit")
    import tomllib

    from devices.sim.serial import PtyDevice
    from runtime.rig import load_rig

    rig = load_rig("frog")
    shutil.copyfile(rig.directory / "mapping.toml", tmp_path / "my-frog.toml")   # the README's cp
    original = (tmp_path / "my-frog.toml").read_text()
    link = str(tmp_path / "ttyUSB0")
    glove = PtyDevice("5dt", link, rate=100)
    hand = glove.performer = Puppeteer()
    with glove.start():
        # mimesys calibrate frog --mapping my-frog.toml --input glove=serial:///dev/ttyUSB0?protocol=5dt \
        #     --rest 3 --range 8 --profile anna
        proc = mimesys("calibrate", "frog", "--mapping", "my-frog.toml", "--input",
                       f"glove=serial://{link}?protocol=5dt", "--rest", "3", "--range", "8", "--profile", "anna",
                       cwd=tmp_path)
        err = Lines(proc.stderr)
        try:
            err.wait(lambda ln: ln.startswith("RANGE:"), 180)
            hand.range_phase()
            assert proc.wait(60) == 0, err.rest()
        finally:
            if proc.poll() is None:
                proc.kill()
        out, log = proc.stdout.read(), err.rest()
        assert "calibrate: wrote" in out and "glove.thumb: [" in out
        assert "glove.roll (an angle or a position) is read with other devices" in log
        assert "glove.pitch (an angle or a position)" in log and "warning" not in log
        text = (tmp_path / "my-frog.toml").read_text()
        assert text.startswith(original) and (tmp_path / "my-frog.toml.bak").read_text() == original
        spans = tomllib.loads(text)["profiles"]["anna"]["calibration"]["glove"]
        assert set(spans) == set(SPANS)
        for name, (lo, hi) in SPANS.items():
            got_lo, got_hi = spans[name]
            assert abs(got_lo - lo) <= 0.02 * (hi - lo) + Q and abs(got_hi - hi) <= 0.02 * (hi - lo) + Q, name
        assert set(tomllib.loads(text)["profiles"]["anna"]) == {"calibration"}   # no shared entry's range

        # mimesys perform frog --mapping my-frog.toml --profile anna ...  (the face there, silent)
        take = tmp_path / "anna.mcap"
        hand.hold(1.0)
        show = mimesys("perform", "frog", "--mapping", "my-frog.toml", "--profile", "anna", "--input",
                       f"glove=serial://{link}?protocol=5dt", "--input", "face=vmc://127.0.0.1:0",
                       "--output", f"osc://127.0.0.1:{held_port}", "--record", str(take), "--quiet",
                       "--no-reload", cwd=tmp_path)
        try:
            show_ports(Lines(show.stderr), "face")   # the show runs, its (silent) face bound

            def jaw() -> float:
                return max((f["weights"]["jawOpen"] for f in recorded_frames(take)[-30:]), default=0.0)

            assert poll(lambda: jaw() > 0.99, 20, every=0.2), jaw()
        finally:
            assert stop(show) == 0


class VmcFace(_Paced):
    """A VMC face sender (python-osc's plain client, 60 frames a second): jawOpen at `jaw`; `sweep()` opens
    it from 0.2 to 0.77 (held there a moment) and back over a second, then sets `swept`."""

    def __init__(self, port: int) -> None:
        from pythonosc.udp_client import SimpleUDPClient

        super().__init__(60.0)
        self.client = SimpleUDPClient("127.0.0.1", port)
        self.jaw = 0.2
        self.sweep_from: int | None = None
        self.swept = threading.Event()

    def sweep(self) -> None:
        self.swept.clear()
        self.sweep_from = self.sent

    def _frame(self, k: int, t: float) -> None:
        if self.sweep_from is not None:
            f = (k - self.sweep_from) / 60.0
            self.jaw = 0.2 + 0.57 * min(1.0, max(0.0, 2.5 * min(f, 1.0 - f)))  # up 0.4 s, 0.77 for 0.2, down
            if f >= 1.0:
                self.jaw, self.sweep_from = 0.2, None
                self.swept.set()
        self.client.send_message("/VMC/Ext/Blend/Val", ["jawOpen", self.jaw])
        self.client.send_message("/VMC/Ext/Blend/Apply", [])


def test_in_show_calibration_of_a_vmc_face_calibrates_its_arkit_channels(tmp_path, held_port):
    """Catches /mimesys/calibrate/face leaving the [auto] ARKit entries out ('face did not move' while jawOpen
    moved 0.2 -> 0.77): the face's span must be written under [calibration.face], reloaded, and then open the
    jaw fully at 0.77 and halfway at the middle of the span."""
    pytest.importorskip("pythonosc")
    pytest.importorskip("tomlkit")
    import tomllib

    from pythonosc.udp_client import SimpleUDPClient

    from tests.procs import StateClient

    mapping = tmp_path / "face.toml"
    mapping.write_text('[devices]\nface = "vmc://127.0.0.1:0"\n\n[auto]\nface = "arkit"\n')
    take = tmp_path / "face.mcap"
    show = mimesys("perform", "frog", "--mapping", str(mapping), "--control", "osc://127.0.0.1:0",
                   "--output", f"osc://127.0.0.1:{held_port}", "--record", str(take), "--fps", "30", "--quiet")
    err = Lines(show.stderr)

    def jaw() -> float:
        return next((f["weights"]["jawOpen"] for f in reversed(recorded_frames(take))), -1.0)

    try:
        ports = show_ports(err, "face", "control")   # as the show bound them
        port, ctl = ports["face"], ports["control"]
        director, state = SimpleUDPClient("127.0.0.1", ctl), StateClient(ctl)
        with VmcFace(port) as face:
            assert poll(lambda: abs(jaw() - 0.2) < 1e-3, 20, every=0.1)        # uncalibrated: 0.2 reads 0.2
            director.send_message("/mimesys/calibrate/face", "start")
            assert state.frames_after(3)                                        # the capture runs
            face.sweep()
            assert face.swept.wait(10)
            assert state.frames_after(3)                                        # back at 0.2, in the capture
            director.send_message("/mimesys/calibrate/face", "stop")
            assert poll(lambda: "[calibration.face]" in mapping.read_text(), 10, every=0.05)
            face.jaw = 0.77
            assert poll(lambda: jaw() > 0.99, 20, every=0.1), jaw()           # reloaded: 0.77 is the full span
            face.jaw = 0.485
            assert poll(lambda: abs(jaw() - 0.5) < 0.01, 10, every=0.1), jaw()
    finally:
        assert stop(show) == 0
    state.close()
    spans = tomllib.loads(mapping.read_text())["calibration"]["face"]
    assert spans == {"jawOpen": [pytest.approx(0.2, abs=1e-4), pytest.approx(0.77, abs=1e-4)]}
    log = err.rest()
    assert "calibrated face: face.jawOpen: [" in log and "did not move" not in log
