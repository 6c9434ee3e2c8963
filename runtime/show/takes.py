"""Takes of a show: what `perform --record` adds to a take, and replaying a take offline.

A show's take holds every device sample (as ``mimesys record`` writes them) and:

* ``/mimesys/show``: one message at the start: the rig, fps, the motions in
  library order, the devices, each device's ``stale`` time and the mapping's
  text, so a take re-renders with the mapping it was performed with;
* ``/mimesys/weights``: one message per frame, logged at the frame's start
  (the instant its snapshot was taken): ``{"frame": k (its slot), "t": seconds
  since the show started, "tc": its SMPTE timecode, "weights": {name: w}}`` plus
  ``"lost": [alias, ...]`` while a device is lost (device state is an input of
  the mapping, so it is recorded); takes from before timecodes have no ``tc``;
* ``/mimesys/end``: one message as the take ends: ``{"slots": one past the
  show's last slot, "timecode": the last slot's}`` (the slots the show dropped
  at its very end have no frame message), absent where the take was cut short.

Replaying (``mimesys render RIG TAKE.mcap``) runs the take's samples through
the same mapping code on a virtual clock: the samples go into a stamping
`ChannelStore` in log-time order, and every slot of the show from the take's
first frame to its end snapshots it — a slot the show made at its recorded
time, so it sees exactly the samples the live frame saw (the live store stamps
samples under its lock, see `devices.base.ChannelStore`), a slot the show
dropped at its deadline — so a render has one frame per slot, like the show's
files, with the take's timecodes. A take without frames (from ``mimesys
record``) is sampled at t = i / fps from its first sample. Nothing depends on
the wall clock: two replays give identical bytes.

Reading checks what the show wrote (`read_show_take`): both topics' messages must be
JSON of the schemas below (at most `limits.MAX_NESTING` deep), the fps one a render can
use, and a span to sample at most `limits.MAX_SPAN_S`; anything else is a
`ShowTakeError` naming the take, the topic and the log time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from devices.base import ChannelStore

from ..errors import MimesysError
from ..limits import check_span, load_json

WEIGHTS_TOPIC = "/mimesys/weights"
SHOW_TOPIC = "/mimesys/show"
END_TOPIC = "/mimesys/end"

WEIGHTS_SCHEMA_NAME = "mimesys.Weights"
WEIGHTS_SCHEMA = {
    "title": WEIGHTS_SCHEMA_NAME,
    "description": "The Basic Motion weights of one show frame, after mapping",
    "type": "object",
    "properties": {
        "frame": {"type": "integer", "minimum": 0, "description": "frame slot (t0 + frame / fps)"},
        "t": {"type": "number", "description": "seconds since the show started"},
        "tc": {"type": "string", "description": "the slot's SMPTE timecode, HH:MM:SS:FF (;FF drop-frame)"},
        "weights": {"type": "object", "additionalProperties": {"type": "number"}},
        "lost": {"type": "array", "items": {"type": "string"}, "description": "devices lost at this frame"},
    },
    "required": ["frame", "t", "weights"],
}
SHOW_SCHEMA_NAME = "mimesys.Show"
SHOW_SCHEMA = {
    "title": SHOW_SCHEMA_NAME,
    "description": "How a show was set up: rig, frame rate, motions, devices and mapping",
    "type": "object",
    "properties": {
        "rig": {"type": "string"},
        "fps": {"type": "number"},
        "motions": {"type": "array", "items": {"type": "string"}},
        "devices": {"type": "object", "additionalProperties": {"type": "string"}},
        "stale_after": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
        "mapping": {"type": "string", "description": "the mapping file's text"},
        "mapping_source": {"type": "string"},
        "mirror": {"type": "boolean"},
        "profile": {"type": ["string", "null"], "description": "the calibration profile laid over the mapping"},
        "version": {"type": "string"},
    },
    "required": ["fps", "motions"],
}


END_SCHEMA_NAME = "mimesys.End"
END_SCHEMA = {
    "title": END_SCHEMA_NAME,
    "description": "How far the show ran when the take ended",
    "type": "object",
    "properties": {
        "slots": {"type": "integer", "minimum": 0, "description": "one past the show's last slot"},
        "timecode": {"type": "string", "description": "the last slot's SMPTE timecode"},
    },
    "required": ["slots"],
}

MIN_FPS, MAX_FPS = 0.01, 1000.0  # as `render --fps`


class ShowTakeError(MimesysError):
    """A take whose show topics (/mimesys/show, /mimesys/weights) do not hold what a show writes."""


def encode_frame(index: int, t: float, names: list[str], weights: np.ndarray, lost=(),
                 timecode: str | None = None) -> bytes:
    """One ``/mimesys/weights`` message. Floats are written with repr precision (exact float64)."""
    msg = {"frame": int(index), "t": float(t)}
    if timecode:
        msg["tc"] = timecode
    msg["weights"] = dict(zip(names, map(float, weights)))
    if lost:
        msg["lost"] = sorted(lost)
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()


@dataclass
class ShowTake:
    """A take read for replay: samples, recorded frames and the show's set-up."""

    take: object                      # devices.take.Take
    info: dict = field(default_factory=dict)          # the /mimesys/show message ({} for plain takes)
    frame_ns: list[int] = field(default_factory=list)  # recorded frame times (log time, ns)
    frames: list[dict] = field(default_factory=list)   # recorded /mimesys/weights messages
    changes: list[tuple[int, dict]] = field(default_factory=list)  # later /mimesys/show messages (hot reloads)
    end: dict = field(default_factory=dict)            # the /mimesys/end message ({}: none)

    @property
    def has_frames(self) -> bool:
        return bool(self.frames)


def read_show_take(path: str) -> ShowTake:
    """A take and its show topics, checked (ShowTakeError naming the message at fault)."""
    from devices.take import shared_take

    take = shared_take(path)  # a render reads its timeline and its sound from one reading
    topics = take.topics
    shows = [(t, _show_info(d, f"{path}: the {SHOW_TOPIC} message logged at {t} ns"))
             for t, d in sorted(topics.get(SHOW_TOPIC, []), key=lambda m: m[0])]
    recorded = sorted(topics.get(WEIGHTS_TOPIC, []), key=lambda m: m[0])
    frames = [_frame(d, f"{path}: the {WEIGHTS_TOPIC} frame logged at {t} ns") for t, d in recorded]
    ends = [_end(d, f"{path}: the {END_TOPIC} message logged at {t} ns") for t, d in topics.get(END_TOPIC, [])]
    return ShowTake(take, shows[0][1] if shows else {}, [t for t, _ in recorded], frames, shows[1:],
                    ends[-1] if ends else {})


def _end(data: bytes, where: str) -> dict:
    end = load_json(data, where, ShowTakeError)
    if not isinstance(end, dict) or not isinstance(end.get("slots"), int) or isinstance(end.get("slots"), bool) \
            or end["slots"] < 0:
        raise ShowTakeError(f"{where}: {repr(end)[:60]} is not what {END_SCHEMA_NAME} says (slots: an integer >= 0)")
    return end


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _names(value: object, of: str) -> bool:
    """`value` is a JSON object of names to values that pass `of` ("str", "number", "number|null")."""
    ok = {"str": lambda x: isinstance(x, str), "number": _number,
          "number|null": lambda x: x is None or _number(x)}[of]
    return isinstance(value, dict) and all(ok(x) for x in value.values())


def _show_info(data: bytes, where: str) -> dict:
    """One /mimesys/show message, checked against SHOW_SCHEMA's fields (those a replay reads)."""
    info = load_json(data, where, ShowTakeError)
    if not isinstance(info, dict):
        raise ShowTakeError(f"{where} is not a JSON object")
    fps = info.get("fps")
    if fps is not None and not (_number(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise ShowTakeError(f"{where} has fps {repr(fps)[:40]}, expected {MIN_FPS:g} to {MAX_FPS:g} frames per second")
    checks = {"motions": lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
              "devices": lambda v: _names(v, "str"), "stale_after": lambda v: _names(v, "number|null"),
              "mapping": lambda v: isinstance(v, str), "mapping_source": lambda v: isinstance(v, str),
              "mirror": lambda v: isinstance(v, bool), "profile": lambda v: isinstance(v, str)}
    for key, ok in checks.items():
        if info.get(key) is not None and not ok(info[key]):
            raise ShowTakeError(f"{where}: {key} is {repr(info[key])[:60]}, not what {SHOW_SCHEMA_NAME} says")
    return info


def _frame(data: bytes, where: str) -> dict:
    """One /mimesys/weights message: {"weights": {name: number}, "lost": [alias, ...]?, ...}."""
    frame = load_json(data, where, ShowTakeError)
    if not isinstance(frame, dict) or not _names(frame.get("weights"), "number"):
        weights = frame.get("weights") if isinstance(frame, dict) else frame
        raise ShowTakeError(f"{where}: weights are {repr(weights)[:60]}, expected an object of motion names "
                            "to numbers")
    lost = frame.get("lost", [])
    if not isinstance(lost, list) or not all(isinstance(a, str) for a in lost):
        raise ShowTakeError(f"{where}: lost is {repr(lost)[:60]}, expected a list of device aliases")
    for key, ok, form in (("frame", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                           "a slot number >= 0"), ("t", _number, "seconds"), ("tc", lambda v: isinstance(v, str),
                                                                              "a timecode HH:MM:SS:FF")):
        if key in frame and not ok(frame[key]):
            raise ShowTakeError(f"{where}: {key} is {repr(frame[key])[:40]}, expected {form}")
    return frame


def show_slots(st: ShowTake) -> tuple[list[int], list[int], list[int | None]]:
    """Every slot of a show's take, from its first frame to its end: (slots, their log times in ns,
    for each the index of the latest recorded frame at or before it).

    A slot the show made is at its frame's recorded time; a slot it dropped at its deadline,
    slot 0's log time + k / fps (exact), which lies between the frames around it.
    """
    from ..outputs import frame_rate

    rate = frame_rate(st.info.get("fps") or 30.0)
    first = st.frames[0]
    if "frame" not in first:  # a take from before slots were recorded: its frames, one after the other
        n = len(st.frames)
        return list(range(n)), list(st.frame_ns), list(range(n))
    s0 = int(first["frame"])
    t0_log = st.frame_ns[0] - round(float(first.get("t", 0.0)) * 1e9) - s0 * 10**9 * rate.denominator // rate.numerator
    recorded = {int(f.get("frame", -1)): i for i, f in enumerate(st.frames)}
    last = max(recorded)
    end = max(last + 1, int(st.end.get("slots", 0)))
    check_span(float((end - s0) / rate), f"{st.take.path}: the take's slots", ShowTakeError)
    slots, times, source = list(range(s0, end)), [], []
    held = None
    for k in slots:
        i = recorded.get(k)
        if i is not None:
            held = i
            times.append(st.frame_ns[i])
        else:
            t = t0_log + k * 10**9 * rate.denominator // rate.numerator
            times.append(max(t, times[-1] if times else t))  # a frame stamped late never runs time backwards
        source.append(held)
    return slots, times, source


def frame_times(st: ShowTake, fps: float | None) -> tuple[list[int], float]:
    """(frame times in log ns, fps): every slot of the show, or t = i / fps over a plain take."""
    rate = float(fps or st.info.get("fps") or 30.0)
    if st.has_frames and fps is None:
        return show_slots(st)[1], rate
    batches = st.take.batches
    if st.has_frames:  # a new frame rate over a show's take: resample its span
        t0, t1 = st.frame_ns[0], st.frame_ns[-1]
    elif batches:
        t0, t1 = batches[0].log_ns, batches[-1].log_ns
    else:
        return [], rate
    from fractions import Fraction

    check_span((t1 - t0) / 1e9, f"{st.take.path}: the take" + (" (its recorded frames)" if st.has_frames else ""),
               ShowTakeError)
    step = Fraction(10**9) / Fraction(rate).limit_denominator(1001)  # ns per frame, exact
    n = int((t1 - t0) / step) + 1
    return [t0 + int(i * step) for i in range(n)], rate


def take_timecode(st: ShowTake, fps: float | None = None):
    """The timecode of a render's frame 0: the take's first frame's, at the render's rate (None: the take
    has none)."""
    from ..outputs import frame_rate
    from ..timecode import Timecode, TimecodeError

    if not st.has_frames or not isinstance(st.frames[0].get("tc"), str):
        return None
    show_rate = frame_rate(st.info.get("fps") or 30.0)
    try:
        tc = Timecode.parse(st.frames[0]["tc"], show_rate)
    except TimecodeError:
        return None
    if fps is None:
        return tc
    rate = frame_rate(fps)
    return Timecode.of_time_of_day(tc.frames / show_rate, rate)


def recorded_weights(st: ShowTake, names: list[str]) -> np.ndarray:
    """(frames, K) float64 weights as recorded, in library order (a motion not recorded: 0)."""
    index = {n: k for k, n in enumerate(names)}
    out = np.zeros((len(st.frames), len(names)))
    for i, f in enumerate(st.frames):
        for name, w in f["weights"].items():
            k = index.get(name)
            if k is not None:
                out[i, k] = w
    return out


def _stale_after(st: ShowTake) -> dict:
    """Each recorded device's stale time: as the show recorded it, else what its URL asks for."""
    from devices.schemes.replay import recorded_stale

    recorded = st.info.get("stale_after") or {}
    return {alias: recorded[alias] if alias in recorded else recorded_stale(url)
            for alias, url in st.take.devices.items()}


def replay_weights(st: ShowTake, state, times_ns: list[int], changes=()) -> np.ndarray:
    """(frames, K) weights of `state` (a WeightPipeline or MappingState) re-mapped from the take's samples.

    Frame i sees every sample logged at or before ``times_ns[i]``, and the devices
    recorded as lost at that frame are lost. The virtual clock runs on the show's own
    monotonic time (log time minus the take's offset), so every time difference the
    mapping and the envelopes take is the one the live show took, to the bit.
    """
    off = st.take.monotonic_offset_ns or 0  # None: a take from before takes had one
    now = [0]
    store = ChannelStore(clock=lambda: now[0], stamp=True)
    for alias, s in _stale_after(st).items():
        store.set_stale_after(alias, s)
    lost_at = {}
    if st.has_frames:
        lost_at = {t: set(f.get("lost", ())) for t, f in zip(st.frame_ns, st.frames)}
    batches = st.take.batches
    b = 0
    lost: set = set()
    out = []
    changes = list(changes)  # [(log ns, pipeline)]: the mapping the show swapped in at that time (same type as state)
    for t in times_ns:
        while changes and changes[0][0] <= t:  # the live show went on from the running state: so does this
            new = changes.pop(0)[1]
            new.carry(state)
            state = new
        while b < len(batches) and batches[b].log_ns <= t:
            batch = batches[b]
            now[0] = batch.log_ns - off
            store.update(batch.alias, batch.samples)
            b += 1
        want = lost_at.get(t, lost)
        for alias in lost - want:
            store.set_lost(alias, False)
        for alias in want - lost:
            store.set_lost(alias, True)
        lost = want
        now[0] = t - off
        out.append(state.evaluate(store.snapshot()))
    return np.asarray(out, np.float64).reshape(len(times_ns), -1)


@dataclass
class TakeTimeline:
    """A take's frames as weights: frame i at ``i / fps`` (render_timeline's clock), frame 0 at
    `timecode` (a `runtime.timecode.Timecode`, None: 00:00:00:00)."""

    weights: np.ndarray  # (frames, K) float64
    fps: float
    times_ns: list[int]
    mapping_source: str
    timecode: object = None

    @property
    def duration(self) -> float:
        return (len(self.weights) - 1) / self.fps if len(self.weights) else 0.0

    def weights_at(self, t: float) -> np.ndarray:
        i = min(max(int(round(t * self.fps)), 0), len(self.weights) - 1)
        return self.weights[i]


def take_timeline(rig, take_path: str, *, mapping_path: str | None = None, fps: float | None = None,
                  recorded: bool = False) -> TakeTimeline:
    """The weights of every frame of a take on `rig`: re-mapped from its samples, or as recorded.

    The mapping is `mapping_path`, else the one recorded in the take, else the rig's.
    """
    from .mapping import load_mapping, parse_mapping

    st = read_show_take(take_path)
    names = rig.library.names
    if recorded:
        if not st.has_frames:
            raise MimesysError(f"{take_path} holds no recorded weights ({WEIGHTS_TOPIC}): it was not recorded by "
                               "`mimesys perform --record`; render it without --recorded-weights")
        if fps is not None:
            raise MimesysError("--recorded-weights renders the recorded frames: --fps cannot resample them")
        _, times, source = show_slots(st)  # each recorded frame at its slot, held over the slots dropped
        return TakeTimeline(recorded_weights(st, names)[source], float(st.info.get("fps") or 30.0), times,
                            "recorded weights", take_timecode(st))
    from .calibrate import apply_profile

    clamps = [m.clamp for m in rig.library]
    profile = st.info.get("profile")

    def recorded(text: str, where: str):  # with the show's devices: some came from --input, not the file
        m = parse_mapping(text, names, source=f"{take_path} ({SHOW_TOPIC}{where})", clamps=clamps,
                          aliases=st.info.get("devices") or None)
        return apply_profile(m, profile) if profile else m

    if mapping_path:
        mapping = load_mapping(mapping_path, names, clamps=clamps)
    elif st.info.get("mapping") is not None:
        mapping = recorded(st.info["mapping"], "")
    elif rig.file("mapping") is not None:
        mapping = load_mapping(rig.file("mapping"), names, clamps=clamps)
    else:
        raise MimesysError(f"no mapping for {take_path}: pass --mapping MAPPING.toml")
    times, rate = frame_times(st, fps)
    if not times:
        raise MimesysError(f"{take_path} holds no samples and no frames: nothing to render")
    from .pipeline import WeightPipeline

    mirror = bool(st.info.get("mirror", False))
    pipeline = WeightPipeline(mapping, names, clamps, mirror=mirror)
    changes = []
    if not mapping_path:  # the show reloaded its mapping: the replay swaps at the same moments
        for t, info in st.changes:
            if info.get("mapping") is not None:
                changes.append((t, WeightPipeline(recorded(info["mapping"], f" at {t}"), names, clamps,
                                                  mirror=mirror)))
    return TakeTimeline(replay_weights(st, pipeline, times, changes), rate, times, str(mapping.source),
                        take_timecode(st, fps))
