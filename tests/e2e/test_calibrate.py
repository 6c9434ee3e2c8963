"""`mimesys calibrate` against a 5DT glove on a pty whose fingers span known ranges."""

from __future__ import annotations

import math

import pytest

from runtime.cli import main

pytestmark = [pytest.mark.devices, pytest.mark.slow]

SPANS = {"thumb": (0.20, 0.70), "index": (0.05, 0.95), "middle": (0.30, 0.60)}
REST = 1.0


class KnownGlove:
    """Fingers at the bottom of their span while resting, then sweeping it (the performer's range phase)."""

    kind = "glove"

    def values(self, t: float) -> dict:
        out = {"ring": 0.5, "little": 0.5, "pitch": 90.0, "roll": 90.0}
        for k, (name, (lo, hi)) in enumerate(SPANS.items()):
            if t < REST + 0.5:
                out[name] = lo
            else:
                out[name] = lo + (hi - lo) * (0.5 - 0.5 * math.cos(2 * math.pi * (1.1 + 0.3 * k) * (t - REST - 0.5)))
        return out


MAPPING = """\
# Glove mapping for the calibration test.   Comments and odd spacing must survive.
[devices]
glove = "serial://{link}?protocol=5dt"   # the puppeteer's glove
face  = "vmc://127.0.0.1:39539"

[[motion]]
name   = "{m0}"
input  = "glove.thumb"    # thumb opens the jaw
range  = [0.1, 0.85]      # calibrated
curve  = "smoothstep"

[[motion]]
name = "{m1}"
input = "glove.index"
range = [1.0, 0.0]        # reversed: an open finger rests the motion

  [[motion]]
  name = "{m2}"
  input = "glove.middle * 2"

[[motion]]
name = "{m3}"
input = "max(glove.ring, face.jawOpen)"   # reads another device too: left alone
"""


@pytest.mark.parametrize("profile", [None, "alice"])
def test_calibrate_writes_known_ranges_keeping_the_file(tmp_path, capsys, profile):
    """Catches: ranges measured wrongly (sampling only part of the phase, stale values), a reversed range
    turned around, an entry of another device touched, comments or layout lost on writing, no .bak."""
    pytest.importorskip("serial")
    pytest.importorskip("tomlkit")
    from devices.sim.serial import PtyDevice

    from tests.show.rig_dirs import make_rig

    rig = make_rig(tmp_path / "ball")
    names = [f"m{k}" for k in range(4)]
    link = str(tmp_path / "glove")
    mapping = tmp_path / "mapping.toml"
    text = MAPPING.format(link=link, m0=names[0], m1=names[1], m2=names[2], m3=names[3])
    mapping.write_text(text)
    sim = PtyDevice("5dt", link, rate=100)
    sim.performer = KnownGlove()
    argv = ["calibrate", str(rig), "--input", f"glove=serial://{link}?protocol=5dt", "--mapping", str(mapping),
            "--rest", str(REST), "--range", "3"]
    if profile:
        argv += ["--profile", profile]
    with sim.start():
        assert main(argv) == 0
    print(capsys.readouterr().out)
    new = mapping.read_text()
    assert (tmp_path / "mapping.toml.bak").read_text() == text
    import tomllib

    doc = tomllib.loads(new)
    if profile:
        got = doc["profiles"][profile]
        assert new.startswith(text)                 # the file itself is untouched, the profile appended
        ranges = {n: got[n] for n in names[:3]}
    else:
        ranges = {m["name"]: m["range"] for m in doc["motion"] if "range" in m}
    (t_lo, t_hi), (i_lo, i_hi), (m_lo, m_hi) = SPANS.values()
    for (lo, hi), (want_lo, want_hi) in ((ranges[names[0]], SPANS["thumb"]), (ranges[names[1]][::-1], SPANS["index"])):
        assert abs(lo - want_lo) <= 0.02 * (want_hi - want_lo) + 1 / 255
        assert abs(hi - want_hi) <= 0.02 * (want_hi - want_lo) + 1 / 255
    assert ranges[names[1]][0] > ranges[names[1]][1]           # still reversed
    m2 = ranges[names[2]]                                       # the expression's value: 2 * middle
    assert abs(m2[0] - 2 * m_lo) <= 0.04 * (m_hi - m_lo) + 2 / 255 and abs(m2[1] - 2 * m_hi) <= 0.04 * (m_hi - m_lo) + 2 / 255
    if not profile:
        # byte for byte: putting the old numbers back gives the original file
        restored = new
        for name, old in ((names[0], "[0.1, 0.85]"), (names[1], "[1.0, 0.0]")):
            restored = restored.replace(f"[{ranges[name][0]}, {ranges[name][1]}]", old, 1)
        restored = restored.replace(f'  input = "glove.middle * 2"\n  range = [{m2[0]}, {m2[1]}]\n',
                                    '  input = "glove.middle * 2"\n')  # a new key follows its table's indent
        assert restored == text, new
