"""The sound of a take, for ``mimesys render RIG TAKE.mcap``: its audio chunks and where frame 0 is.

A show's movie places its sound on the show's clock from slot 0 (`runtime.outputs.audiotrack`); a
render of its take places the same chunks at the same offsets from the same slot, so the two files
carry the same samples: frame 0 of the render is the take's first recorded slot ``s0``, at log time
``frame_ns[0] - t·1e9 + s0 / fps`` (``t``: that frame's seconds since slot 0, as recorded).
A take without frames (``mimesys record``) starts at its first batch.
"""

from __future__ import annotations

from devices.voice.audiotake import audio_aliases, take_audio

from .takes import read_show_take


def take_sound(take_path: str) -> tuple[int | None, list]:
    """(log ns of render frame 0, [(log_ns, rate, (n, channels) int16)] of every audio input, in time order)."""
    from ..outputs import frame_rate

    st = read_show_take(take_path)
    take = st.take
    chunks = sorted((c for alias in audio_aliases(take) for c in take_audio(take, alias)), key=lambda c: c[0])
    if not chunks:
        return None, []
    if st.has_frames and "frame" in st.frames[0]:
        rate = frame_rate(st.info.get("fps") or 30.0)
        s0 = int(st.frames[0]["frame"])
        t0 = st.frame_ns[0] - round(float(st.frames[0].get("t", 0.0)) * 1e9)
        return t0 + s0 * 10**9 * rate.denominator // rate.numerator, chunks
    start = take.batches[0].log_ns if take.batches else chunks[0][0]
    return start, chunks
