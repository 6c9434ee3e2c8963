"""The director's journey: a real `mimesys perform --control ... --record main.mcap`, steered with
python-osc's plain client as any OSC tool would, then read back from the takes it wrote.

Every cue must be seen in the recorded weights (``/mimesys/weights`` of the take): an expression on
each trigger kind (a MIDI note, a window key, a threshold, "control"), ``/mimesys/neutral``, and
pattern addresses; a punch-in/out beside ``--record`` gives a second complete take while the main
one covers the whole show; a face tracker handed back reaches the live value within its release
plus one frame while a MIDI fader handed back waits for the fader.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.journeys.journey import ROOT, Perform, Weights, control_times, mimesys, read_take

pytestmark = [pytest.mark.slow, pytest.mark.devices]
pytest.importorskip("mcap")
pytest.importorskip("pythonosc")
from pythonosc.udp_client import SimpleUDPClient  # noqa: E402

FPS = 30.0
# the bundled Frog mapping, copied to edit (the README's `cp .../mapping.toml my-frog.toml`), plus
# an expression on each trigger kind the Frog does not use ...
EXPRESSIONS = """
[[expression]]
name = "wink"
weights = { noseSneerLeft = 0.7 }
trigger = "key:w"
attack = 0.1
release = 0.1

[[expression]]
name = "grin"
weights = { brow_knit = 0.5 }
trigger = "glove.index > 2"
attack = 0.1
release = 0.1

[[expression]]
name = "shout"
weights = { eyeWideLeft = 0.8 }
trigger = "control"
attack = 0.1
release = 0.1
"""
# ... or a fader (the nanoKONTROL2's first slider, CC 0) on a motion nothing else drives, and a
# second motion on the same fader that nobody overrides: what the fader does, seen in the weights
FADER = """
[[motion]]
name = "brow_knit"
input = "desk.cc.1.0"

[[motion]]
name = "mouthRollUpper"
input = "desk.cc.1.0"
"""


def my_frog(tmp_path, extra: str) -> str:
    text = (ROOT / "rigs" / "frog" / "mapping.toml").read_text(encoding="utf-8")
    (tmp_path / "my-frog.toml").write_text(text + extra, encoding="utf-8")
    return "my-frog.toml"


def frame_at(take: dict, t0: int, t1: int | None = None) -> list:
    """The recorded frames logged in [t0, t1)."""
    return [(t, f) for t, f in take["frames"] if t >= t0 and (t1 is None or t < t1)]


@pytest.fixture(scope="module")
def module_weights():
    w = Weights()
    yield w
    w.close()


@pytest.fixture(scope="module")
def directed(tmp_path_factory, module_weights):
    """One show, directed through every cue; yields (take, punched take, the process, the cues sent)."""
    tmp_path = tmp_path_factory.mktemp("director")
    weights = module_weights
    argv = mimesys() + ["perform", "frog", "--mapping", my_frog(tmp_path, EXPRESSIONS), "--input", "glove=sim://glove?seed=4",
                        "--control", "osc://127.0.0.1:0", "--record", "main.mcap", "--output", weights.url,
                        "--fps", str(FPS)]
    cues = []

    def cue(address, value, motion, expect, tol=1e-6):
        director.send_message(address, value)
        cues.append((address, value, motion, expect))
        show.until(lambda: weights.near(motion, expect, tol), 30, f"{address} {value}: {motion} at {expect}")

    with Perform(argv, tmp_path) as show:
        director = SimpleUDPClient("127.0.0.1", show.ports("control")["control"])   # as the show bound it
        show.until(lambda: weights.frame > 10, what="frames")
        for name, motion, value in (("happy", "mouth_grin", 0.3), ("wink", "noseSneerLeft", 0.7),
                                    ("grin", "brow_knit", 0.5), ("shout", "eyeWideLeft", 0.8)):
            cue(f"/mimesys/expression/{name}", 1.0, motion, value)   # note, key, threshold, control
            cue(f"/mimesys/expression/{name}", 0.0, motion, 0.0)
        cue("/mimesys/expression/{wink,shout}", 1.0, "eyeWideLeft", 0.8)
        show.until(lambda: weights.near("noseSneerLeft", 0.7))
        cue("/mimesys/motion/eyeWide?ight", 0.5, "eyeWideRight", 0.5)
        cue("/mimesys/expression/*", 0.0, "noseSneerLeft", 0.0)
        cue("/mimesys/motion/eyeWide[A-Z]ight", -1.0, "eyeWideRight", 0.0)
        director.send_message("/mimesys/record", "start")                # punch in beside main.mcap
        show.until(lambda: (tmp_path / "main-002.mcap").exists(), what="the punched-in take")
        show.until(lambda: abs(weights.now.get("jawOpen", 0)) > 0.01, what="the glove moving the jaw")
        cue("/mimesys/neutral", 1, "jawOpen", 0.0, tol=0.0)
        frame = weights.frame
        show.until(lambda: weights.frame > frame + FPS, what="a second at rest")
        director.send_message("/mimesys/neutral", 0)
        show.until(lambda: abs(weights.now.get("jawOpen", 0)) > 0.01, what="the jaw live again")
        director.send_message("/mimesys/record", "stop")                 # punch out; main.mcap goes on
        frame = weights.frame
        show.until(lambda: weights.frame > frame + FPS, what="a second after the punch-out")
        assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    yield read_take(tmp_path / "main.mcap"), read_take(tmp_path / "main-002.mcap"), show, cues


def test_every_cue_of_the_plain_osc_client_is_seen_in_the_recorded_weights(directed):
    """Catches: a director message accepted and answered but without effect on the take's weights:
    an expression whose trigger is a note, a key or a threshold (only "control" ones used to listen),
    neutral, or a pattern address taken for an unknown name."""
    take, _, _, cues = directed
    expected = {"/mimesys/expression/{wink,shout}": "expression.shout", "/mimesys/expression/*": "expression.wink",
                "/mimesys/motion/eyeWide?ight": "motion.eyeWideRight",
                "/mimesys/motion/eyeWide[A-Z]ight": "motion.eyeWideRight", "/mimesys/neutral": "neutral"}
    after = 0
    for address, value, motion, want in cues:
        channel = expected.get(address) or address[len("/mimesys/"):].replace("/", ".")
        sent = [t for t, v in control_times(take, channel) if t > after and abs(v - value) < 1e-6]
        assert sent, f"{address} {value} is not in the take's control channel {channel}"
        t = sent[0]
        seen = [f["weights"][motion] for _, f in frame_at(take, t)]
        assert seen and min(abs(w - want) for w in seen[: int(2 * FPS)]) < 1e-6, \
            f"{address} {value}: {motion} never reached {want} in the take within 2 s"
        after = t


def test_neutral_rests_every_motion_over_its_release_and_holds(directed):
    """Catches: /mimesys/neutral leaving live motions moving, jumping, or not holding until 0."""
    take = directed[0]
    (on, _), (off, _) = control_times(take, "neutral")
    resting = frame_at(take, on + int(0.3e9) + 1, off)
    assert len(resting) > FPS * 0.9
    assert all(not any(f["weights"].values()) for _, f in resting)
    before = frame_at(take, on - int(0.2e9), on)
    assert any(abs(f["weights"]["jawOpen"]) > 0.01 for _, f in before)       # it was moving
    easing = [f["weights"]["jawOpen"] for _, f in frame_at(take, on, on + int(0.3e9))]
    assert any(0 < abs(w) < abs(before[-1][1]["weights"]["jawOpen"]) for w in easing)  # eased, not cut


def test_a_punch_in_beside_record_gives_two_complete_takes_the_main_one_the_whole_show(directed):
    """Catches: /mimesys/record start ignored while --record's take is open, or the next stop ending the
    main take mid-show while the CLI prints "wrote"."""
    take, punched, show, _ = directed
    assert "wrote main.mcap" in show.out and "wrote main-002.mcap" in show.out, show.out
    total = int(re.search(r"perform: (\d+) frames", show.out).group(1))
    main_frames = [f["frame"] for _, f in take["frames"]]
    assert len(main_frames) == total and main_frames[0] == 0             # every frame of the show
    punched_frames = [f["frame"] for _, f in punched["frames"]]
    assert len(punched_frames) > FPS * 1.5
    i = main_frames.index(punched_frames[0])
    assert main_frames[i:i + len(punched_frames)] == punched_frames      # one stretch of the show, whole
    assert len(main_frames) > i + len(punched_frames) + FPS * 0.9        # and the show went on after it
    main_weights = {f["frame"]: f["weights"] for _, f in take["frames"]}
    assert all(f["weights"] == main_weights[f["frame"]] for _, f in punched["frames"])
    assert punched["show"] and punched["show"][0][1]["motions"] == take["show"][0][1]["motions"]
    # the same samples between its first and last frame (each take has its own clock offset: compare the
    # batches, each take's span in its own log time)
    main_t = {f["frame"]: t for t, f in take["frames"]}
    spans = ((take, main_t[punched_frames[0]], main_t[punched_frames[-1]]),
             (punched, punched["frames"][0][0], punched["frames"][-1][0]))
    for alias in ("glove", "control"):
        main_part, punch_part = ([b for t, b in t_["samples"][alias] if t0 <= t <= t1] for t_, t0, t1 in spans)
        assert punch_part == main_part and len(main_part) > (FPS if alias == "glove" else 0), alias


class StillFace:
    """A face tracker app holding one expression: VMC ``jawOpen`` = value, 60 bundles a second."""

    def __init__(self, port: int, value: float):
        import threading

        self.client = SimpleUDPClient("127.0.0.1", port)
        self.value = value
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
        from pythonosc.osc_message_builder import OscMessageBuilder

        while not self._stop.wait(1 / 60):
            bundle = OscBundleBuilder(IMMEDIATELY)
            val = OscMessageBuilder("/VMC/Ext/Blend/Val")
            val.add_arg("jawOpen")
            val.add_arg(self.value)
            bundle.add_content(val.build())
            bundle.add_content(OscMessageBuilder("/VMC/Ext/Blend/Apply").build())
            self.client.send(bundle.build())

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(2)


def test_a_face_handed_back_eases_to_the_live_value_and_a_fader_handed_back_waits_for_it(tmp_path, jack, weights):
    """Catches: soft takeover applied to a face tracker (the jaw stays at the director's 0.9 until the
    performer's jaw happens to cross it: forever, for a face held still), an ease slower than the
    entry's release, or a fader that jumps back instead of being picked up where it is."""
    mido, env = jack
    argv = mimesys() + ["perform", "frog", "--mapping", my_frog(tmp_path, FADER),
                        "--input", "face=vmc://127.0.0.1:0", "--input", "desk=midi://nanoKONTROL2",
                        "--control", "osc://127.0.0.1:0", "--record", "handback.mcap", "--output", weights.url,
                        "--fps", str(FPS)]
    desk = mido.open_output("nanoKONTROL2", virtual=True)

    def fader(value: int) -> None:
        desk.send(mido.Message("control_change", channel=0, control=0, value=value))

    try:
        with Perform(argv, tmp_path, env) as show, StillFace(show.ports("face")["face"], 0.45):
            director = SimpleUDPClient("127.0.0.1", show.ports("control")["control"])   # as the show bound it
            show.until(lambda: weights.frame > 10 and weights.now.get("jawOpen", 0) > 0.1, what="the face")
            fader(25)
            show.until(lambda: weights.near("mouthRollUpper", 25 / 127), what="the fader")
            frame = weights.frame
            show.until(lambda: weights.frame > frame + 2 * FPS, what="the face's filter settling")
            live = weights.now["jawOpen"]
            director.send_message("/mimesys/motion/jawOpen", 0.9)
            director.send_message("/mimesys/motion/brow_knit", 0.9)
            show.until(lambda: weights.near("jawOpen", 0.9) and weights.near("brow_knit", 0.9), what="held")
            director.send_message("/mimesys/motion/jawOpen", -1.0)
            director.send_message("/mimesys/motion/brow_knit", -1.0)
            show.until(lambda: weights.near("jawOpen", live, 1e-5), what="the face back to live")
            fader(64)
            show.until(lambda: weights.near("mouthRollUpper", 64 / 127), what="the fader moved")
            assert weights.near("brow_knit", 0.9)
            fader(127)                                           # past the held 0.9: picked up
            show.until(lambda: weights.near("brow_knit", 1.0), what="the fader picking up brow_knit")
            assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    finally:
        desk.close()
    take = read_take(tmp_path / "handback.mcap")
    release = 0.3                                                # the Frog's jawOpen entry: the default
    (held_at, _), (back_at, _) = control_times(take, "motion.jawOpen")
    live = frame_at(take, held_at - int(0.5e9), held_at)
    value = live[-1][1]["weights"]["jawOpen"]
    assert all(abs(f["weights"]["jawOpen"] - value) < 1e-6 for _, f in live)  # a face held still, filter settled
    after = frame_at(take, back_at)
    i = next(k for k, (t, _) in enumerate(after) if t >= back_at + int(release * 1e9))
    easing = [f["weights"]["jawOpen"] for _, f in after[:i]]
    assert easing and all(value + 1e-6 < w < 0.9 for w in easing[1:])  # on its way, never stuck at 0.9
    assert all(abs(f["weights"]["jawOpen"] - value) < 1e-6 for _, f in after[i:])  # live from release on
    reach = (after[i][0] - back_at) / 1e9
    period = (after[i][0] - after[i - 1][0]) / 1e9
    print(f"\nface hand-back: live {value:.6f} reached {reach * 1000:.1f} ms after the hand-back "
          f"(release {release * 1000:.0f} ms, that frame {period * 1000:.1f} ms after the one before)")
    assert reach <= release + period + 1e-9

    (_, _), (fader_back, _) = control_times(take, "motion.brow_knit")
    crossed = next(t for t, batch in take["samples"]["desk"] for s in batch
                   if s["channel"] == "cc.1.0" and s["value"] == 1.0)
    waiting = frame_at(take, fader_back, crossed)
    assert len(waiting) > FPS * 0.3
    assert {f["weights"]["brow_knit"] for _, f in waiting} == {np.float32(0.9).item()}  # held, float32 as sent
    assert any(abs(f["weights"]["mouthRollUpper"] - 64 / 127) < 1e-12 for _, f in waiting)  # while the fader moved
    assert all(f["weights"]["brow_knit"] == 1.0 for _, f in frame_at(take, crossed + 1))
