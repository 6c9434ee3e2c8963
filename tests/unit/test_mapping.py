"""Mapping maths and behaviour: curves, ranges, deadzone, gain, clamp, fresh, loss easing, ARKit, angles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from devices.base import ChannelStore, Sample
from runtime.show.curves import Curve, CurveBank, SpecError, parse_curve
from runtime.show.mapping import parse_mapping

S = 1_000_000_000  # ns per second
PATH = {"numba": True}


@pytest.fixture(autouse=True, params=["numba", "numpy"])
def evaluator(request):
    """Every test here runs on the compiled kernels and on the numpy path: both must give these weights."""
    PATH["numba"] = request.param == "numba"
    yield request.param


class Show:
    """A mapping, its state and a ChannelStore on a hand-driven clock (seconds)."""

    def __init__(self, text: str, names, clamps=None, stale: dict | None = None, aliases=None) -> None:
        self.mapping = parse_mapping(text, names, clamps=clamps, aliases=aliases)
        self.state = self.mapping.state(use_numba=PATH["numba"])
        assert self.state._numba == PATH["numba"]
        self.now = 0
        self.store = ChannelStore(clock=lambda: self.now)
        for alias in self.mapping.devices:
            self.store.set_stale_after(alias, (stale or {}).get(alias))
        self.names = list(names)

    def send(self, alias: str, t: float, values: dict) -> None:
        self.store.update(alias, [Sample(k, v, round(t * S)) for k, v in values.items()])

    def frame(self, t: float) -> dict:
        self.now = round(t * S)
        w = self.state.evaluate(self.store.snapshot())
        assert w.dtype == np.float64 and w.shape == (len(self.names),) and np.isfinite(w).all()
        return dict(zip(self.names, w.tolist()))


def entries(*bodies: str, devices='g = "osc://127.0.0.1:9000"') -> str:
    out = f"[devices]\n{devices}\n"
    for i, body in enumerate(bodies):
        out += f'[[motion]]\nname = "m{i}"\n{body}\n'
    return out


# -- curves, range, deadzone, gain, clamp ----------------------------------------

def test_curves_closed_forms():
    """Catches a wrong smoothstep, gamma applied as 1/G, or point curves off between or beyond knots."""
    u = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 0.1, 0.4, 0.6])
    bank = CurveBank([Curve("linear"), Curve("smoothstep"), parse_curve("gamma:2"), parse_curve("gamma:0.5"),
                      parse_curve("points:0,0;0.5,0.8;1,1"), parse_curve("points:0.2,0.1;0.6,0.9"),
                      parse_curve("points: 0 , 1 ; 1 , 0 ;"), Curve("smoothstep")])
    got = bank.apply(u)
    want = [0.0, 0.15625, 0.25, math.sqrt(0.75), 1.0, 0.1, 0.6, 0.648]
    assert got == pytest.approx(want, rel=1e-15, abs=1e-15)
    row = lambda spec, xs: CurveBank([parse_curve(spec)] * len(xs)).apply(np.array(xs, dtype=float))  # noqa: E731
    assert row("points:0,0;0.5,0.8;1,1", [0, 0.25, 0.5, 0.75, 1]) == pytest.approx([0, 0.4, 0.8, 0.9, 1])
    assert row("points:0.2,0.1;0.6,0.9", [0, 0.2, 0.3, 0.6, 1]) == pytest.approx([0.1, 0.1, 0.3, 0.9, 0.9])
    assert row("points:0,0;0.1,1;0.2,0;0.3,1", [0.05, 0.15, 0.25, 0.3]) == pytest.approx([0.5, 0.5, 0.5, 1])


@pytest.mark.parametrize("spec, offset, words", [
    ("cubic", 0, "unknown curve"), ("gamma", 0, "gamma:G"), ("gamma:0", 6, "> 0"), ("gamma:x", 6, "not a number"),
    ("points:0,0", 7, "at least two"), ("points:0,0;0,1", 11, "increase strictly"),
    ("points:0,0;1", 11, "'x,y'"), ("points:0,0;1,y", 13, "not a number"), ("linear:2", 0, "unknown curve"),
])
def test_curve_spec_errors(spec, offset, words):
    """Catches bad curve specs accepted (a flat 'points' or gamma 0) or reported at the wrong character."""
    with pytest.raises(SpecError) as info:
        parse_curve(spec)
    assert info.value.offset == offset and words in info.value.message


def test_pipeline_range_deadzone_curve_gain_clamp():
    """Catches stages in another order (deadzone before range, gain before curve, clamp not last)."""
    show = Show(entries('input = "g.a"\nrange = [0.2, 0.7]\ndeadzone = 0.2\ncurve = "gamma:2"\ngain = 1.5'),
                ["m0"], clamps=[(0.0, 1.2)])
    for k, x in enumerate([0.0, 0.2, 0.25, 0.3, 0.45, 0.6, 0.7, 0.9, -3.0]):
        show.send("g", k, {"a": x})
        u = min(max((x - 0.2) / 0.5, 0.0), 1.0)
        want = min(1.5 * (max(u - 0.2, 0.0) / 0.8) ** 2, 1.2)
        assert show.frame(k + 0.01)["m0"] == pytest.approx(want, rel=1e-14, abs=1e-15), x


def test_reversed_range_inverts():
    """Catches a reversed range clipped to nothing or left uninverted."""
    show = Show(entries('input = "g.a"\nrange = [0.8, 0.2]'), ["m0"])
    for k, (x, w) in enumerate([(0.8, 0.0), (0.2, 1.0), (0.5, 0.5), (0.35, 0.75), (0.95, 0.0), (0.0, 1.0)]):
        show.send("g", k, {"a": x})
        assert show.frame(k)["m0"] == pytest.approx(w, abs=1e-15)


def test_clamps_default_to_the_motions_and_apply_last():
    """Catches a [0, 1] clamp where the motion allows more, an explicit clamp ignored, or gain escaping it."""
    text = entries('input = "g.a"\ngain = 3', 'input = "g.a"\ngain = 3\nclamp = [0.1, 0.6]', 'input = "g.a"\ngain = -2')
    show = Show(text, ["m0", "m1", "m2"], clamps=[(0.0, 1.25), (0.0, 2.0), (-1.5, 1.0)])
    show.send("g", 0, {"a": 0.5})
    assert show.frame(0) == pytest.approx({"m0": 1.25, "m1": 0.6, "m2": -1.0})
    show.send("g", 1, {"a": 0.01})
    assert show.frame(1) == pytest.approx({"m0": 0.03, "m1": 0.1, "m2": -0.02})
    show = Show(text, ["m0", "m1", "m2"])  # no library clamps: [0, 1]
    show.send("g", 0, {"a": 0.5})
    assert show.frame(0) == pytest.approx({"m0": 1.0, "m1": 0.6, "m2": 0.0})


def test_unmapped_motions_are_zero_and_expressions_compute():
    """Catches weights written to the wrong motion index, and operators or functions that compute something else."""
    body = ['input = "g.a + g.b * 2 - 1"\nrange = [-1, 3]', 'input = "-(g.a - g.b) / 4 + 0.5"',
            'input = "min(g.a, g.b, 0.3)"', 'input = "max(g.a, g.b)"', 'input = "abs(g.a - g.b)"',
            'input = "clamp(g.a * 3, 0.2, 0.7)"', 'input = "mix(g.a, g.b, 0.25)"', 'input = 0.375']
    names = ["free"] + [f"m{i}" for i in range(len(body))] + ["free2"]
    show = Show(entries(*body), names)
    assert show.state.driven.tolist() == [False] + [True] * len(body) + [False]
    assert np.isnan(show.state.inputs).all() and show.state.inputs.shape == (len(body),)
    a, b = 0.2, 0.9
    show.send("g", 0, {"a": a, "b": b})
    want = [0.0, (a + 2 * b - 1 + 1) / 4, -(a - b) / 4 + 0.5, 0.2, 0.9, 0.7, 0.6, a + (b - a) * 0.25, 0.375, 0.0]
    assert list(show.frame(0.001).values()) == pytest.approx(want, rel=1e-14)
    assert show.state.inputs[:2] == pytest.approx([a + 2 * b - 1, -(a - b) / 4 + 0.5])  # before range: calibration


# -- fresh, loss, release, hold --------------------------------------------------------

TWO = 'face = "vmc://127.0.0.1:39539"\nglove = "serial:///dev/ttyUSB0?protocol=5dt"'


def test_fresh_follows_device_liveness():
    """Catches fresh() that tests the channel's value instead of its device, or never switches back."""
    show = Show(entries('input = "fresh(face.jawOpen, glove.thumb)"\nrelease = 0', devices=TWO), ["m0"],
                stale={"face": 0.5, "glove": None})
    show.send("face", 0.0, {"jawOpen": 0.7})
    show.send("glove", 0.0, {"thumb": 0.2})
    assert show.frame(0.1)["m0"] == 0.7
    assert show.frame(0.45)["m0"] == 0.7          # 0.45 s after the last sample: still live
    assert show.frame(0.6)["m0"] == 0.2           # stale: the glove
    show.send("face", 0.7, {"jawOpen": 0.4})
    assert show.frame(0.71)["m0"] == 0.4          # back
    show.store.set_lost("face", True)
    assert show.frame(0.72)["m0"] == 0.2          # lost (the pty closed): the glove again
    show.store.set_lost("face", False)
    assert show.frame(0.73)["m0"] == 0.4


def test_fresh_switch_eases_over_release_even_without_new_samples():
    """Catches a switch that waits for the fallback device's next sample (a MIDI fader may never send one)."""
    show = Show(entries('input = "fresh(face.jawOpen, glove.thumb)"\nrelease = 0.2\nfilter = "one_euro"',
                        devices=TWO), ["m0"], stale={"face": 0.5, "glove": None})
    show.send("face", 0.0, {"jawOpen": 1.0})
    show.send("glove", 0.0, {"thumb": 0.2})
    assert show.frame(0.1)["m0"] == 1.0
    assert show.frame(0.6)["m0"] == 1.0           # switched at 0.6: easing starts from 1.0
    assert show.frame(0.7)["m0"] == pytest.approx(1.0 + (0.2 - 1.0) * 0.5)
    assert show.frame(0.8)["m0"] == pytest.approx(0.2)


def smooth(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * (3 - 2 * tau)


def test_release_eases_to_rest_and_back_when_the_device_returns():
    """Catches a weight frozen (or jumping to 0) on loss, and a jump back when the device returns."""
    show = Show(entries('input = "face.jawOpen"\nrelease = 0.4', devices=TWO), ["m0"], stale={"face": 0.2})
    for k in range(11):
        show.send("face", k * 0.1, {"jawOpen": 0.8})
        assert show.frame(k * 0.1 + 0.01)["m0"] == pytest.approx(0.8)
    assert show.frame(1.15)["m0"] == pytest.approx(0.8)   # 0.15 s since the last sample: live
    t1 = 1.25                                              # first stale frame
    for dt in (0.0, 0.1, 0.2, 0.3, 0.4, 0.9):
        assert show.frame(t1 + dt)["m0"] == pytest.approx(0.8 * (1 - smooth(dt / 0.4)), abs=1e-12), dt
    for k in range(6):                                     # the tracker finds the face again at t = 3
        show.send("face", 3.0 + k * 0.1, {"jawOpen": 0.6})
        assert show.frame(3.0 + k * 0.1)["m0"] == pytest.approx(0.6 * smooth(k * 0.1 / 0.4), abs=1e-12)


def test_hold_keeps_the_weight_and_eases_to_the_returning_value():
    """Catches on_loss = "hold" ignored, and the return snapping from the held weight."""
    show = Show(entries('input = "face.jawOpen"\non_loss = "hold"\nrelease = 0.5', devices=TWO), ["m0"],
                stale={"face": 0.2})
    show.send("face", 0.0, {"jawOpen": 0.8})
    show.frame(0.05)
    show.store.set_lost("face", True)
    for t in (0.1, 0.5, 2.0, 5.0):
        assert show.frame(t)["m0"] == pytest.approx(0.8)
    show.store.set_lost("face", False)
    show.send("face", 6.0, {"jawOpen": 0.3})
    for dt in (0.0, 0.25, 0.5):
        show.send("face", 6.0 + dt, {"jawOpen": 0.3})
        assert show.frame(6.0 + dt)["m0"] == pytest.approx(0.8 + (0.3 - 0.8) * smooth(dt / 0.5))


def test_rest_lies_inside_the_clamp_and_release_zero_is_immediate():
    """Catches a release to 0 below the clamp's floor, and release = 0 dividing by zero or never finishing."""
    text = entries('input = "face.jawOpen"\nclamp = [0.2, 1.0]\nrelease = 0', 'input = "face.jawOpen"', devices=TWO)
    show = Show(text, ["m0", "m1"], stale={"face": 0.1})
    show.send("face", 0.0, {"jawOpen": 0.9})
    assert show.frame(0.0) == pytest.approx({"m0": 0.9, "m1": 0.9})
    assert show.frame(0.5) == pytest.approx({"m0": 0.2, "m1": 0.9})   # m1 starts its default 0.3 s release
    assert show.frame(0.8)["m1"] == pytest.approx(0.0)


def test_an_entry_releases_only_when_all_its_devices_are_gone():
    """Catches an entry of two devices released when one of them is lost."""
    show = Show(entries('input = "max(face.jawOpen, glove.thumb)"\nrelease = 0', devices=TWO), ["m0"])
    show.send("face", 0.0, {"jawOpen": 0.3})
    show.send("glove", 0.0, {"thumb": 0.6})
    assert show.frame(0.0)["m0"] == 0.6
    show.store.set_lost("glove", True)
    assert show.frame(0.1)["m0"] == 0.6   # face still live; the glove's last value stays (use fresh() to drop it)
    show.store.set_lost("face", True)
    assert show.frame(0.2)["m0"] == 0.0


def test_entries_rest_until_their_first_sample():
    """Catches NaN or garbage weights before a device has sent anything."""
    show = Show(entries('input = "g.a"\nfilter = "one_euro"', 'input = "g.a * 2"\nclamp = [0.25, 1]'), ["m0", "m1"])
    assert show.frame(0.0) == {"m0": 0.0, "m1": 0.25}
    show.store.update("g", [Sample("other", 1.0, 10)])  # the device is live, the channel never came
    assert show.frame(0.1) == {"m0": 0.0, "m1": 0.25}


# -- non-finite input ---------------------------------------------------------------

def test_nonfinite_inputs_are_counted_once_and_never_reach_a_weight():
    """Catches NaN/inf passed through (inf clipped to 1 by the range), counted every frame, or weights reset."""
    show = Show(entries('input = "g.a"', 'input = "g.a / g.b"\nrange = [0, 10]', 'input = "g.c"'), ["m0", "m1", "m2"])
    show.send("g", 0.0, {"a": 0.4, "b": 0.5, "c": 0.1})
    assert show.frame(0.0) == pytest.approx({"m0": 0.4, "m1": 0.08, "m2": 0.1})
    show.send("g", 1.0, {"a": math.nan, "c": math.inf})
    for t in (1.0, 1.1, 1.2):
        assert show.frame(t) == pytest.approx({"m0": 0.4, "m1": 0.08, "m2": 0.1})
    assert show.state.nonfinite == 2              # two samples, however many frames saw them
    show.send("g", 2.0, {"a": 0.6, "b": 0.0, "c": -math.inf})
    assert show.frame(2.0) == pytest.approx({"m0": 0.6, "m1": 0.08, "m2": 0.1})
    assert show.state.nonfinite == 4              # -inf, and 0.6 / 0 from finite inputs


# -- ARKit by default -----------------------------------------------------------------

ARKIT_NAMES = ["jawOpen", "JawOpen", "mouthSmile_L", "MouthSmileRight", "eyeBlink_L", "EyeBlink_R", "tongueOut",
               "jaw_open", "smile"]


def test_arkit_named_motions_are_driven_with_no_entry():
    """Catches a spelling of ARKit names not recognised, or a non-ARKit motion picked up."""
    show = Show('[devices]\nface = "vmc://127.0.0.1:39539"\n', ARKIT_NAMES)
    values = {"jawOpen": 0.5, "mouthSmileLeft": 0.25, "mouthSmileRight": 0.75, "eyeBlinkLeft": 1.0,
              "eyeBlinkRight": 0.125, "tongueOut": 0.375}
    show.send("face", 0.0, values)
    assert show.frame(0.0) == {"jawOpen": 0.5, "JawOpen": 0.5, "mouthSmile_L": 0.25, "MouthSmileRight": 0.75,
                               "eyeBlink_L": 1.0, "EyeBlink_R": 0.125, "tongueOut": 0.375, "jaw_open": 0.0,
                               "smile": 0.0}
    assert show.state.driven.tolist() == [True] * 7 + [False, False]
    assert show.mapping.auto == {"face": "arkit"}


def test_explicit_entries_win_and_auto_can_be_switched_off():
    """Catches an auto entry overriding the user's own, or [auto] "off" ignored."""
    text = ('[devices]\nface = "vmc://127.0.0.1:39539"\n[[motion]]\nname = "jawOpen"\ninput = "face.jawOpen"\n'
            'gain = 0.5\n')
    show = Show(text, ["jawOpen", "tongueOut"])
    show.send("face", 0.0, {"jawOpen": 0.8, "tongueOut": 0.4})
    assert show.frame(0.0) == pytest.approx({"jawOpen": 0.4, "tongueOut": 0.4})
    show = Show(text + '[auto]\nface = "off"\n', ["jawOpen", "tongueOut"])
    show.send("face", 0.0, {"jawOpen": 0.8, "tongueOut": 0.4})
    assert show.frame(0.0) == pytest.approx({"jawOpen": 0.4, "tongueOut": 0.0})


def test_auto_default_is_face_capable_devices_and_several_faces_take_the_live_maximum():
    """Catches a glove or MIDI desk auto-driving face shapes, and a lost face's stale value kept in the max."""
    text = ('[devices]\nglove = "serial:///dev/ttyUSB0?protocol=5dt"\ndesk = "midi://nano"\n'
            'face = "vmc://127.0.0.1:39539"\nphone = "livelink://127.0.0.1:11111"\n')
    show = Show(text, ["jawOpen"])
    assert show.mapping.auto == {"glove": "off", "desk": "off", "face": "arkit", "phone": "arkit"}
    show.send("face", 0.0, {"jawOpen": 0.9})
    show.send("phone", 0.0, {"jawOpen": 0.3})
    assert show.frame(0.0) == pytest.approx({"jawOpen": 0.9})
    show.store.set_lost("face", True)
    assert show.frame(0.1) == pytest.approx({"jawOpen": 0.9})  # eases over the default 0.3 s ...
    assert show.frame(0.5) == pytest.approx({"jawOpen": 0.3})  # ... to the phone's value
    explicit = Show(text + '[auto]\nglove = "arkit"\n', ["jawOpen"])
    assert explicit.mapping.auto == {"glove": "arkit", "desk": "off", "face": "off", "phone": "off"}
    cli = Show('[devices]\nglove = "sim://glove"\n', ["jawOpen"], aliases={"cam": "vmc://127.0.0.1:5"})
    assert cli.mapping.devices == {"glove": "sim://glove", "cam": "vmc://127.0.0.1:5"}
    assert cli.mapping.auto == {"glove": "off", "cam": "arkit"}


def test_explicit_inputs_accept_every_arkit_spelling():
    """Catches 'face.mouthSmile_L' reading nothing although the decoder stores 'mouthSmileLeft'."""
    show = Show(entries('input = "face.mouthSmile_L"', 'input = "face.EyeBlinkRight"', devices=TWO), ["m0", "m1"])
    show.send("face", 0.0, {"mouthSmileLeft": 0.25, "eyeBlinkRight": 0.5})
    assert show.frame(0.0) == {"m0": 0.25, "m1": 0.5}
    assert show.state.missing_channels(show.store.channels()) == []


# -- vectors: components and angles ------------------------------------------------------

def test_tuple_channels_expose_components():
    """Catches a tuple-valued channel (OSC with vectors=True) unreadable, or components in the wrong order."""
    show = Show(entries('input = "g.v.x"', 'input = "g.v.2"', 'input = "g.v"', 'input = "g.v.w"'), ["m0", "m1", "m2", "m3"])
    show.store.update("g", [Sample("v", (0.1, 0.2, 0.3), 5)])
    assert show.frame(0.0) == {"m0": 0.1, "m1": 0.3, "m2": 0.1, "m3": 0.0}  # w of a 3-vector: nothing (held at rest)


def test_euler_conventions_against_scipy_and_by_hand():
    """Catches swapped axes, a wrong composition order, or Unity and Polhemus conventions mixed up."""
    from scipy.spatial.transform import Rotation

    from runtime.show.euler import euler_polhemus, euler_unity

    rng = np.random.default_rng(11)
    ypr = np.column_stack([rng.uniform(-170, 170, 200), rng.uniform(-80, 80, 200), rng.uniform(-170, 170, 200)])
    q = Rotation.from_euler("YXZ", ypr, degrees=True).as_quat()  # intrinsic Y-X-Z: R = Ry Rx Rz; (x, y, z, w)
    got = np.column_stack([euler_unity(a, *(q.T * 3.0)) for a in ("yaw", "pitch", "roll")])  # unnormalised
    assert got == pytest.approx(ypr, abs=1e-9)
    q = Rotation.from_euler("ZYX", ypr, degrees=True).as_quat()  # azimuth Z, elevation Y, roll X
    x, y, z, w = q.T
    got = np.column_stack([euler_polhemus(a, w, x, y, z) for a in ("yaw", "pitch", "roll")])
    assert got == pytest.approx(ypr, abs=1e-9)
    h = math.sqrt(0.5)
    s15, c15 = math.sin(math.radians(15)), math.cos(math.radians(15))
    # Unity: 90° about Y (up) is yaw; 30° about X is pitch; 90° about Z is roll
    assert float(euler_unity("yaw", 0.0, h, 0.0, h)) == pytest.approx(90.0)
    assert float(euler_unity("pitch", s15, 0.0, 0.0, c15)) == pytest.approx(30.0)
    assert float(euler_unity("roll", 0.0, 0.0, h, h)) == pytest.approx(90.0)
    assert float(euler_unity("yaw", 0.0, 0.0, h, h)) == pytest.approx(0.0, abs=1e-12)
    # Polhemus (w, x, y, z): 90° about Z is azimuth, 30° about Y elevation, 90° about X roll
    assert float(euler_polhemus("yaw", h, 0.0, 0.0, h)) == pytest.approx(90.0)
    assert float(euler_polhemus("pitch", c15, 0.0, s15, 0.0)) == pytest.approx(30.0)
    assert float(euler_polhemus("roll", h, h, 0.0, 0.0)) == pytest.approx(90.0)
    assert float(euler_polhemus("yaw", h, h, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


def test_angles_through_the_mapping_per_source():
    """Catches a VMC bone read with the tracker's convention (or the reverse), and the Flock/raw fallbacks."""
    devices = ('body = "vmc://127.0.0.1:39539"\ntracker = "serial:///dev/ttyS0?protocol=fastrak"\n'
               'flock = "serial:///dev/ttyS1?protocol=flock"\nosc = "osc://127.0.0.1:9000"')
    deg = 'range = [-180, 180]'
    show = Show(entries(f'input = "body.Head.yaw"\n{deg}', f'input = "tracker.s1.yaw"\n{deg}',
                        f'input = "flock.s1.yaw"\n{deg}', f'input = "osc.head.yaw"\n{deg}',
                        f'input = "body.Head.qy"', devices=devices), ["m0", "m1", "m2", "m3", "m4"])
    h = math.sqrt(0.5)
    # one quaternion, 90° about Y in Unity's (x, y, z, w) ...
    show.send("body", 0.0, {"Head.px": 0.0, "Head.qx": 0.0, "Head.qy": h, "Head.qz": 0.0, "Head.qw": h})
    # ... and 90° about Z in the tracker's (w, x, y, z): azimuth 90
    show.send("tracker", 0.0, {"s1.qw": h, "s1.qx": 0.0, "s1.qy": 0.0, "s1.qz": h})
    show.send("flock", 0.0, {"s1.az": -45.0, "s1.el": 10.0, "s1.roll": 5.0})  # angle records, no quaternion
    show.send("osc", 0.0, {"head.yaw": 36.0, "head.qw": 1.0})                 # a sender's own yaw wins
    w = show.frame(0.0)
    assert w == pytest.approx({"m0": 270 / 360, "m1": 270 / 360, "m2": 135 / 360, "m3": 216 / 360, "m4": h})
    show.send("body", 1.0, {"Head.qx": 0.0, "Head.qy": 0.0, "Head.qz": h, "Head.qw": h})  # roll 90, yaw 0
    assert show.frame(1.0)["m0"] == pytest.approx(0.5)


# -- whole mappings ---------------------------------------------------------------------

def test_the_frog_mapping_loads_as_shipped_and_drives_every_motion():
    """Catches the bundled mapping not loading with the bundled Frog, or an entry that never moves."""
    from devices.sim.performer import Performer
    from runtime.rig import load_rig

    lib = load_rig("frog").library
    shipped = Path(__file__).parents[2] / "rigs" / "frog" / "mapping.toml"  # the file as it is in the repo
    m = parse_mapping(shipped.read_text(encoding="utf-8"), lib.names, source=str(shipped),
                      clamps=[x.clamp for x in lib])
    assert m.devices and not m.warnings
    assert {e.name for e in m.entries} <= set(lib.names)
    st = m.state(use_numba=PATH["numba"])
    now = [0]
    store = ChannelStore(clock=lambda: now[0])
    from urllib.parse import parse_qs, urlsplit

    perf = {a: Performer(urlsplit(u).netloc, seed=int(parse_qs(urlsplit(u).query).get("seed", ["0"])[0]))
            for a, u in m.devices.items() if u.startswith("sim://")}  # the performers the shipped URLs name
    frames = []
    for k in range(300):  # 10 s: the slowest simulated movements (0.1 Hz) get through their range
        t = k / 30
        for alias, p in perf.items():
            store.update(alias, [Sample(c, v, round(t * S)) for c, v in p.values(t).items()])
        now[0] = round(t * S) + 1
        frames.append(st.evaluate(store.snapshot()))
    frames = np.array(frames)
    lo = np.array([x.clamp[0] for x in lib])
    hi = np.array([x.clamp[1] for x in lib])
    assert np.isfinite(frames).all() and (frames >= lo - 1e-12).all() and (frames <= hi + 1e-12).all()
    moved = frames.max(axis=0) - frames.min(axis=0) > 0.01
    driven = st.driven
    assert moved[driven].all(), [n for n, d, mv in zip(lib.names, driven, moved) if d and not mv]


def test_missing_channels_name_the_place_and_the_nearest_known():
    """Catches typos of channel names going unreported, or reports without where and what was meant."""
    show = Show(entries('input = "max(g.thumbb, g.index)"', 'input = "g.Head.yaw"'), ["m0", "m1"], stale={"g": None})
    known = ["g.thumb", "g.index", "g.Head.qx", "g.Head.qy", "g.Head.qz"]
    warn = show.state.missing_channels(known)
    assert len(warn) == 2
    assert warn[0].startswith("<string>:") and "'g.Head.yaw' never seen" in warn[0]
    assert warn[1].startswith("<string>:5:14:") and "'g.thumbb'" in warn[1] and "nearest: g.thumb" in warn[1]
    assert show.state.missing_channels(known + ["g.Head.qw"]) == [warn[1]]  # the angle derives from the quaternion
    assert show.state.channels == {"g.thumbb", "g.index", "g.Head.yaw"}
