"""Writes the expression tables of the Frog's mapping files (committed; rerun after editing expressions.py).

    python -m rigs.frog.make_mappings

- ``mapping.toml``: its hand-written part (devices and motions, everything above the
  `MARKER` line) is kept; below it, the eight emotions fired from a pad desk (notes
  36-43 on channel 1, velocity-scaled), the six gestures (notes 44-49) and the 15 visemes
  (channel 2, from middle C);
- ``mapping-arkit.toml``: an ARKit phone over VMC or Live Link Face (every ARKit-named motion
  follows the face with no entry; the VMC Head bone or Live Link's head angles turn the head,
  its eye angles join the gaze shapes), emotions on the window's keys 1-8;
- ``mapping-desk.toml``: a MIDI pad/fader desk alone (a Korg nanoKONTROL2 layout: faders
  ride gestures and the throat, the pads of a nanoPAD on the same port fire the emotions);
- ``mapping-weather.toml``: mapping.toml without devices or face tracker, for performing the
  weather report take (its devices come from the take).
"""

from __future__ import annotations

from pathlib import Path

from .expressions import BLINK_FLAGS, EMOTION_NOTES, GESTURE_NOTES, GESTURES, HJORTSJO, VISEME_NOTES, VISEMES

HERE = Path(__file__).resolve().parent
MARKER = "# ================================================================= expressions (make_mappings.py writes below)"

EMOTION = {"kind": "momentary", "attack": 0.25, "hold": 0.0, "release": 0.6, "mode": "max", "group": "emotion"}
GESTURE = {"kind": "momentary", "attack": 0.3, "hold": 0.0, "release": 0.8, "mode": "max", "group": "gesture"}
VISEME = {"kind": "momentary", "attack": 0.04, "hold": 0.0, "release": 0.08, "mode": "max", "group": "viseme"}
# the voice (devices/voice): each viseme's weight is the expression's amplitude, frame by frame; the
# analyser's own attack and release shape it, so the envelope adds none
VOICE = {"kind": "momentary", "attack": 0.0, "hold": 0.0, "release": 0.0, "mode": "max", "follow": True}


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    return f'"{v}"'


def expression_table(name: str, weights: dict[str, float], trigger: str, settings: dict, **extra) -> str:
    w = ", ".join(f"{k} = {_value(float(x))}" for k, x in weights.items())
    lines = ["[[expression]]", f'name    = "{name}"', f"weights = {{ {w} }}", f'trigger = "{trigger}"']
    for k, v in {**settings, **extra}.items():
        lines.append(f"{k:<7} = {_value(v)}")
    return "\n".join(lines) + "\n"


def emotions(trigger_of) -> str:
    out = []
    for name, weights in HJORTSJO.items():
        flags = {"blink": BLINK_FLAGS[name]} if name in BLINK_FLAGS else {}
        out.append(expression_table(name, weights, trigger_of(name), EMOTION, **flags))
    return "\n".join(out)


def gestures(trigger_of) -> str:
    """The body performer's gestures as pads (over the wrist trackers: mode max), one at a time."""
    return "\n".join(expression_table(name, weights, trigger_of(name), GESTURE) for name, weights in GESTURES.items())


def visemes(trigger_of) -> str:
    out = []
    for name, weights in VISEMES.items():
        extra = {"default": True} if name == "viseme_sil" else {}
        out.append(expression_table(name, weights, trigger_of(name), VISEME, mouth="blend", **extra))
    return "\n".join(out)


def voice(alias: str = "mic") -> str:
    from devices.voice.visemes import SPOKEN

    out = []
    for name, weights in VISEMES.items():
        if name[len("viseme_"):] in SPOKEN:
            out.append(expression_table("voice_" + name[len("viseme_"):], weights, f"{alias}.{name}", VOICE))
    return "\n".join(out)


def studio_section() -> str:
    return "\n".join([
        MARKER,
        "# The eight of the paper's Fig. 7 on a pad desk (velocity scales them), one at a time; the",
        "# visemes on channel 2 for the spoken lines (they take over the mouth while they sound).",
        "",
        emotions(lambda n: f"desk.note.1.{EMOTION_NOTES[n]}"),
        "# the body performer's gestures on the next six pads (44-49), for the director",
        "",
        gestures(lambda n: f"desk.note.1.{GESTURE_NOTES[n]}"),
        visemes(lambda n: f"desk.note.2.{VISEME_NOTES[n]}"),
        "# the voice: the mic's viseme weights (devices/voice) shape the mouth, over the glove's jaw",
        "",
        voice(),
    ])


ARKIT_HEAD = '''# The Frog driven by an ARKit phone: over VMC (iFacialMocap, Waidayo, VTube Studio's VMC
# output, or any "perfect sync" sender, to this machine's port 39539), or straight from the
# Live Link Face app (its target: this machine, port 11111). Either sends the 52 ARKit blend
# shapes and the head; every motion named with an ARKit name follows the face with no entry
# ([auto]); the entries below add the head, the eyes' angles and the Frog's extras.
#   mimesys perform frog --mapping mapping-arkit.toml                       (VMC)
#   mimesys perform frog --mapping mapping-arkit.toml --input face=livelink://0.0.0.0:11111
# (the rig directory holds this file: `mimesys rig check frog` prints where)

[devices]
face = "vmc://0.0.0.0:39539"

[auto]
face = "arkit"

# The head, from whichever phone is on (a source that sent nothing reads 0, so max() takes
# the one that is there):
# - VMC: the Head bone, face.Head.yaw / pitch / roll (Unity angles, degrees): + yaw turns the
#   head to its right, + pitch nods, + roll tilts it right;
# - Live Link Face: HeadYaw, HeadPitch, HeadRoll, read as face.head.yaw / pitch / roll (the
#   channels headYaw, headPitch, headRoll): radians, as the app sends them (57.29578 * makes
#   them degrees). Their sign follows the app's mirroring (Unreal flips yaw and roll for an
#   unmirrored face); here + yaw turns the head to its left, + pitch nods, + roll tilts it
#   left. If the Frog turns the wrong way, swap the two signs of an entry (or --mirror).
[[motion]]
name   = "head_turn_l"
input  = "max(-face.Head.yaw, 57.29578 * face.head.yaw)"
range  = [4, 35]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

[[motion]]
name   = "head_turn_r"
input  = "max(face.Head.yaw, -57.29578 * face.head.yaw)"
range  = [4, 35]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

[[motion]]
name   = "head_nod"
input  = "max(face.Head.pitch, 57.29578 * face.head.pitch)"
range  = [4, 20]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

[[motion]]
name   = "head_up"
input  = "max(-face.Head.pitch, -57.29578 * face.head.pitch)"
range  = [4, 20]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

[[motion]]
name   = "head_tilt_l"
input  = "max(-face.Head.roll, 57.29578 * face.head.roll)"
range  = [4, 20]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

[[motion]]
name   = "head_tilt_r"
input  = "max(face.Head.roll, -57.29578 * face.head.roll)"
range  = [4, 20]
filter = "one_euro:min_cutoff=1.2,beta=0.02"

# The eyes: the gaze blend shapes (0..1), or Live Link Face's eye angles, face.leftEye.yaw /
# pitch and face.rightEye.yaw / pitch (the channels leftEyeYaw ... rightEyePitch; radians as
# the app sends them, the same signs as the head's: + yaw looks to the Frog's left, + pitch
# down), as a fraction of the iris' travel (about 0.58 rad, 33 degrees, at a full look).
[[motion]]
name   = "eyeLookOutLeft"
input  = "max(face.eyeLookOutLeft, face.leftEye.yaw / 0.58)"

[[motion]]
name   = "eyeLookInLeft"
input  = "max(face.eyeLookInLeft, -face.leftEye.yaw / 0.58)"

[[motion]]
name   = "eyeLookInRight"
input  = "max(face.eyeLookInRight, face.rightEye.yaw / 0.58)"

[[motion]]
name   = "eyeLookOutRight"
input  = "max(face.eyeLookOutRight, -face.rightEye.yaw / 0.58)"

[[motion]]
name   = "eyeLookDownLeft"
input  = "max(face.eyeLookDownLeft, face.leftEye.pitch / 0.58)"

[[motion]]
name   = "eyeLookUpLeft"
input  = "max(face.eyeLookUpLeft, -face.leftEye.pitch / 0.58)"

[[motion]]
name   = "eyeLookDownRight"
input  = "max(face.eyeLookDownRight, face.rightEye.pitch / 0.58)"

[[motion]]
name   = "eyeLookUpRight"
input  = "max(face.eyeLookUpRight, -face.rightEye.pitch / 0.58)"

# cartoon extras from the face: a puffed cheek croaks, a wide smile grins
[[motion]]
name   = "croak"
input  = "face.cheekPuff"
range  = [0.3, 0.9]
curve  = "gamma:1.6"

[[motion]]
name   = "mouth_grin"
input  = "min(face.mouthSmileLeft, face.mouthSmileRight)"
range  = [0.55, 1.0]
curve  = "smoothstep"

'''

DESK_HEAD = '''# A MIDI desk on its own: a Korg nanoKONTROL2 (factory scene, CC mode, channel 1) rides
# gestures and the throat on its faders and knobs; a pad controller on the same port (a
# nanoPAD2 or any GM-drum pad layout) fires the eight expressions of the paper's Fig. 7
# with notes 36-43 (velocity scales them, one at a time), the body performer's gestures (wave,
# point left/right, open arms, shrug, thumbs up) with notes 44-49. Use it alone or with --input
# for the performers (its aliases do not clash with mapping.toml's):
#   mimesys perform frog --mapping mapping-desk.toml --input desk=midi://nanoKONTROL2

[devices]
desk = "midi://nanoKONTROL2"

[auto]
desk = "off"

[[motion]]
name   = "croak"
input  = "desk.cc.1.0"
curve  = "gamma:1.4"

[[motion]]
name   = "throat_pulse"
input  = "desk.cc.1.1"

[[motion]]
name   = "bounce"
input  = "desk.cc.1.2"

[[motion]]
name   = "squash"
input  = "desk.cc.1.3"

[[motion]]
name   = "body_lean_forward"
input  = "desk.cc.1.4"

[[motion]]
name   = "brow_knit"
input  = "desk.cc.1.5"

[[motion]]
name   = "mouth_grin"
input  = "desk.cc.1.6"

[[motion]]
name   = "cheekPuff"
input  = "desk.cc.1.7"

# knobs centred at 64: turn and tilt the head either way
[[motion]]
name   = "head_turn_l"
input  = "desk.cc.1.16"
range  = [0.52, 1.0]

[[motion]]
name   = "head_turn_r"
input  = "desk.cc.1.16"
range  = [0.48, 0.0]

[[motion]]
name   = "head_tilt_l"
input  = "desk.cc.1.17"
range  = [0.52, 1.0]

[[motion]]
name   = "head_tilt_r"
input  = "desk.cc.1.17"
range  = [0.48, 0.0]

'''


def mapping_text() -> str:
    text = (HERE / "mapping.toml").read_text(encoding="utf-8")
    head = text.split(MARKER)[0].rstrip("\n") + "\n\n"
    return head + studio_section()


def arkit_text() -> str:
    return ARKIT_HEAD + MARKER + "\n# the eight expressions on the show window's keys 1-8\n\n" + \
        emotions(lambda n: f"key:{list(HJORTSJO).index(n) + 1}")


def desk_text() -> str:
    return (DESK_HEAD + MARKER + "\n\n" + emotions(lambda n: f"desk.note.1.{EMOTION_NOTES[n]}")
            + "\n# the body performer's gestures on the next six pads (44-49)\n\n"
            + gestures(lambda n: f"desk.note.1.{GESTURE_NOTES[n]}"))


WEATHER_HEAD = """# The weather report (weather.mcap in this directory) performed through the studio's mapping:
# mapping.toml with the take's three recorded devices instead of live ones, and no face tracker.
# The take's path is relative to where perform runs: from elsewhere pass the full path, e.g.
#   T=$(python -c "from rigs.frog.weather import weather_take_path; print(weather_take_path())")
#   mimesys perform frog --mapping mapping-weather.toml --input glove=replay://$T?device=glove \\
#       --input body=replay://$T?device=body --input desk=replay://$T?device=desk
# Written by make_mappings.py from mapping.toml.

[devices]
glove = "replay://weather.mcap?device=glove"
body  = "replay://weather.mcap?device=body"
desk  = "replay://weather.mcap?device=desk"

[auto]
glove = "off"
body  = "off"
desk  = "off"
"""


def weather_text() -> str:
    import re

    text = mapping_text()
    motions = text[text.index("# ----------------------------------------------------------------- the face puppeteer"):]
    # no face tracker in the take: "max(glove.thumb, face.jawOpen)" reads the glove alone
    motions = re.sub(r"(?:max|min)\((glove\.\w+), [^()]*face\.\w+\)", r"\1", motions)
    if "face." in motions:
        raise ValueError("mapping-weather.toml: an input still reads the face tracker")
    return WEATHER_HEAD + "\n" + motions


FILES = {"mapping.toml": mapping_text, "mapping-arkit.toml": arkit_text, "mapping-desk.toml": desk_text,
         "mapping-weather.toml": weather_text}


def write(directory: Path = HERE) -> None:
    texts = {name: fn() for name, fn in FILES.items()}  # read mapping.toml before rewriting it
    for name, text in texts.items():
        path = Path(directory) / name
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)


if __name__ == "__main__":
    write()
