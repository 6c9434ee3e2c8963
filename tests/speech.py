"""Speech for tests: espeak-ng speaks a text into PCM, and says when each phoneme starts.

Through libespeak-ng (ctypes, the library the ``espeak-ng`` command uses) rather than the command,
because its phoneme events (``espeakINITIALIZE_PHONEME_EVENTS``) give each phoneme's start in the
audio: the ground truth a lip-sync test scores windows against (Debian has no mbrola voices, so the
command cannot print timings). `speak` returns the samples and ``[(start s, end s, phoneme)]``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading
import wave
from pathlib import Path

import numpy as np

AUDIO_OUTPUT_SYNCHRONOUS = 2
PHONEME_EVENTS = 0x0001
EVENT_PHONEME, EVENT_END_LIST = 7, 0
CHARS_AUTO, SSML = 0, 0x10
_lock = threading.Lock()
_lib = None
_rate = 0


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint), ("text_position", ctypes.c_int),
                ("length", ctypes.c_int), ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", ctypes.c_char * 8)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))


def available() -> bool:
    try:
        _library()
        return True
    except OSError:
        return False


def _library():
    global _lib, _rate
    if _lib is None:
        name = ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1"
        lib = ctypes.CDLL(name)
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_Synth.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint,
                                     ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 200, None, PHONEME_EVENTS)
        if rate <= 0:
            raise OSError("espeak_Initialize failed")
        _lib, _rate = lib, rate
    return _lib


def speak(text: str, voice: str = "es", ssml: bool = True) -> tuple[np.ndarray, int, list[tuple[float, float, str]]]:
    """(int16 samples, rate, [(start s, end s, phoneme name)]) of `text` spoken by `voice`.

    A phoneme lasts until the next one starts (the last: to the end of the audio); pauses (SSML
    breaks, punctuation) are the name ``_`` espeak gives them, or gaps."""
    with _lock:
        lib = _library()
        chunks: list[np.ndarray] = []
        events: list[tuple[int, str]] = []

        def on_synth(wav, n, ev):
            if n > 0 and wav:
                chunks.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
            i = 0
            while ev[i].type != EVENT_END_LIST:
                if ev[i].type == EVENT_PHONEME:
                    events.append((ev[i].sample, ev[i].id.split(b"\0")[0].decode("utf-8", "replace")))
                i += 1
            return 0

        cb = _CALLBACK(on_synth)
        lib.espeak_SetSynthCallback(cb)
        if lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise ValueError(f"espeak-ng has no voice {voice!r}")
        data = text.encode("utf-8") + b"\0"
        err = lib.espeak_Synth(data, len(data), 0, 1, 0, CHARS_AUTO | (SSML if ssml else 0), None, None)
        if err != 0:
            raise RuntimeError(f"espeak_Synth failed ({err})")
        pcm = np.concatenate(chunks) if chunks else np.zeros(0, np.int16)
    rate = _rate
    out = []
    for k, (sample, name) in enumerate(events):
        end = events[k + 1][0] if k + 1 < len(events) else len(pcm)
        out.append((sample / rate, end / rate, name))
    return pcm.astype(np.int16), rate, out


def write_wav(path, pcm: np.ndarray, rate: int) -> Path:
    """16-bit mono WAV."""
    path = Path(path)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.asarray(pcm, np.int16).tobytes())
    return path
