"""Decoders against byte literals written from the layouts in reference/devices.md."""

from __future__ import annotations

import struct

import pytest

from devices.decoders import (CyberGlove, Fastrak, FiveDT16, FiveDTClassic, FiveDTUSB, Flock, Midi,
                              OpenGloves, SpaceMouse)
from devices.decoders.osc import Osc, Vmc


def vals(samples):
    return {s.channel: s.value for s in samples}


# -- 5DT -------------------------------------------------------------------------
# Classic reports: 0x80, thumb index middle ring little, pitch roll, checksum (low byte of the sum of
# bytes 0..7: 0x80+0x00+0x33+0x66+0x99+0xFF+0x80+0x00 = 0x331 -> 0x31). Data bytes of 0x80 are legal:
CLASSIC = b"\x80\x00\x33\x66\x99\xff\x80\x00\x31"  # pitch 0x80 (90.35 degrees)
ALL80 = b"\x80\x80\x80\x80\x80\x80\x80\x80\x00"    # every data byte 0x80: 8 x 0x80 = 0x400 -> 0x00
MIXED = b"\x80\x10\x20\x30\x40\x50\x80\x80\x70"    # 0x80+0x10+...+0x80+0x80 = 0x270 -> 0x70
SYNC = b"\x80"  # the first byte of whatever report comes next


def fingers(samples):
    """Reports as tuples of their 7 raw bytes (from the decoded values: x*255, angle*255/180)."""
    out = []
    for i in range(0, len(samples), 7):
        r = samples[i:i + 7]
        out.append(tuple(round(s.value * 255) for s in r[:5]) + tuple(round(s.value * 255 / 180) for s in r[5:]))
    return out


def raw(report):
    return tuple(report[1:8])


def test_5dt_classic_report_scaling():
    d = FiveDTClassic()
    assert d.feed(CLASSIC, 7) == []  # at start a report waits for the next one's sync to confirm it
    v = vals(d.feed(SYNC, 7))
    assert v == pytest.approx({"thumb": 0.0, "index": 0.2, "middle": 0.4, "ring": 0.6, "little": 1.0,
                               "pitch": 180 * 128 / 255, "roll": 0.0})
    assert d.errors == 0 and d.checksum_errors == 0


@pytest.mark.parametrize("start", range(9))
def test_5dt_classic_started_mid_report_never_locks_onto_a_data_byte(start):
    """Bug: started mid-stream, the decoder took a data byte 0x80 for a sync and decoded garbage, 0 errors."""
    stream = (ALL80 + MIXED + CLASSIC + ALL80 + MIXED)[start:] + SYNC
    d = FiveDTClassic()
    out = []
    for i in range(0, len(stream), 5):
        out += d.feed(stream[i:i + 5])
    reports = [ALL80, MIXED, CLASSIC, ALL80, MIXED][0 if start == 0 else 1:]
    assert fingers(out) == [raw(r) for r in reports]
    assert d.dropped == (9 - start) % 9 and d.checksum_errors == 0
    assert d.errors == (0 if start == 0 else sum(b == 0x80 for b in ALL80[start:]))


def test_5dt_classic_resyncs_and_skips_trailers_split_anywhere():
    d = FiveDTClassic()
    stream = b"\x12\x34" + CLASSIC + b"\x55" + CLASSIC + b"\x40" + CLASSIC + SYNC
    out = []
    for i in range(0, len(stream), 4):
        out += d.feed(stream[i:i + 4])
    assert len(out) == 21 and d.frames == 3
    assert d.dropped == 2 and d.errors == 0  # the garbage, not the trailers


def test_5dt_classic_lost_byte_resyncs_on_the_next_report():
    """Bug: a byte lost on the line shifted every later report by one with no error counted."""
    d = FiveDTClassic()
    cut = MIXED[:4] + MIXED[5:]  # the ring byte lost: 8 bytes, the next report's sync lands inside
    out = d.feed(CLASSIC + cut + ALL80 + CLASSIC + SYNC)
    assert fingers(out) == [raw(CLASSIC), raw(ALL80), raw(CLASSIC)]
    assert d.dropped == 8 and d.errors >= 1


def test_5dt_classic_checksum_mismatches_are_counted_then_dropped_once_proven():
    """Bug: checksum mismatches were not even counted unless checksum=sum8 was given."""
    bad = CLASSIC[:8] + b"\x00"  # in place, wrong checksum
    d = FiveDTClassic()
    out = d.feed(CLASSIC + bad + MIXED + SYNC)  # not proven yet (1 good report): kept, counted
    assert fingers(out) == [raw(CLASSIC)] * 2 + [raw(MIXED)] and d.checksum_errors == 1
    out = d.feed(CLASSIC[1:] + ALL80 + CLASSIC + bad + MIXED + SYNC)  # 3 good in a row: sum8 is proven
    assert d.strict and fingers(out) == [raw(CLASSIC), raw(ALL80), raw(CLASSIC), raw(MIXED)]
    assert d.checksum_errors == 2
    strict = FiveDTClassic(checksum="sum8")
    assert fingers(strict.feed(CLASSIC + bad + MIXED + SYNC)) == [raw(CLASSIC), raw(MIXED)]
    assert strict.checksum_errors == 1
    none = FiveDTClassic(checksum="none")
    assert fingers(none.feed(CLASSIC + bad + MIXED + SYNC)) == [raw(CLASSIC)] * 2 + [raw(MIXED)]
    assert none.checksum_errors == 0
    with pytest.raises(ValueError, match="count, sum8, none"):
        FiveDTClassic(checksum="crc")


def test_5dt16_data_and_info_packets():
    raw = list(range(0, 1600, 100))
    pkt = b"<D" + struct.pack(">16H", *raw) + b"\x00>"
    info = b"<I\x01\x02\x01\x01>"
    d = FiveDT16()
    v = vals(d.feed(info + b"zz" + pkt))
    assert v["thumb_near"] == 0.0 and v["thumb_far"] == pytest.approx(100 / 4095)
    assert v["little_far"] == pytest.approx(1300 / 4095) and len(v) == 14
    assert d.info == {"version": 0x0102, "right_hand": True, "wireless": False}
    assert d.dropped == 2


def test_5dt_usb_report_5_and_14_sensors():
    report = struct.pack(">16h", *[4096 * k // 16 for k in range(16)]) + bytes(32)
    five = vals(FiveDTUSB(sensors=5).feed(report))
    assert five["thumb"] == 0.0 and five["index"] == pytest.approx(3 / 16) and five["little"] == pytest.approx(12 / 16)
    assert len(FiveDTUSB().feed(report)) == 14
    assert FiveDTUSB().feed(b"\x01\x02") == []


# -- CyberGlove ---------------------------------------------------------------------
def test_cyberglove_18_with_status_and_22_without():
    rec18 = b"S" + bytes(range(1, 19)) + b"\x06" + b"\x00"
    d = CyberGlove()
    v = vals(d.feed(rec18))
    assert v["s0"] == 0.0 and v["s17"] == pytest.approx(17 / 253)
    assert v["thumb_roll"] == 0.0 and v["wrist_yaw"] == pytest.approx(17 / 253)
    assert v["wrist_button"] == 1.0 and v["light"] == 1.0
    rec22 = b"G" + bytes([254] * 22) + b"\x00"
    v = vals(d.feed(rec22))
    assert v["s21"] == 1.0 and "wrist_button" not in v and v["index_dip"] == 1.0


def test_cyberglove_recovers_a_record_glued_to_garbage():
    rec = b"S" + bytes([128] * 18) + b"\x00"
    d = CyberGlove(sensors=18)
    out = d.feed(b"\x01\x02\x03" + rec + rec)
    assert len(out) == 2 * 36 and d.errors == 0


# -- OpenGloves ------------------------------------------------------------------------
def test_opengloves_alpha_encoding_flags_splay_joints():
    line = b"A1023B0C512D256E768F511G0P1023HL(AB)512(BAC)1023\r\n"
    v = vals(OpenGloves().feed(line))
    assert v["thumb"] == 1.0 and v["index"] == 0.0 and v["middle"] == pytest.approx(512 / 1023)
    assert v["joy_x"] == pytest.approx(511 / 1023) and v["trigger"] == 1.0
    assert v["joy_click"] == 1.0 and v["grab"] == 1.0 and v["pinch"] == 0.0
    assert v["thumb_splay"] == pytest.approx(512 / 1023) and v["index_joint2"] == 1.0


def test_opengloves_configurable_maximum_and_bad_lines():
    d = OpenGloves(maximum=4095)
    out = d.feed(b"A4095B2048\nA12#99\nB4095\n")  # '#' belongs to no key: that line is garbled
    assert vals(out[:10])["thumb"] == 1.0 and d.errors == 1 and d.frames == 2


def test_opengloves_unknown_keys_are_skipped_and_counted_not_the_line():
    """Bug: one key the decoder did not know (newer firmware's) dropped the whole line."""
    d = OpenGloves()
    out = d.feed(b"A512Q99B1023(ZA)7C\x30\x30Z(AB)256J\n")  # Q99, (ZA)7, Z: unknown; C00 is C = 0
    v = vals(out)
    assert v["thumb"] == pytest.approx(512 / 1023) and v["index"] == 1.0 and v["middle"] == 0.0
    assert v["thumb_splay"] == pytest.approx(256 / 1023) and v["a"] == 1.0 and v["grab"] == 0.0
    assert d.skipped_keys == 3 and d.errors == 0 and d.frames == 1
    assert d.feed(b"QZ(ZZ)1\n") == [] and d.errors == 1  # nothing known at all: not a glove line
    assert vals(d.feed(b"D\nE7\n")) == {**{f: 0.0 for f in ("joy_click", "trig_btn", "a", "b", "grab", "pinch",
                                                             "menu", "calibrate")}, "pinky": 7 / 1023}
    assert d.skipped_keys == 3 and d.errors == 2  # a line of nothing known is an error, its keys uncounted


# -- Trackers ---------------------------------------------------------------------------
def test_fastrak_binary_record():
    rec = b"01 " + struct.pack("<3f4f", 10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0) + b" "
    assert len(rec) == 32
    d = Fastrak()
    v = vals(d.feed(b"\xff" + rec[:10]) + d.feed(rec[10:]))
    assert v["s1.x"] == pytest.approx(0.254) and v["s1.y"] == pytest.approx(-0.508)
    assert v["s1.qw"] == 1.0 and v["s1.qz"] == 0.0


def test_fastrak_ascii_power_up_records():
    """Bug: ASCII records - what a FASTRAK sends at power-up (list 2,4,1: position, Euler, CR LF) -
    were garbage to the decoder."""
    d = Fastrak()
    euler = b"01  012.34 -005.67  089.01 -123.45  067.89 -000.12\r\n"  # Sxxx.xx inches and degrees
    quat = b"02    1.00    2.00   -3.00  0.7071  0.0000 -0.7071  0.0000 \r\n"  # list 2,11,0,1
    v = vals(d.feed(euler[:20]) + d.feed(euler[20:] + quat))
    assert v == pytest.approx({"s1.x": 12.34 * 0.0254, "s1.y": -5.67 * 0.0254, "s1.z": 89.01 * 0.0254,
                               "s1.az": -123.45, "s1.el": 67.89, "s1.roll": -0.12,
                               "s2.x": 0.0254, "s2.y": 0.0508, "s2.z": -0.0762,
                               "s2.qw": 0.7071, "s2.qx": 0.0, "s2.qy": -0.7071, "s2.qz": 0.0})
    assert d.ascii_records == 2 and d.errors == 0 and d.dropped == 0
    bad = b"01  1.00  2.00\r\n"  # two values: no output list gives that (nor is it a binary record)
    assert vals(d.feed(bad + euler)) == vals(Fastrak().feed(euler)) and d.errors == 1


def test_fastrak_binary_record_whose_floats_start_with_cr_lf():
    """Bug: found by the 10-minute soak - a binary record whose first float begins 0x0D 0x0A was
    taken for an empty ASCII record and lost (11 records in 600,000)."""
    rec = bytes.fromhex("3031200d0a21c138ed5f42ea3e3bc11af5683fbeb2d2bd2018d9bd715cc6be20")
    d = Fastrak()
    x = struct.unpack("<f", rec[3:7])[0]
    assert vals(d.feed(rec + rec))["s1.x"] == pytest.approx(x * 0.0254) and d.errors == 0 and d.frames == 2


def test_fastrak_binary_with_cr_lf_and_euler():
    """Bug: a binary record ended by CR LF (output list item 1) was rejected for its missing space."""
    pose = struct.pack("<7f", 10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0)
    d = Fastrak()
    v = vals(d.feed(b"01 " + pose + b"\r\n" + b"03A" + pose + b" \r\n"))
    assert v["s1.x"] == pytest.approx(0.254) and v["s3.qw"] == 1.0 and d.errors == 0 and d.dropped == 0
    e = Fastrak(orient="euler")
    v = vals(e.feed(b"01 " + struct.pack("<6f", 1.0, 2.0, 3.0, 90.0, -45.0, 10.0) + b" "))
    assert v == pytest.approx({"s1.x": 0.0254, "s1.y": 0.0508, "s1.z": 0.0762, "s1.az": 90.0,
                               "s1.el": -45.0, "s1.roll": 10.0})


def test_flock_group_mode_and_extended_range():
    """Bug: group mode's address byte after each record, and the extended-range scale, were unknown."""
    # pos words 0x4000 (lsb 0x00, msb 0x20): 16384 of 32768 -> half the range; addresses 2 then 5
    rec = bytes([0x80, 0x20, 0x00, 0x20, 0x00, 0x20])
    d = Flock(format="pos", group=True, range=144)
    v = vals(d.feed(rec + b"\x02" + rec + b"\x05"))
    assert v == pytest.approx({"s2.x": 72 * 0.0254, "s2.y": 72 * 0.0254, "s2.z": 72 * 0.0254,
                               "s5.x": 72 * 0.0254, "s5.y": 72 * 0.0254, "s5.z": 72 * 0.0254})
    assert d.feed(rec + b"\x7f" + rec + b"\x01") and d.errors == 1  # address 127: no such bird
    with pytest.raises(ValueError, match="range=50"):
        Flock(range=50)


def test_flock_pos_angles_words():
    # word 0x4000 (=16384): lsb byte = (0x4000>>2)&0x7F = 0x00, msb = (0x4000>>9)&0x7F = 0x20
    rec = bytes([0x80, 0x20]) + bytes([0x00, 0x60]) * 2 + bytes([0x00, 0x20]) * 3
    d = Flock()
    v = vals(d.feed(b"\x01\x02" + rec))
    assert v["s1.x"] == pytest.approx(16384 * 36 / 32768 * 0.0254)
    assert v["s1.y"] == pytest.approx(-16384 * 36 / 32768 * 0.0254)  # 0x60<<9 = 0xC000 = -16384
    assert v["s1.az"] == pytest.approx(90.0) and d.dropped == 2


def test_flock_new_sync_byte_breaks_a_short_record():
    d = Flock(format="pos")
    out = d.feed(bytes([0x80, 0x20, 0x00]) + bytes([0x80, 0x20, 0x00, 0x20, 0x00, 0x20]))
    assert len(out) == 3 and d.errors == 1


# -- SpaceMouse ------------------------------------------------------------------------
def test_spacemouse_classic_reports():
    d = SpaceMouse()
    t = vals(d.feed(bytes([1]) + struct.pack("<3h", 350, -175, 0)))
    r = vals(d.feed(bytes([2]) + struct.pack("<3h", 0, 700, -700)))
    b = vals(d.feed(b"\x03\x02\x00"))
    assert t == {"tx": 1.0, "ty": -0.5, "tz": 0.0}
    assert r == {"rx": 0.0, "ry": 1.0, "rz": -1.0}
    assert b == {"b0": 0.0, "b1": 1.0}


def test_spacemouse_single_report_layout_and_garbage():
    d = SpaceMouse()
    v = vals(d.feed(bytes([1]) + struct.pack("<6h", 35, 70, 105, 140, 175, 210)))
    assert v == pytest.approx({"tx": 0.1, "ty": 0.2, "tz": 0.3, "rx": 0.4, "ry": 0.5, "rz": 0.6})
    assert d.feed(b"\x02\x01") == [] and d.errors == 1
    assert d.feed(b"\x99\x00") == [] and d.ignored == 1
    assert vals(d.feed(b"\x17\x50")) == {"battery": 0.8}


# -- OSC / VMC ---------------------------------------------------------------------------
# "/glove/index" ,f 0.5  and  "/glove/xy" ,ffs 1.0 2.0 "x"
MSG = b"/glove/index\x00\x00\x00\x00,f\x00\x00\x3f\x00\x00\x00"
MSG3 = b"/glove/xy\x00\x00\x00,ffs\x00\x00\x00\x00\x3f\x80\x00\x00\x40\x00\x00\x00x\x00\x00\x00"


def test_osc_address_to_channel_and_extra_arguments():
    assert vals(Osc().feed(MSG)) == {"glove.index": 0.5}
    assert vals(Osc().feed(MSG3)) == {"glove.xy": 1.0, "glove.xy.1": 2.0}
    assert vals(Osc(vectors=True).feed(MSG3)) == {"glove.xy": (1.0, 2.0)}


def test_osc_bundle_with_timetag_is_one_batch():
    tag = struct.pack(">II", 2208988800 + 100, 2**31)  # Unix 100.5 s
    bundle = b"#bundle\x00" + tag + struct.pack(">i", len(MSG)) + MSG + struct.pack(">i", len(MSG3)) + MSG3
    out = Osc().feed(bundle, 5)
    assert [s.channel for s in out] == ["glove.index", "glove.xy", "glove.xy.1"]
    assert all(s.device_time == 100.5 and s.host_ns == 5 for s in out)


def test_osc_parse_errors_are_counted():
    d = Osc()
    assert d.feed(b"/x\x00\x00,i\x00\x00") == [] and d.errors == 1  # int argument missing
    assert d.feed(b"#bundle\x00\x00") == [] and d.errors == 2


def _osc(address, tags, *payload):
    def pad(b):
        return b + b"\x00" * (4 - len(b) % 4)
    return pad(address) + pad(b"," + tags) + b"".join(payload)


def test_vmc_blend_values_apply_atomically_both_spellings():
    d = Vmc()
    val1 = _osc(b"/VMC/Ext/Blend/Val", b"sf", b"eyeBlink_L\x00\x00", struct.pack(">f", 0.25))
    val2 = _osc(b"/VMC/Ext/Blend/Val", b"sf", b"jawOpen\x00", struct.pack(">f", 0.75))
    apply = _osc(b"/VMC/Ext/Blend/Apply", b"")
    assert d.feed(val1) == [] and d.feed(val2) == []
    out = d.feed(apply)
    assert vals(out) == {"eyeBlinkLeft": 0.25, "jawOpen": 0.75}
    assert d.feed(apply) == []


def test_vmc_bone_and_root_pose_ignoring_unknown_and_extra():
    pose = struct.pack(">7f", 1, 2, 3, 0, 0, 0, 1)
    bone = _osc(b"/VMC/Ext/Bone/Pos", b"sfffffff", b"Head\x00\x00\x00\x00", pose)
    root = _osc(b"/VMC/Ext/Root/Pos", b"sffffffff", b"root\x00\x00\x00\x00", pose, struct.pack(">f", 9))
    other = _osc(b"/VMC/Ext/Cam", b"f", struct.pack(">f", 1))
    d = Vmc()
    v = vals(d.feed(bone) + d.feed(root) + d.feed(other))
    assert v["Head.px"] == 1.0 and v["Head.qw"] == 1.0 and v["root.pz"] == 3.0
    assert len(v) == 14 and d.ignored == 1 and d.errors == 0


def test_vmc_blend_names_past_the_limit_are_counted():
    """Bug: Blend/Val names past 4096 were dropped without a count."""
    from devices.decoders.osc import MAX_PENDING

    d = Vmc()
    for k in range(MAX_PENDING + 3):
        d.feed(_osc(b"/VMC/Ext/Blend/Val", b"sf", f"n{k:05d}\x00\x00".encode(), struct.pack(">f", 0.5)))
    d.feed(_osc(b"/VMC/Ext/Blend/Val", b"sf", b"n00000\x00\x00", struct.pack(">f", 0.25)))  # a held name: updated
    out = d.feed(_osc(b"/VMC/Ext/Blend/Apply", b""))
    assert len(out) == MAX_PENDING and d.overflow == 3 and vals(out)["n00000"] == 0.25


def test_vmc_time_is_a_value_not_a_device_clock():
    """Bug: /VMC/Ext/T (the sender's seconds since it started) was taken as the device clock."""
    msg = _osc(b"/VMC/Ext/T", b"f", struct.pack(">f", 12.5))
    (s,) = Vmc().feed(msg, 3)
    assert (s.channel, s.value, s.device_time, s.host_ns) == ("time", 12.5, None, 3)
    tag = struct.pack(">II", 2208988800 + 100, 0)  # in a bundle the bundle's timetag is the clock
    (s,) = Vmc().feed(b"#bundle\x00" + tag + struct.pack(">i", len(msg)) + msg, 3)
    assert s.device_time == 100.0


# -- MIDI ----------------------------------------------------------------------------------
def test_midi_notes_bend_program_running_status():
    d = Midi()
    out = d.feed(bytes([0x90, 36, 127, 38, 64, 0xF8, 36, 0, 0x80, 38, 10, 0xE1, 0x7F, 0x7F, 0xC2, 5]))
    assert [(s.channel, round(s.value, 4)) for s in out] == [
        ("note.1.36", 1.0), ("note.1.38", round(64 / 127, 4)), ("note.1.36", 0.0), ("note.1.38", 0.0),
        ("bend.2", round(8191 / 8192, 4)), ("program.3", 5.0)]


def test_midi_same_note_on_two_channels_does_not_cancel():
    """Bug: notes were named without their MIDI channel, so a release on channel 2 ended a note held on 1."""
    d = Midi()
    out = d.feed(bytes([0x90, 36, 127, 0x81, 36, 0, 0xA0, 60, 64, 0xA3, 60, 32]))
    assert [(s.channel, s.value) for s in out] == [("note.1.36", 1.0), ("note.2.36", 0.0),
                                                   ("aftertouch.1.60", 64 / 127), ("aftertouch.4.60", 32 / 127)]


def test_midi_cc_32_63_are_plain_controls_by_default():
    """Bug: any CC 32-63 after CC n-32 was taken as its LSB: a nanoKONTROL2's Solo 1 (CC 32) moved fader 1."""
    d = Midi()
    out = d.feed(bytes([0xB0, 0, 127, 0xB0, 32, 127, 0xB0, 0, 64, 0xB0, 32, 0]))
    assert [(s.channel, s.value) for s in out] == [("cc.1.0", 1.0), ("cc.1.32", 1.0), ("cc.1.0", 64 / 127),
                                                   ("cc.1.32", 0.0)]


def test_midi_14bit_cc_pairs_where_asked_and_msb_reset():
    d = Midi(hires={7})
    out = d.feed(bytes([0xB0, 7, 100]))
    assert vals(out) == {"cc.1.7": pytest.approx((100 << 7) / 16383)}
    out = d.feed(bytes([0xB0, 39, 64]))  # LSB of CC 7
    assert vals(out) == {"cc.1.7": pytest.approx((100 << 7 | 64) / 16383)}
    out = d.feed(bytes([0xB0, 7, 50]))  # new MSB resets the LSB
    assert vals(out) == {"cc.1.7": pytest.approx((50 << 7) / 16383)}
    assert vals(d.feed(bytes([0xB0, 40, 5]))) == {"cc.1.40": 5 / 127}  # CC 8 is not 14-bit: 40 is its own
    assert d.feed(bytes([0xB1, 39, 1])) == []  # an LSB before its MSB (channel 2) waits for it
    assert vals(d.feed(bytes([0xB3, 74, 127]))) == {"cc.4.74": 1.0}


def test_midi_hires_option_parses_ranges_and_rejects_non_msb_controllers():
    from devices.decoders.midi import parse_hires

    assert parse_hires("0-31") == frozenset(range(32))
    assert parse_hires("1,7,10-12") == {1, 7, 10, 11, 12} and parse_hires("") == frozenset()
    for bad in ("32", "5-40", "x", "7-3"):
        with pytest.raises(ValueError, match="hires="):
            parse_hires(bad)


def test_midi_nrpn():
    d = Midi()
    out = d.feed(bytes([0xB0, 99, 1, 98, 2, 6, 64, 38, 1]))
    assert [s.channel for s in out] == ["nrpn.1.130", "nrpn.1.130"]
    assert out[-1].value == pytest.approx((64 << 7 | 1) / 16383)
    assert vals(d.feed(bytes([0xB0, 101, 0, 100, 0, 6, 2]))) == {"cc.1.6": pytest.approx(2 / 127)}


def test_midi_status_byte_ends_pending_system_common_data():
    # Song Position Pointer (F2) wants 2 data bytes; a program change cuts it short.
    # Found by the fuzz test: the skipped data used to swallow the next messages' bytes.
    d = Midi()
    out = d.feed(bytes([0xF2, 0xC0, 0x00, 0xC0, 0x05]))
    assert [(s.channel, s.value) for s in out] == [("program.1", 0.0), ("program.1", 5.0)]
    assert d.errors == 1
    d = Midi()
    out = d.feed(bytes([0xF3, 0xF0, 0x01, 0xF7, 0xC0, 0x02]))  # Song Select cut by SysEx
    assert [(s.channel, s.value) for s in out] == [("program.1", 2.0)] and d.errors == 1


def test_midi_sysex_and_cut_messages():
    d = Midi()
    out = d.feed(bytes([0xF0, 1, 2, 3, 0xF7, 0x90, 60, 0xB0, 1, 127]))
    assert vals(out) == {"cc.1.1": 1.0} and d.errors == 1
