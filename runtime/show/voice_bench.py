"""The voice's part of ``mimesys bench latency``: sound to weights, and what the analysis costs.

* ``audio_to_weights_ms``: a show on the rig with one ``audiofile://`` input playing vowel bursts
  (formant-synthesised, 0.3 s each, 0.45 s apart, at random phases against the frame clock): from
  the moment a burst's first sample is heard (its chunk's stamp on the sample clock, ``delay=0``)
  to the weights of the first frame whose snapshot holds the input voiced. It is the analysis
  window filling with voice (periodicity is a property of the whole window), the hop, the device
  thread and the wait for the next frame (0..1 period).
* ``analysis``: CPU seconds of `visemes.Analyser` per second of audio (one thread's
  ``thread_time``), at 16 kHz and 48 kHz, fed one hop at a time as the devices do, beside the same
  audio fed in one block (the batch floor: numpy's per-call overhead left out). Target: at most
  5 % of one core at 48 kHz.
"""

from __future__ import annotations

import random
import tempfile
import time
import wave
from pathlib import Path

import numpy as np

TARGET_CORE_FRACTION = 0.05


def _bursts(rate: int, seconds: float, seed: int) -> tuple[np.ndarray, list[int]]:
    from devices.voice.visemes import FORMANTS, VOWELS, synth_vowel

    rng = random.Random(seed)
    x = np.zeros(int(rate * seconds))
    onsets, at = [], int(rate * 0.5)
    while at + int(0.3 * rate) < len(x):
        v = synth_vowel(FORMANTS[VOWELS[rng.randrange(len(VOWELS))]], rate, 0.3)
        x[at:at + len(v)] = 0.6 * v
        onsets.append(at)
        at += len(v) + int(rate * rng.uniform(0.4, 0.5))
    return x, onsets


def analysis_cost(rate: int, seconds: float = 10.0, seed: int = 2) -> dict:
    """{"hop_fed": CPU s per audio s, "one_block": the same fed at once, "windows_per_s"}."""
    from devices.voice.visemes import Analyser

    x, _ = _bursts(rate, seconds, seed)
    a = Analyser(rate)
    t = time.thread_time()
    for i in range(0, len(x), a.hop):
        a.feed(x[i:i + a.hop])
    hop_fed = (time.thread_time() - t) / seconds
    b = Analyser(rate)
    t = time.thread_time()
    n = len(b.feed(x))
    one = (time.thread_time() - t) / seconds
    return {"rate": rate, "hop_fed": round(hop_fed, 5), "one_block": round(one, 5),
            "windows_per_s": round(n / seconds, 2)}


def audio_latency(rig, seconds: float = 6.0, fps: float = 60.0, size=(320, 180), blend=None,
                  seed: int = 3, rate: int = 48000) -> dict:
    from devices.base import DeviceState

    from .loop import Show
    from .mapping import parse_mapping
    from .stats import percentiles

    names = rig.library.names
    x, onsets = _bursts(rate, seconds, seed)
    with tempfile.TemporaryDirectory(prefix="mimesys-bench-voice-") as tmp:
        wav = Path(tmp) / "bursts.wav"
        with wave.open(str(wav), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(rate)
            w.writeframes(np.round(x * 32767).astype("<i2").tobytes())
        text = (f'[devices]\nvoice = "audiofile://{wav}?delay=0"\n\n'
                f'[[motion]]\nname = "{names[0]}"\ninput = "voice.voiced"\n')
        mapping = parse_mapping(text, names, source="<bench latency: voice>", clamps=[m.clamp for m in rig.library])
        show = Show(rig.mesh, rig.library, mapping, inputs=mapping.devices, outputs=["null://"], fps=fps, size=size,
                    blend=blend, live_line=False)
        voiced: list[int] = []  # weights_ns of frames that turn voiced
        state = {"on": False}

        def on_frame(f) -> None:
            e = f.snapshot.values.get("voice.voiced")
            on = e is not None and e.value > 0.5
            if on and not state["on"]:
                voiced.append(f.weights_ns)
            state["on"] = on

        show.on_frame.append(on_frame)
        show.start()
        try:
            show.run(seconds + 0.5)
        finally:
            dev = show.devices[0]
            failed, t0 = dev.state is DeviceState.FAILED, dev.t0  # t0: when sample 0 was due (heard)
            show.close()
    if failed or not t0:
        return {"note": "not measured: the audio file did not play"}
    lat = []
    t_on = [t0 + round(o * 1e9 / rate) for o in onsets]
    for on_ns in voiced:  # each voiced onset against the latest burst heard before it
        before = [t for t in t_on if t <= on_ns]
        if before:
            lat.append((on_ns - before[-1]) / 1e6)
    return {**percentiles(lat), "bursts": len(onsets), "measured": len(lat), "rate": rate, "fps": fps}


def voice_report(rig, fps: float, blend=None) -> dict:
    cost48, cost16 = analysis_cost(48000), analysis_cost(16000)
    return {
        "audio_to_weights_ms": audio_latency(rig, fps=fps, blend=blend),
        "audio_analysis": {"cpu_per_audio_s_48k": cost48, "cpu_per_audio_s_16k": cost16,
                           "target_cpu_per_audio_s": TARGET_CORE_FRACTION,
                           "within_target": cost48["hop_fed"] <= TARGET_CORE_FRACTION},
    }
