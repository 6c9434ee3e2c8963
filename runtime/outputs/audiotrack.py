"""The sound of a video file: audio chunks placed by their stamps on the file's own time line.

An audio input hands on chunks ``(host_ns of the first sample, rate, (n, channels) int16)`` from
its thread (`AudioTrack.add`: a lock and a list, never the encoder). The encoding thread
(`pump`, before each picture, and `finish`) places them: the file's time 0 is its first slot's
time, ``origin_ns = t0_ns + first_slot / fps`` on the same clock as the stamps (the show's
monotonic clock; a render's take clock). The first chunk starts at its stamp (silence before it;
the part before time 0 is cut), the next ones follow it sample for sample while their stamps
agree within `JITTER_S` (capture jitter does not stretch the sound), and a gap longer than that
(a lost input) is filled with silence, so the sound never drifts off the pictures.

Everything is resampled once to `RATE` (PyAV's resampler, which keeps its state across chunks)
and encoded as AAC in mp4/mkv and as 16-bit PCM in mov (what broadcast NLEs take without a decode).
"""

from __future__ import annotations

import threading
from fractions import Fraction

import numpy as np

RATE = 48000
JITTER_S = 0.1
PRIMING = 1024
CODECS = {"mp4": "aac", "matroska": "aac", "mov": "pcm_s16le"}


class AudioTrack:
    """One mono audio stream of `container` (an open PyAV output container, before its header)."""

    def __init__(self, container, fmt: str, fragmented: bool = False) -> None:
        import av

        self.codec = CODECS.get(fmt, "aac")
        self.stream = container.add_stream(self.codec, rate=RATE)
        cc = self.stream.codec_context
        cc.layout = "mono"
        cc.sample_rate = RATE
        cc.format = "fltp" if self.codec == "aac" else "s16"
        cc.time_base = Fraction(1, RATE)
        self.stream.time_base = Fraction(1, RATE)
        self._av = av
        self._container = container
        self._pending: list = []
        self._lock = threading.Lock()
        self._resampler = None
        self._in_rate = 0
        self.origin_ns: int | None = None
        self._next: int | None = None   # output sample where the next input sample lands
        self._expect_ns = 0             # stamp the next chunk should carry if it follows on
        self._fifo = np.zeros(0, np.float32)
        self._fifo_at = 0               # output sample of _fifo[0]
        # AAC starts with PRIMING samples of encoder delay (its first packet, at pts -PRIMING); a plain
        # movie's edit list hides them, a fragmented one (an empty moov: no edit list) would play them. So a
        # fragmented movie leaves that packet out and encodes its first PRIMING samples as silence (the
        # encoder's warm-up: what that packet's overlap would have needed). The encoder then sees what a
        # plain movie's sees, once both have begun with a silent frame: a render of the take decodes to the
        # same samples as the live show's fragmented movie (the encoder's state depends on that first frame)
        self.warmup = PRIMING if self.codec == "aac" and fragmented else 0
        self.samples = 0                # samples encoded
        self.gaps = 0                   # silences put in for missing audio

    def add(self, host_ns: int, rate: int, pcm: np.ndarray) -> None:
        with self._lock:
            self._pending.append((int(host_ns), int(rate), np.asarray(pcm)))

    def pump(self) -> None:
        """Place the chunks that came, encode whole frames of them (the encoding thread)."""
        if self.origin_ns is None:
            return
        with self._lock:
            chunks, self._pending = self._pending, []
        for host_ns, rate, pcm in chunks:
            self._place(host_ns, rate, pcm)
        self._encode(final=False)

    def finish(self) -> None:
        self.pump()
        self._encode(final=True)
        self._mux(self.stream.encode(None))

    # -- inside ---------------------------------------------------------------------
    def _place(self, host_ns: int, rate: int, pcm: np.ndarray) -> None:
        mono = (pcm.astype(np.float32).mean(axis=1) if pcm.ndim == 2 else pcm.astype(np.float32)) / 32768.0
        if rate != self._in_rate:
            self._in_rate, self._resampler, self._next = rate, None, None
        at = round((host_ns - self.origin_ns) * RATE / 1e9)
        if self._next is None or abs(host_ns - self._expect_ns) > JITTER_S * 1e9:
            if self._next is not None:
                self.gaps += 1
            self._resampler = None
            self._next = at
        self._expect_ns = host_ns + round(len(mono) * 1e9 / rate)
        out = self._resample(mono, rate)
        start = self._next
        self._next += len(out)
        end_fifo = self._fifo_at + len(self._fifo)
        if start > end_fifo:  # silence up to this chunk (the file's start, a gap)
            self._fifo = np.concatenate([self._fifo, np.zeros(start - end_fifo, np.float32)])
        elif start < end_fifo:  # it overlaps what is there (or lies before time 0): keep what is new
            out = out[end_fifo - start:]
        self._fifo = np.concatenate([self._fifo, out])

    def _resample(self, mono: np.ndarray, rate: int) -> np.ndarray:
        if rate == RATE:
            return mono
        av = self._av
        if self._resampler is None:
            self._resampler = av.AudioResampler(format="flt", layout="mono", rate=RATE)
        frame = av.AudioFrame.from_ndarray(mono[None, :], format="flt", layout="mono")
        frame.sample_rate = rate
        got = [f.to_ndarray().reshape(-1) for f in self._resampler.resample(frame)]
        return np.concatenate(got).astype(np.float32) if got else np.zeros(0, np.float32)

    def _encode(self, final: bool) -> None:
        size = self.stream.codec_context.frame_size or 1024
        while len(self._fifo) >= size or (final and len(self._fifo)):
            block, self._fifo = self._fifo[:size], self._fifo[size:]
            if len(block) < size:
                block = np.concatenate([block, np.zeros(size - len(block), np.float32)])
            if self._fifo_at < self.warmup:
                block = np.where(np.arange(size) + self._fifo_at < self.warmup, 0.0, block).astype(np.float32)
            if self.codec == "aac":
                frame = self._av.AudioFrame.from_ndarray(block[None, :], format="fltp", layout="mono")
            else:
                pcm = np.round(np.clip(block, -1.0, 1.0) * 32767.0).astype(np.int16)
                frame = self._av.AudioFrame.from_ndarray(pcm[None, :], format="s16", layout="mono")
            frame.sample_rate = RATE
            frame.pts = self._fifo_at
            frame.time_base = Fraction(1, RATE)
            self._fifo_at += size
            self.samples += size
            self._mux(self.stream.encode(frame))

    def _mux(self, packets) -> None:
        for p in packets:
            if self.warmup and p.pts is not None and p.pts < 0:  # the priming packet: not in a fragmented movie
                continue
            self._container.mux(p)


class Sound:
    """What a movie output adds for sound (mixed into `VideoOutput` and `KeyFillOutput`).

    The show (or a render) calls `enable_audio` before the first frame when it has an audio input
    (nothing happens with ``?audio=0``), `set_audio_clock` with the time of slot 0 on the stamps'
    clock, and `add_audio` for every chunk, from any thread. ``self._writer_with_sound()`` names the
    `StreamWriter` that carries it; ``self._pts0`` is the file's first slot (set by ``_start``).
    """

    _track: AudioTrack | None = None
    _clock_ns: int | None = None

    def enable_audio(self) -> bool:
        """Add the sound stream (True), unless ``?audio=0`` or the file has begun (False)."""
        if not self.spec.options.get("audio", True) or self._track is not None:
            return self._track is not None
        writer = self._writer_with_sound()
        if writer._started:
            return False
        self._track = writer.add_audio()
        return True

    def set_audio_clock(self, t0_ns: int) -> None:
        self._clock_ns = int(t0_ns)
        self._place_origin()

    def add_audio(self, host_ns: int, rate: int, pcm) -> None:
        if self._track is not None:
            self._track.add(host_ns, rate, pcm)

    def _place_origin(self) -> None:
        """The file's time 0 on the stamps' clock, once both the clock and the first slot are known."""
        track = self._track
        if track is not None and self._clock_ns is not None and self.first_slot is not None:
            track.origin_ns = self._clock_ns + self.first_slot * 10**9 * self.fps.denominator // self.fps.numerator
