"""The weather report: a scripted performance of the Frog's two actors, as a take of wire-level device data.

    python -m rigs.frog.weather OUT.mcap

About 60 s, after the paper's Fig. 1: the Frog greets the viewers, turns to the map,
is sad about the rain in the north, happy about the sun in the south, frightened by a
storm in the west, and signs off pleased with itself; it speaks five lines with
visemes. Three devices play it, as in the studio of `mapping.toml`:

- ``glove``: the face puppeteer's 5DT data glove (classic 9-byte reports, 100 Hz): the
  smile (index), the brows (middle), blinks (little), the gaze (wrist roll and pitch),
  a little jaw between the words (thumb);
- ``body``: the body performer's FASTRAK (32-byte binary records, 120 Hz, one per station):
  the head sensor (station 1) turns the head to the map and back, nods, tilts, leans and
  bounces; the wrist sensors (stations 2 left, 3 right: `wrists`) wave hello, point at the
  map, open the palms at the storm, shrug with the hands, put a thumb up and wave goodbye;
- ``desk``: the MIDI desk (note messages): the director's pads fire the expressions
  (channel 1, notes 36-43), the lip-sync operator plays the visemes (channel 2).

Every value goes to the device's bytes (`devices.decoders` encoders' formats, built
here), then through the same decoder the live device uses, and the samples are written
by `devices.recording.Recorder` on a virtual clock (the sample times are the script's,
offset 0). So the take is what the studio's devices would have sent, and the generator,
not a binary, is the source: the rig build writes it (``weather.mcap`` in the rig
directory; `weather_take_path` finds it), deterministically.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .expressions import EMOTION_NOTES, VISEME_NOTES

__all__ = ["DURATION", "SCRIPT", "LINES", "weather_take_path", "write_take", "viseme_track", "performance", "wrists"]

DURATION = 60.0
GLOVE_RATE, BODY_RATE = 100.0, 120.0
T0_NS = 1_000_000_000  # the take starts one second into the virtual clock
INCH = 0.0254
URLS = {"glove": "serial:///dev/ttyUSB0?protocol=5dt", "body": "serial:///dev/ttyUSB1?protocol=fastrak",
        "desk": "midi://nanoPAD2"}

# (start s, text) of the spoken lines
LINES = [
    (1.2, "good evening, and welcome to the weather"),
    (8.4, "let us look at the map"),
    (16.0, "in the north it rains all day long"),
    (28.2, "but in the south the sun shines, up to twenty five degrees"),
    (40.0, "later a storm comes in from the west"),
    (49.5, "that was the weather. have a lovely evening"),
]

# (start s, end s, expression) fired from the director's pads
SCRIPT = [
    (0.3, 5.0, "happy"),
    (15.0, 24.5, "sad"),
    (26.8, 36.5, "happy"),
    (39.5, 44.5, "frightened"),
    (44.8, 47.8, "sceptic"),
    (49.0, 58.5, "self_satisfied"),
]

_LETTERS = {  # grapheme -> Oculus viseme (a plain reading: enough for a puppet's lip sync)
    "a": "aa", "e": "E", "i": "I", "o": "O", "u": "U", "y": "I",
    "p": "PP", "b": "PP", "m": "PP", "f": "FF", "v": "FF", "t": "DD", "d": "DD",
    "k": "kk", "g": "kk", "c": "kk", "q": "kk", "x": "kk", "j": "CH", "s": "SS", "z": "SS",
    "n": "nn", "l": "nn", "r": "RR", "w": "U", "h": "sil",
}
_DIGRAPHS = {"th": "TH", "ch": "CH", "sh": "CH", "ee": "I", "oo": "U", "ou": "U", "ea": "I"}
PHONE = 0.085  # seconds per sound
PAUSE = 0.16   # between words


def viseme_track(start: float, text: str) -> list[tuple[float, float, str]]:
    """[(on, off, viseme)] for `text` spoken from `start`: graphemes to the 15 visemes, fixed pace."""
    out: list[tuple[float, float, str]] = []
    t = start
    for word in text.replace(",", " ,").replace(".", " .").split():
        if word in (",", "."):
            t += 2.5 * PAUSE
            continue
        i = 0
        while i < len(word):
            pair = word[i:i + 2]
            if pair in _DIGRAPHS:
                v, i = _DIGRAPHS[pair], i + 2
            else:
                v, i = _LETTERS.get(word[i], "sil"), i + 1
            if v != "sil":
                if out and out[-1][2] == v and abs(out[-1][1] - t) < 1e-9:
                    out[-1] = (out[-1][0], t + PHONE, v)  # a doubled sound is held
                else:
                    out.append((t, t + PHONE * 0.92, v))
            t += PHONE
        t += PAUSE
    return out


def _ease(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _env(t, t0, t1, t2, t3):
    return np.minimum(_ease((t - t0) / max(t1 - t0, 1e-9)), 1.0 - _ease((t - t2) / max(t3 - t2, 1e-9)))


def _blinks(t, times, close=0.07, hold=0.05, open_=0.12):
    out = np.zeros_like(t)
    for b in times:
        out = np.maximum(out, _env(t, b, b + close, b + close + hold, b + close + hold + open_))
    return out


def performance(t: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Channel values over time: {"glove": {thumb..little 0..1, pitch, roll degrees},
    "body": {x, y, z metres, yaw, pitch, roll degrees}} (the desk is events, `desk_events`)."""
    words = np.zeros_like(t)
    for start, text in LINES:
        track = viseme_track(start, text)
        words = np.maximum(words, _env(t, track[0][0] - 0.1, track[0][0], track[-1][1], track[-1][1] + 0.2))
    glove = {
        "thumb": 0.08 + 0.1 * words * (0.5 + 0.5 * np.sin(2 * np.pi * 5.3 * t)),  # the jaw between the visemes
        "index": 0.3 + 0.25 * _env(t, 27.0, 28.0, 35.0, 36.5) + 0.2 * _env(t, 0.5, 1.0, 4.0, 5.0),
        "middle": 0.15 + 0.7 * _env(t, 1.0, 1.3, 2.2, 2.8) + 0.6 * _env(t, 28.3, 28.6, 30.0, 30.6)
        + 0.8 * _env(t, 40.0, 40.3, 43.5, 44.3) + 0.5 * _env(t, 50.0, 50.3, 51.5, 52.0),
        "ring": 0.1 + 0.5 * _env(t, 17.3, 17.5, 17.9, 18.2),
        "little": 0.1 + 0.85 * _blinks(t, [2.6, 7.2, 13.5, 21.0, 25.5, 33.8, 38.2, 45.5, 53.0]) +
        0.85 * _env(t, 56.6, 56.9, 57.6, 58.2),
        # the gaze: roll > 90 looks to the frog's left (the map), pitch < 90 down at the rain
        "roll": 90.0 + 38.0 * (_env(t, 6.5, 7.2, 13.0, 13.8) + _env(t, 26.5, 27.2, 32.5, 33.4))
        - 30.0 * _env(t, 44.8, 45.2, 47.2, 47.8),
        "pitch": 90.0 - 35.0 * _env(t, 16.5, 17.2, 20.5, 21.5) + 30.0 * _env(t, 29.0, 29.6, 31.5, 32.2),
    }
    body = {
        "yaw": 26.0 * (_env(t, 6.2, 7.3, 13.2, 14.2) + _env(t, 26.3, 27.3, 32.8, 33.8)) + 2.0 * np.sin(0.7 * t),
        "pitch": 11.0 * _env(t, 17.0, 17.6, 19.5, 20.3) + 9.0 * _env(t, 53.6, 54.0, 54.4, 55.0)
        - 7.0 * _env(t, 49.0, 49.8, 52.5, 53.3) + 6.0 * _env(t, 1.0, 1.3, 1.6, 2.0),
        "roll": 9.0 * _env(t, 8.4, 9.0, 11.5, 12.2) - 8.0 * _env(t, 44.8, 45.3, 47.0, 47.7),
        "x": 0.18 * (_env(t, 6.5, 7.5, 13.0, 14.0) + _env(t, 26.5, 27.5, 32.5, 33.5)),
        "y": 1.5 + 0.07 * _env(t, 34.0, 34.2, 34.3, 34.55) + 0.07 * _env(t, 34.6, 34.8, 34.9, 35.15)
        - 0.07 * _env(t, 40.2, 40.5, 42.8, 43.4) + 0.01 * np.sin(2 * np.pi * 0.25 * t),
        "z": -0.12 * _env(t, 40.2, 40.6, 43.0, 43.6) + 0.1 * _env(t, 8.5, 9.2, 12.0, 12.8),
    }
    return {"glove": glove, "body": body}


def wrists(t: np.ndarray) -> dict[int, dict[str, np.ndarray]]:
    """The body performer's wrists over time: {station: {x, y, z metres, roll degrees}} (station 2 the
    left wrist, 3 the right; they hang at y = 1.0, a quarter metre out and forward). The left waves
    hello (raised, bobbing), points at the map on the frog's left while the head turns there, both
    roll palm up at the storm and come forward in the sceptic's shrug; at the goodbye the left puts
    a thumb up (rolled back) and the right waves."""
    storm = _env(t, 40.3, 40.8, 43.2, 43.8)
    shrug = _env(t, 44.9, 45.4, 47.2, 47.8)
    bob = 0.65 + 0.15 * np.sin(2 * np.pi * 2.5 * t)  # a wave: the raised hand bobs
    left = {
        "x": 0.25 + 0.55 * (_env(t, 7.0, 7.8, 12.8, 13.6) + _env(t, 27.0, 27.8, 32.3, 33.2)),
        "y": 1.0 + bob * _env(t, 0.6, 1.2, 3.6, 4.4),
        "z": 0.25 + 0.3 * shrug,
        "roll": 90.0 * storm - 85.0 * _env(t, 50.5, 51.0, 53.0, 53.6),
    }
    right = {
        "x": np.full_like(t, -0.25),
        "y": 1.0 + bob * _env(t, 55.5, 56.0, 58.3, 59.0),
        "z": 0.25 + 0.3 * shrug,
        "roll": -90.0 * storm,
    }
    return {2: left, 3: right}


def desk_events() -> list[tuple[float, bytes]]:
    """(time s, MIDI bytes) of the desk: expression pads (channel 1) and visemes (channel 2)."""
    ev: list[tuple[float, bytes]] = []
    for t0, t1, name in SCRIPT:
        note = EMOTION_NOTES[name]
        ev += [(t0, bytes([0x90, note, 110])), (t1, bytes([0x80, note, 0]))]
    for start, text in LINES:
        for on, off, vis in viseme_track(start, text):
            note = VISEME_NOTES[f"viseme_{vis}"]
            ev += [(on, bytes([0x91, note, 100])), (off, bytes([0x81, note, 0]))]
    ev.sort(key=lambda e: (round(e[0], 6), e[1][0] & 0xF0 == 0x90))  # offs before ons at the same time
    return ev


def _glove_frame(v: dict, k: int) -> bytes:
    from devices.decoders.fivedt import encode_classic

    fingers = [min(255, max(0, int(round(v[c][k] * 255)))) for c in ("thumb", "index", "middle", "ring", "little")]
    # wrist angles to bytes as the glove sends them (truncated, so level, 90°, is 127 and never the 0x80 header)
    return encode_classic(fingers, int(v["pitch"][k] * 255 / 180), int(v["roll"][k] * 255 / 180))


def _quat_polhemus(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of R = Rz(yaw)·Ry(pitch)·Rx(roll), degrees (the FASTRAK's own Euler order)."""
    y, p, r = (np.radians(a) / 2 for a in (yaw, pitch, roll))
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def _body_frame(v: dict, k: int) -> bytes:
    """Station 1's record (the head), then the wrists' (v["wrists"]: `wrists`), as the FASTRAK sends them."""
    from devices.decoders.trackers import encode_fastrak

    pos = tuple(float(v[c][k]) / INCH for c in ("x", "y", "z"))
    quat = _quat_polhemus(float(v["yaw"][k]), float(v["pitch"][k]), float(v["roll"][k]))
    out = encode_fastrak(1, pos, tuple(float(q) for q in quat))
    for station, w in v["wrists"].items():
        pos = tuple(float(w[c][k]) / INCH for c in ("x", "y", "z"))
        quat = _quat_polhemus(0.0, 0.0, float(w["roll"][k]))
        out += encode_fastrak(station, pos, tuple(float(q) for q in quat))
    return out


def write_take(path: str | Path, duration: float = DURATION) -> dict:
    """Write the weather report take to `path` (MCAP, atomically). Returns {alias: samples}."""
    from devices.decoders.fivedt import FiveDTClassic
    from devices.decoders.midi import Midi
    from devices.decoders.trackers import Fastrak
    from devices.recording import Recorder

    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    streams: list[tuple[int, int, str, bytes]] = []  # (t_ns, order, alias, bytes)
    for alias, rate, frame in (("glove", GLOVE_RATE, _glove_frame), ("body", BODY_RATE, _body_frame)):
        t = np.arange(int(duration * rate) + 1) / rate
        values = performance(t)[alias]
        if alias == "body":
            values = {**values, "wrists": wrists(t)}
        for k, tk in enumerate(t):
            streams.append((T0_NS + int(round(tk * 1e9)), 0 if alias == "glove" else 1, alias, frame(values, k)))
    for k, (tk, data) in enumerate(desk_events()):
        if tk <= duration:
            streams.append((T0_NS + int(round(tk * 1e9)), 2, "desk", data))
    streams.sort(key=lambda s: (s[0], s[1]))
    decoders = {"glove": FiveDTClassic(), "body": Fastrak(stations=3), "desk": Midi()}
    rec = Recorder(str(tmp), flush_interval=1e9, offset_ns=0)
    for alias in ("glove", "body", "desk"):
        rec.add_device(alias, URLS[alias])
    for t_ns, _, alias, data in streams:
        samples = decoders[alias].feed(data, t_ns)
        if samples:
            rec.write(alias, samples)
    from . import voice

    if voice.available():  # the spoken lines, as a show with a microphone records them (rigs/frog/voice.py)
        voice.write_voice(rec, T0_NS, LINES, duration)
    rec.close()
    for alias, d in decoders.items():
        if d.errors or d.dropped:
            raise RuntimeError(f"weather take: the {alias} decoder rejected its own bytes ({d.errors} errors, "
                               f"{d.dropped} bytes dropped)")
    tmp.replace(path)
    return dict(rec.counts)


def weather_take_path() -> Path:
    """The weather report take of the bundled Frog (built with the rig into the user's cache)."""
    from runtime.rig import bundled_rig

    return (bundled_rig("frog") / "weather.mcap").resolve()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m rigs.frog.weather OUT.mcap", file=sys.stderr)
        return 2
    counts = write_take(args[0])
    print(f"wrote {args[0]}: {', '.join(f'{a} {n} samples' for a, n in counts.items())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

