"""Audio in takes: the PCM of every audio input, in chunks with their stamps, next to its samples.

Topic ``/mimesys/audio/ALIAS`` (schema ``mimesys.Audio``), one JSON message per chunk as the device
handed it on, logged at the host time of the chunk's first sample (like every sample of a take):
``{"rate": 48000, "channels": 1, "format": "s16le", "pcm": BASE64}``. `take_audio` puts a take's
chunks back together: each at its own stamp, so a gap (a lost device) stays a gap.
"""

from __future__ import annotations

import base64
import json

import numpy as np

PREFIX = "/mimesys/audio/"
SCHEMA_NAME = "mimesys.Audio"
SCHEMA = {
    "title": SCHEMA_NAME,
    "description": "A chunk of an audio input's PCM, logged at the time of its first sample",
    "type": "object",
    "properties": {"rate": {"type": "integer"}, "channels": {"type": "integer"},
                   "format": {"const": "s16le"}, "pcm": {"type": "string", "contentEncoding": "base64"}},
    "required": ["rate", "channels", "format", "pcm"],
}


def topic(alias: str) -> str:
    return PREFIX + alias


def encode_chunk(rate: int, pcm: np.ndarray) -> bytes:
    """pcm : (n, channels) int16."""
    pcm = np.asarray(pcm, dtype="<i2")
    if pcm.ndim == 1:
        pcm = pcm[:, None]
    return json.dumps({"rate": int(rate), "channels": int(pcm.shape[1]), "format": "s16le",
                       "pcm": base64.b64encode(pcm.tobytes()).decode("ascii")}, separators=(",", ":")).encode()


def decode_chunk(data: bytes) -> tuple[int, np.ndarray]:
    """(rate, (n, channels) int16); ValueError for a message that is not an audio chunk."""
    msg = json.loads(data)
    if not isinstance(msg, dict) or msg.get("format") != "s16le":
        raise ValueError("not an s16le audio chunk")
    rate, ch = int(msg["rate"]), int(msg["channels"])
    raw = base64.b64decode(msg["pcm"], validate=True)
    if rate <= 0 or ch <= 0 or len(raw) % (2 * ch):
        raise ValueError(f"audio chunk of {len(raw)} bytes at {rate} Hz x {ch}")
    return rate, np.frombuffer(raw, dtype="<i2").reshape(-1, ch)


def audio_aliases(take) -> list[str]:
    return [t[len(PREFIX):] for t in take.topics if t.startswith(PREFIX)]


def take_audio(take, alias: str) -> list[tuple[int, int, np.ndarray]]:
    """[(log_ns of the first sample, rate, (n, channels) int16)] of `alias` in a `devices.take.Take`."""
    return [(t, *decode_chunk(data)) for t, data in take.topics.get(topic(alias), [])]
