"""The iPhone as a face tracker: Live Link Face frames (hand-written bytes, real UDP), CSV takes in and out,
and replays that nest a take's devices or keep their recorded stale times."""

from __future__ import annotations

import math
import socket
import struct
from fractions import Fraction

import pytest
from hypothesis import given, settings, strategies as st

import devices
from devices.decoders.livelink import LiveLink
from devices.take import read_take

# The 61 values of a frame as the reference lists them (Apple's enum order: JawLeft before JawRight,
# MouthLeft before MouthRight; then head and eyes) - written here from the reference, not imported.
WIRE = """EyeBlinkLeft EyeLookDownLeft EyeLookInLeft EyeLookOutLeft EyeLookUpLeft EyeSquintLeft EyeWideLeft
EyeBlinkRight EyeLookDownRight EyeLookInRight EyeLookOutRight EyeLookUpRight EyeSquintRight EyeWideRight
JawForward JawLeft JawRight JawOpen MouthClose MouthFunnel MouthPucker MouthLeft MouthRight MouthSmileLeft
MouthSmileRight MouthFrownLeft MouthFrownRight MouthDimpleLeft MouthDimpleRight MouthStretchLeft MouthStretchRight
MouthRollLower MouthRollUpper MouthShrugLower MouthShrugUpper MouthPressLeft MouthPressRight MouthLowerDownLeft
MouthLowerDownRight MouthUpperUpLeft MouthUpperUpRight BrowDownLeft BrowDownRight BrowInnerUp BrowOuterUpLeft
BrowOuterUpRight CheekPuff CheekSquintLeft CheekSquintRight NoseSneerLeft NoseSneerRight TongueOut
HeadYaw HeadPitch HeadRoll LeftEyeYaw LeftEyePitch LeftEyeRoll RightEyeYaw RightEyePitch RightEyeRoll""".split()
NAMES = [w[0].lower() + w[1:] for w in WIRE]  # camelCase, as the VMC decoder stores ARKit names
FRAME = 4273283  # 19:47:01:23 at 60 fps = ((19*60 + 47)*60 + 1)*60 + 23

# One frame, byte by byte from the layout: version 6, device id "ABCD", subject "phone",
# frame 4273283 + 0.5 at 60/1, 61 big-endian float32 values.
_WORDS = ["00000000"] * 61
_WORDS[0] = "3f800000"   # EyeBlinkLeft 1.0
_WORDS[15] = "3e800000"  # JawLeft 0.25
_WORDS[16] = "3f000000"  # JawRight 0.5
_WORDS[17] = "3f400000"  # JawOpen 0.75
_WORDS[21] = "3e000000"  # MouthLeft 0.125
_WORDS[22] = "3d800000"  # MouthRight 0.0625
_WORDS[51] = "3f000000"  # TongueOut 0.5
_WORDS[52] = "bf000000"  # HeadYaw -0.5
_WORDS[53] = "3e800000"  # HeadPitch 0.25
_WORDS[60] = "40000000"  # RightEyeRoll 2.0
HEADER = bytes.fromhex("06" "00000004" "41424344" "00000005" "70686f6e65"
                       "00413483" "3f000000" "0000003c" "00000001")
PACKET = HEADER + bytes.fromhex("3d" + "".join(_WORDS))
EXPECTED = {"eyeBlinkLeft": 1.0, "jawLeft": 0.25, "jawRight": 0.5, "jawOpen": 0.75, "mouthLeft": 0.125,
            "mouthRight": 0.0625, "tongueOut": 0.5, "headYaw": -0.5, "headPitch": 0.25, "rightEyeRoll": 2.0}


def frame(values, frame_no=FRAME, sub=0.0, num=60, den=1, subject=b"phone", count=None):
    """A frame assembled field by field from the layout (independent of devices.sim.livelink)."""
    out = b"\x06" + struct.pack(">i", 4) + b"ABCD" + struct.pack(">i", len(subject)) + subject
    out += struct.pack(">i", frame_no) + struct.pack(">f", sub) + struct.pack(">ii", num, den)
    if values is None:
        return out
    return out + bytes([len(values) if count is None else count]) + b"".join(struct.pack(">f", v) for v in values)


def test_a_hand_written_frame_decodes_to_named_channels_and_device_time():
    """Catches: shapes read in alphabetical or VMC-guessed order (JawLeft/JawRight or MouthLeft/MouthRight
    swapped), little-endian floats, head angles off by one, a device time that ignores the sub-frame."""
    assert len(PACKET) == 279
    dec = LiveLink()
    out = dec.feed(PACKET, 7)
    got = {s.channel: s.value for s in out}
    assert [s.channel for s in out] == NAMES
    assert got == {n: EXPECTED.get(n, 0.0) for n in NAMES}
    assert {s.host_ns for s in out} == {7}
    assert {s.device_time for s in out} == {float(Fraction(2 * FRAME + 1, 2) / 60)}
    assert dec.frames == 1 and dec.errors == 0 and dec.face is True
    assert dec.last.subject == "phone" and dec.last.device_id == "ABCD"


def test_channel_names_match_the_vmc_decoder():
    """Catches: Live Link channels spelt differently from VMC's (JawOpen vs jawOpen), so one mapping
    could not serve both trackers."""
    from devices.decoders.osc import ARKIT52

    assert devices.channels("livelink://127.0.0.1:11111")[:52] == list(ARKIT52)
    assert set(NAMES[:52]) == set(ARKIT52)


def test_device_time_at_a_fractional_rate():
    """Catches: a device time computed as frame / numerator (ignoring the denominator of 30000/1001)."""
    out = LiveLink().feed(frame([0.5] * 61, frame_no=1000, sub=0.25, num=30000, den=1001))
    assert out[0].device_time == pytest.approx(float((1000 + Fraction(1, 4)) * 1001 / 30000), abs=1e-12)


MALFORMED = {
    "version 5": b"\x05" + frame([0.0] * 61)[1:],
    "device id runs past the end": b"\x06" + struct.pack(">i", 400) + b"ABCD",
    "negative subject length": b"\x06" + struct.pack(">i", 0) + struct.pack(">i", -1) + b"\x00" * 300,
    "trailing byte": frame([0.0] * 61) + b"\x00",
    "one value short": frame([0.0] * 60, count=61),
    "count 62": frame([0.0] * 62),
    "rate 0": frame([0.0] * 61, num=0),
    "negative denominator": frame([0.0] * 61, den=-1),
    "NaN sub-frame": frame([0.0] * 61, sub=math.nan),
    "subject not UTF-8": frame([0.0] * 61, subject=b"\xff\xfe"),
    "longer than Unreal's 774 bytes": b"\x06" + struct.pack(">i", 256) + b"D" * 256
    + frame([0.0] * 61, subject=b"x" * 256)[9:],  # 782 bytes: both names at their 256-byte limit
    "cut inside the frame time": frame(None)[:-3],
    "empty": b"",
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_frames_are_counted_and_dropped_whole(name):
    """Catches: a decoder that raises on a bad datagram (the device thread would reconnect in a loop), or
    one that salvages values from a frame it cannot trust."""
    dec = LiveLink()
    assert dec.feed(MALFORMED[name]) == []
    assert dec.errors == 1 and dec.frames == 0 and dec.last_error
    assert [s.value for s in dec.feed(PACKET)][17] == 0.75  # the next good frame decodes


def test_nan_and_inf_values_are_left_out_and_counted():
    """Catches: NaN reaching the store (one NaN blows up the mesh), or a whole frame lost for one bad value."""
    vals = [0.5] * 61
    vals[17], vals[52] = math.nan, math.inf
    dec = LiveLink()
    got = {s.channel: s.value for s in dec.feed(frame(vals))}
    assert "jawOpen" not in got and "headYaw" not in got and len(got) == 59
    assert dec.nonfinite == 2 and dec.errors == 0


def test_frames_without_a_face_give_no_samples_and_say_so():
    """Catches: a header-only frame (what the app sends when it sees no face) counted as garbage, or
    decoded as a face at rest (all zeros), which would snap the character instead of easing it."""
    dec = LiveLink()
    assert dec.feed(frame(None)) == [] and dec.feed(frame([], count=0)) == []
    assert dec.noface == 2 and dec.errors == 0 and dec.face is False
    assert dec.feed(PACKET) and dec.face is True


def test_subject_filter_keeps_one_phone():
    """Catches: two phones on one port interleaving their faces into one device."""
    dec = LiveLink(subject="phone")
    assert dec.feed(frame([0.5] * 61, subject=b"other")) == []
    assert len(dec.feed(frame([0.5] * 61))) == 61 and dec.ignored == 1


def test_simulator_sends_the_bytes_of_the_layout():
    """Catches: a simulator that only its own decoder understands (a wire format drifting from the app's)."""
    from devices.sim.livelink import encode_packet

    vals = [struct.unpack(">f", bytes.fromhex(w))[0] for w in _WORDS]
    assert encode_packet(vals, FRAME, 0.5, (60, 1), subject="phone", device_id="ABCD") == PACKET
    assert encode_packet(None, FRAME, 0.5, (60, 1), subject="phone", device_id="ABCD") == HEADER


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.integers(0, 300))
def test_fuzzed_datagrams_never_raise(data, cut):
    """Catches: struct errors or IndexError escaping feed() on arbitrary or truncated datagrams."""
    dec = LiveLink()
    dec.feed(data)
    dec.feed(PACKET[:cut])
    assert dec.frames + dec.errors == 2


# -- over real UDP --------------------------------------------------------------------------------------------
@pytest.mark.devices
def test_phone_over_udp_live_lost_and_back(store, wait):
    """Catches: a receiver bound to every interface by default, no-face frames that leave the face 'live'
    (frozen), a face that never comes back, or a malformed datagram that stops the device."""
    from devices.sim.livelink import LiveLinkPhone

    a, b = [0.25] * 61, [0.75] * 61
    assert devices.make("livelink://:0").stale_after == 0.5  # the default: half a second of silence
    with devices.open("livelink://:0?stale=30", alias="face", store=store) as dev:  # only no-face can lose it
        host, port = dev.address
        assert host == "127.0.0.1"
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        phone = LiveLinkPhone(f"127.0.0.1:{port}", rate=100, frames=[a, a]).start()
        assert phone.wait_done(10)
        phone.stop()
        assert wait(lambda: store.get("face.jawOpen") is not None)
        assert not store.snapshot().stale("face.jawOpen")
        s.sendto(frame(None), (host, port))  # the app lost the face
        assert wait(lambda: store.snapshot().stale("face.jawOpen"))
        assert dev.state is devices.DeviceState.LIVE  # the phone is there; the face is not
        s.sendto(b"\x06junk", (host, port))
        s.sendto(frame(b), (host, port))
        assert wait(lambda: store.get("face.jawOpen").value == 0.75)
        assert not store.snapshot().stale("face.jawOpen")
        assert dev.counters.parse_errors == 1 and dev.decoder.noface == 1


# -- CSV takes ------------------------------------------------------------------------------------------------
def timecode(frame_no: int, sub: str = "000") -> str:
    secs, ff = divmod(frame_no, 60)
    return f"{secs // 3600:02d}:{secs // 60 % 60:02d}:{secs % 60:02d}:{ff:02d}.{sub}"


def write_csv(path, rows, order=None):
    """A Live Link Face CSV from the format: rows = [(frame at 60 fps, sub "fff", values or None)].
    order: the value columns' order in the file (default: reversed, to prove columns are read by name)."""
    order = order or list(reversed(range(61)))
    lines = ["Timecode,BlendShapeCount," + ",".join(WIRE[i] for i in order)]
    for f, sub, vals in rows:
        if vals is None:
            lines.append(f"{timecode(f, sub)},0")
        else:
            lines.append(f"{timecode(f, sub)},61," + ",".join(repr(vals[i]) for i in order))
    path.write_text("\n".join(lines) + "\n")
    return path


def f32(x: float) -> float:
    return struct.unpack(">f", struct.pack(">f", x))[0]


def face_values(k: int) -> list[float]:
    return [round(0.5 + 0.45 * math.sin(0.1 * k + i), 6) for i in range(61)]


def test_csv_from_the_format_imports_with_lost_rows_as_a_gap(tmp_path):
    """Catches: columns read by position (the file's order is its own), count-0 rows imported as a face
    at rest, timecodes read at the wrong rate (rows every 2nd frame across a second boundary), no stale
    time on the device URL (a replay would hold the face through the gap), a NaN cell imported."""
    rows = []
    for k in range(40):  # every 2nd frame from 19:47:01:30: crosses two second boundaries
        f = FRAME + 7 + 2 * k
        rows.append((f, "500", None if 12 <= k < 20 else face_values(k)))
    rows[3] = (rows[3][0], "500", [*face_values(3)[:17], math.nan, *face_values(3)[18:]])
    csv = write_csv(tmp_path / "take.csv", rows)
    out = tmp_path / "take.mcap"
    from devices.livelinkcsv import import_csv

    r = import_csv(str(csv), str(out))
    assert r["fps"] == 60 and r["fps_detected"] and r["face_rows"] == 32 and r["lost_rows"] == 8
    assert r["nonfinite"] == 1 and r["skipped"] == 0
    take = read_take(str(out))
    url = take.devices["face"]
    assert url.startswith("livelink://") and "stale=0.084" in url  # 2.5 rows of 1/30 s, rounded up to the ms
    assert len(take.batches) == 32
    face_rows = [(f, v) for f, _, v in rows if v is not None]
    for b, (f, vals) in zip(take.batches, face_rows):
        exact = (Fraction(f) + Fraction(1, 2)) / 60
        times = {s.device_time for s in b.samples}
        assert len(times) == 1 and times.pop() == pytest.approx(float(exact), abs=1e-9)
        assert b.log_ns == pytest.approx(float(exact) * 1e9, abs=2)
        got = {s.channel: s.value for s in b.samples}
        want = {n: f32(v) for n, v in zip(NAMES, vals) if not math.isnan(v)}
        assert got == want
    gap = take.batches[12].log_ns - take.batches[11].log_ns
    assert gap == pytest.approx(9 / 30 * 1e9, abs=2)  # the 8 lost rows left a hole, nothing in it
    assert not list(tmp_path.glob(".*tmp"))  # written by rename, no temporary left


def test_round_trip_import_export_import_gives_the_same_samples(tmp_path):
    """Catches: an exporter that drops the face-lost rows (a re-import would lose the loss), writes values or
    timecodes with too few digits to read back the same, or a header another tool cannot read by name."""
    from devices.livelinkcsv import export_csv, import_csv

    rows = [(FRAME + 2 * k, "000", None if 20 <= k < 26 else face_values(k)) for k in range(50)]
    import_csv(str(write_csv(tmp_path / "a.csv", rows)), str(tmp_path / "a.mcap"))
    r = export_csv(str(tmp_path / "a.mcap"), str(tmp_path / "b.csv"))
    assert r["lost_rows"] == 6 and r["face_rows"] == 44
    text = (tmp_path / "b.csv").read_text().splitlines()
    assert text[0] == "Timecode,BlendShapeCount," + ",".join(WIRE)
    assert text[21] == f"{timecode(FRAME + 40)},0" and text[26] == f"{timecode(FRAME + 50)},0"
    assert text[1].startswith(f"{timecode(FRAME)},61,")
    import_csv(str(tmp_path / "b.csv"), str(tmp_path / "b.mcap"))
    a, b = read_take(str(tmp_path / "a.mcap")), read_take(str(tmp_path / "b.mcap"))
    assert [(x.log_ns, x.samples) for x in a.batches] == [(x.log_ns, x.samples) for x in b.batches]
    assert a.devices["face"].split("&file=")[0] == b.devices["face"].split("&file=")[0]


@pytest.mark.devices
def test_the_same_frames_over_udp_and_from_a_csv_give_the_same_samples(tmp_path, store, wait):
    """Catches: UDP and CSV paths that disagree on names, on float precision (CSV decimals vs the phone's
    float32) or on device time, so a take made on the phone would not replay as the live face did."""
    from devices.livelinkcsv import import_csv
    from devices.sim.livelink import LiveLinkPhone

    n, start = 24, FRAME + 1
    values = [face_values(k) for k in range(n)]
    got = []
    with devices.open("livelink://127.0.0.1:0", alias="face", store=store) as dev:
        dev.subscribe(lambda alias, samples: got.extend(samples))
        phone = LiveLinkPhone(f"127.0.0.1:{dev.address[1]}", rate=200, frames=values, fps=60, step=2,
                              start_frame=start).start()
        assert phone.wait_done(10)
        phone.stop()
        assert wait(lambda: len(got) == 61 * n)
    import_csv(str(write_csv(tmp_path / "same.csv", [(start + 2 * k, "000", v) for k, v in enumerate(values)])),
               str(tmp_path / "same.mcap"))
    imported = [s for _, s in read_take(str(tmp_path / "same.mcap")).samples()]
    assert [(s.channel, s.value, s.device_time) for s in got] == \
           [(s.channel, s.value, s.device_time) for s in imported]


def test_bad_rows_are_reported_with_their_line_and_the_rest_imported(tmp_path, capsys):
    """Catches: one bad row aborting the whole import (or silently vanishing), errors without file:line."""
    from runtime.cli import main

    rows = [(FRAME + 7 + 2 * k, "000", face_values(k)) for k in range(20)]
    csv = write_csv(tmp_path / "bad.csv", rows)
    lines = csv.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = "oops"  # the first value column (RightEyeRoll: the file's columns are reversed)
    lines[3] = ",".join(cells)
    lines[5] = "19:47:01:99.000,61," + lines[5].split(",", 2)[2]
    lines[7] = lines[6]  # a repeated timecode
    csv.write_text("\n".join(lines) + "\n")
    assert main(["take", "import", str(csv), "-o", str(tmp_path / "bad.mcap")]) == 0
    err = capsys.readouterr().err
    assert f"{csv}:4: {WIRE[-1]} 'oops' (expected a number)" in err
    assert f"{csv}:6: frame 99 at 60 fps" in err
    assert f"{csv}:8: timecode" in err and "is not after" in err
    assert len(read_take(str(tmp_path / "bad.mcap")).batches) == 17


def test_a_file_that_is_no_live_link_csv_is_one_line_and_no_take(tmp_path, capsys):
    """Catches: a traceback for a wrong file, or a half-written take left where the user expects one."""
    from runtime.cli import main

    other = tmp_path / "other.csv"
    other.write_text("time,x,y\n0,1,2\n")
    out = tmp_path / "no.mcap"
    assert main(["take", "import", str(other), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{other}:1: not a Live Link Face CSV" in err[0]
    assert not out.exists() and not list(tmp_path.glob(".*tmp"))


# -- replays of takes -----------------------------------------------------------------------------------------
def _two_device_take(path):
    from devices.base import Sample
    from devices.recording import Recorder

    with Recorder(str(path), compression="none") as rec:
        rec.add_device("glove", "serial:///dev/ttyUSB0?protocol=5dt")
        rec.add_device("face", "livelink://127.0.0.1:11111?stale=0.084")
        for k in range(5):
            rec.write("glove", [Sample("thumb", 0.1 * k, 1000 + 10 * k)])
            rec.write("face", [Sample("jawOpen", 0.2 * k, 1005 + 10 * k, 3.0 + k)])
    return path


def test_nest_puts_every_recorded_channel_under_the_replays_alias(tmp_path):
    """Catches: a replay under a live glove writing into the live glove's own channels (glove.thumb),
    so fresh(glove.thumb, take.glove.thumb) could never tell the two apart."""
    path = _two_device_take(tmp_path / "two.mcap")
    store = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0&nest=1", alias="take", store=store)
    assert d.wait_ended(10)
    assert store.channels() == ["take.face.jawOpen", "take.glove.thumb"]
    assert store.get("take.glove.thumb").value == pytest.approx(0.4)
    assert store.get("take.face.jawOpen").value == pytest.approx(0.8)
    assert d.counters.samples == 10
    one = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0&nest=1&device=face", alias="take", store=one)
    assert d.wait_ended(10) and one.channels() == ["take.face.jawOpen"]
    plain = devices.ChannelStore()  # nest=0 (the default) is as before: recorded aliases
    d = devices.open(f"replay://{path}?speed=0", alias="take", store=plain)
    assert d.wait_ended(10) and plain.channels() == ["face.jawOpen", "glove.thumb"]


def test_replayed_devices_keep_their_recorded_stale_times(tmp_path):
    """Catches: a replayed Live Link take whose face never goes stale (replays default to never stale),
    so its face-lost gaps would hold the face instead of easing it to rest."""
    path = _two_device_take(tmp_path / "two.mcap")
    store = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0", alias="face", store=store)
    assert d.wait_ended(10)
    limits = store.snapshot()._stale_after
    assert limits["face"] == 84_000_000 and limits["glove"] == 1_000_000_000  # as each URL says
    store = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0&stale=5", alias="face", store=store)
    assert d.wait_ended(10) and store.snapshot()._stale_after["face"] == 5_000_000_000
    store = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0&nest=1", alias="take", store=store)
    assert d.wait_ended(10) and "take" not in store.snapshot()._stale_after  # nested: the replay's own (never)
