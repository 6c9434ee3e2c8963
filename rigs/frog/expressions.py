"""The Frog's expressions: the eight of the paper's Fig. 7 and the lip-sync visemes, over its motions.

`HJORTSJO` holds the eight basic expressions of Hjortsjö's scheme as the paper evolved
them for its human-like test head (angry, happy, self-satisfied, sad, sceptic,
frightened, condescending, disgusted), here as weight sets over the Frog's Basic
Motions. `VISEMES` is the Oculus/Meta set of 15 mouth shapes (sil, PP, FF, TH, DD, kk,
CH, SS, nn, RR, aa, E, I, O, U), the set lip-sync tools emit. `make_mappings` writes
them as ``[[expression]]`` tables into the mapping files.
"""

from __future__ import annotations

__all__ = ["HJORTSJO", "VISEMES", "GESTURES", "EMOTION_NOTES", "VISEME_NOTES", "GESTURE_NOTES", "both"]


def both(name: str, w: float) -> dict[str, float]:
    """A Left/Right (or _l/_r) pair at the same weight."""
    if name.endswith("_l"):
        return {name: w, name[:-2] + "_r": w}
    return {name + "Left": w, name + "Right": w}


def _merge(*parts: dict) -> dict[str, float]:
    out: dict[str, float] = {}
    for p in parts:
        out.update(p)
    return out


HJORTSJO: dict[str, dict[str, float]] = {
    "angry": _merge(both("browDown", 1.0), {"brow_knit": 1.0}, both("eyeSquint", 0.6), both("mouthFrown", 0.9),
                    both("mouthPress", 0.6), both("noseSneer", 0.6), both("cheekSquint", 0.3), {"jawForward": 0.7},
                    {"body_lean_forward": 0.5}),  # leans in (disgust pulls back)
    "happy": _merge(both("mouthSmile", 0.9), both("cheekSquint", 0.6), both("eyeSquint", 0.3),
                    both("brow_raise_l", 0.25), {"mouth_grin": 0.3}),
    "self_satisfied": _merge(both("mouthSmile", 0.5), both("mouthPress", 0.3), both("eyeBlink", 0.35),
                             {"head_up": 0.4, "mouthShrugLower": 0.3}, both("brow_raise_l", 0.15)),
    "sad": _merge({"browInnerUp": 0.9}, both("mouthFrown", 0.8), both("eyeBlink", 0.25),
                  {"mouthShrugLower": 0.4, "head_nod": 0.3}, both("mouthLowerDown", 0.2)),
    "sceptic": {"browDownRight": 0.6, "browOuterUpLeft": 0.8, "brow_raise_l": 0.3, "eyeSquintRight": 0.5,
                "mouthLeft": 0.35, "mouthPressLeft": 0.3, "head_tilt_r": 0.3},
    "frightened": _merge(both("eyeWide", 1.0), {"browInnerUp": 0.8}, both("brow_raise_l", 0.6), {"jawOpen": 0.35},
                         both("mouthStretch", 0.6), {"body_lean_back": 0.5}),
    "condescending": _merge({"head_up": 0.6}, both("eyeBlink", 0.4), both("browOuterUp", 0.3),
                            {"mouthSmileLeft": 0.35, "mouthShrugUpper": 0.3, "noseSneerLeft": 0.2,
                             "head_tilt_l": 0.25}),
    "disgusted": _merge(both("noseSneer", 1.0), both("mouthUpperUp", 1.0), both("browDown", 0.7),
                        both("eyeSquint", 0.6), both("mouthFrown", 0.6), both("cheekSquint", 0.6),
                        {"brow_knit": 0.4, "mouthShrugLower": 0.5, "body_lean_back": 0.8, "head_up": 0.3}),
}

VISEMES: dict[str, dict[str, float]] = {
    "viseme_sil": {"jawOpen": 0.0},
    "viseme_PP": _merge({"mouthClose": 0.6}, both("mouthPress", 0.5), {"mouthRollLower": 0.2, "mouthRollUpper": 0.2}),
    "viseme_FF": _merge({"mouthRollLower": 0.6, "jawOpen": 0.08}, both("mouthUpperUp", 0.25)),
    "viseme_TH": {"jawOpen": 0.15, "mouthRollUpper": 0.3, "mouthShrugLower": 0.2},
    "viseme_DD": _merge({"jawOpen": 0.25}, both("mouthStretch", 0.2)),
    "viseme_kk": _merge({"jawOpen": 0.3}, both("mouthStretch", 0.3)),
    "viseme_CH": {"jawOpen": 0.2, "mouthFunnel": 0.5, "mouthShrugUpper": 0.3},
    "viseme_SS": _merge({"jawOpen": 0.1}, both("mouthStretch", 0.45), both("mouthSmile", 0.2)),
    "viseme_nn": _merge({"jawOpen": 0.18, "mouthClose": 0.1}, both("mouthStretch", 0.15)),
    "viseme_RR": {"jawOpen": 0.2, "mouthPucker": 0.35, "mouthFunnel": 0.2},
    "viseme_aa": _merge({"jawOpen": 0.75}, both("mouthStretch", 0.15)),
    "viseme_E": _merge({"jawOpen": 0.4}, both("mouthStretch", 0.45), both("mouthSmile", 0.2)),
    "viseme_I": _merge({"jawOpen": 0.3}, both("mouthStretch", 0.55), both("mouthSmile", 0.3)),
    "viseme_O": {"jawOpen": 0.5, "mouthFunnel": 0.7},
    "viseme_U": {"jawOpen": 0.2, "mouthPucker": 0.9},
}

# a pad desk's first eight pads (GM drum notes 36-43 on channel 1) fire the emotions;
# a lip-sync operator (or tool) plays the visemes from middle C up on channel 2
EMOTION_NOTES = {name: 36 + k for k, name in enumerate(HJORTSJO)}
VISEME_NOTES = {name: 60 + k for k, name in enumerate(VISEMES)}

# how each emotion treats the live blink (VRM-style override flags): half-closed lids of
# their own take the live blink down with them
BLINK_FLAGS = {"self_satisfied": "blend", "condescending": "blend", "sad": "blend", "happy": "blend"}

# the body performer's gestures, fired by the director from the pad desk's next pads (notes 44-49 on
# channel 1: a nanoPAD2's second row) when the wrist trackers are not on, or to hold a pose
GESTURES: dict[str, dict[str, float]] = {
    "wave": _merge({"arm_wave_l": 1.0}, both("mouthSmile", 0.4)),
    "point_left": {"arm_point_l": 1.0, "head_turn_l": 0.5, "eyeLookOutLeft": 0.6, "eyeLookInRight": 0.6},
    "point_right": {"arm_point_r": 1.0, "head_turn_r": 0.5, "eyeLookOutRight": 0.6, "eyeLookInLeft": 0.6},
    "arms_open": _merge(both("palm_open_l", 1.0), both("hand_shrug_l", 0.3), both("brow_raise_l", 0.3)),
    "arms_shrug": _merge(both("hand_shrug_l", 1.0), both("palm_open_l", 0.6), both("shrug_l", 0.8),
                         {"mouthShrugLower": 0.4, "browInnerUp": 0.4}),
    "thumbs_up": _merge({"thumbs_up_l": 1.0}, both("mouthSmile", 0.6), both("cheekSquint", 0.3)),
}
GESTURE_NOTES = {name: 44 + k for k, name in enumerate(GESTURES)}
