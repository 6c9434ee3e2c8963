"""``mimesys calibrate RIG --input mic=URL --visemes``: record a speaker's vowel templates (uLipSync's calibration).

The speaker says the five vowels a, i, u, e, o in that order, each held about a second, with a
pause between (from a file: the file says them). The audio device runs until its file ends or
`seconds` pass; its PCM goes through `visemes.vowel_templates` and the result is written as a
voice profile (`profile.write_profile`), which ``perform`` then gives every audio input.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .. import registry
from ..base import DeviceState
from ..errors import DeviceError
from .profile import write_profile
from .visemes import VOWELS, vowel_templates


def record_vowels(url: str, alias: str = "mic", seconds: float = 12.0, say=print) -> dict:
    """{vowel: (N_MFCC,)} from the device at `url`; DeviceError when it cannot open or the vowels are not there."""
    dev = registry.make(url, alias=alias)
    if not hasattr(dev, "subscribe_audio"):
        raise DeviceError(f"--visemes: {alias}={url} is no audio input (expected audio:// or audiofile://)")
    chunks: list[np.ndarray] = []
    rate = [0]
    lock = threading.Lock()

    def on_audio(_alias, _ns, r, pcm):
        with lock:
            rate[0] = r
            chunks.append(pcm.mean(axis=1) / 32767.0)

    dev.subscribe_audio(on_audio)
    say(f"calibrate: say the vowels {', '.join(VOWELS)} in this order, each held about a second, "
        f"with a pause between ({seconds:.0f} s)")
    dev.open()
    try:
        if dev.wait_connected(10.0) is DeviceState.FAILED:
            raise DeviceError(f"{alias}: {dev.failure}")
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not dev.wait_ended(0.1):
            pass
    finally:
        dev.close()
    with lock:
        x = np.concatenate(chunks) if chunks else np.zeros(0)
    if not rate[0] or not len(x):
        raise DeviceError(f"{alias}: no audio came ({dev.last_error or 'nothing heard'})")
    try:
        return vowel_templates(x, rate[0])
    except ValueError as exc:
        raise DeviceError(f"{alias}: {exc}") from None


def calibrate_visemes(url: str, out_path, alias: str = "mic", seconds: float = 12.0, say=print):
    templates = record_vowels(url, alias, seconds, say)
    return write_profile(out_path, templates)
