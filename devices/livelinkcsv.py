"""Live Link Face CSV takes <-> MCAP takes (``mimesys take import`` / ``take export --format livelink-csv``).

The app's CSV: a header ``Timecode,BlendShapeCount,EyeBlinkLeft,...`` (61 value
columns spelt as `WIRE_NAMES`; the order is the file's own, so columns are read
by name), then one row per captured frame: a timecode ``HH:MM:SS:FF.fff`` at
the take's frame rate (FF the frame within the second, .fff the sub-frame;
rows are often every 2nd frame of 60), the count, the values. A row whose
``BlendShapeCount`` is 0 is a frame without a face and carries no value
columns at all.

Import writes a take with one device, alias ``face``, whose channels are those
of ``livelink://`` (`devices.decoders.livelink`), one message per row:

* device time = `frame_seconds` of the timecode (the expression the UDP decoder
  uses: a row and the same frame over UDP get bit-identical times); log time =
  that in ns. Values are float32 on the phone and rounded to float32 here, so a
  row and the same frame's datagram hold the same numbers.
* a face-lost row writes nothing: the gap is the loss. The device's URL,
  ``livelink://127.0.0.1:11111?stale=S&fps=F&file=NAME``, carries the stale
  time S = 2.5 row periods (median spacing, rounded up to the ms; ``--stale``
  sets it). A replay (``--input face=replay://TAKE.mcap``, or ``mimesys render``
  via `runtime.show.takes`) takes each device's stale time from its URL, so the
  face reads stale from S after the last row before a gap and the show eases it
  to rest. Why 2.5 and not just above 1: replaying threads and the phone's
  Wi-Fi deliver late by tens of ms, and a row one period late must not drop the
  face; a gap of one missing row stays a hold, two or more are a loss.
* the frame rate is ``--fps``, else found from the timecodes: where the second
  ticks over, FF jumps back by (rate - step); else 60. A row that cannot be
  read (a bad timecode, count or value; a timecode not after the one before;
  FF not below the rate) is skipped and reported with its line; the rest is
  imported. A file with no Timecode or BlendShapeCount column, or no row with a
  face, is an error. The take is written to a temporary file and renamed.

Export writes one such CSV from a take's face device (the one with ARKit
channels, or ``--device``): one row per phone frame, the packet's frame time
(a recorded batch holds every datagram the device read at once, so a batch is
split where its samples' device time changes; the values held so far, 0 where
a channel never came), timecodes from the device times where samples have them
(samples without one, such as the values a punched-in take starts with, only
set what the next row holds; a take without device times gets one row per
batch, from the log time, starting at 00:00:00:00), at ``--fps``,
else the URL's ``fps``, else 60. Where the device sent nothing for longer than
its stale time (the URL's ``stale``, else 2.5 row periods), count-0 rows fill
the gap at the row period. Values are written as the shortest text that reads
back as the same float32; sub-frames to the thousandth.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import statistics
import struct
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from urllib.parse import parse_qsl, urlencode, urlsplit

from .base import Sample
from .decoders.livelink import CHANNELS, WIRE_NAMES, frame_seconds
from .errors import DeviceError

DEFAULT_FPS = 60
STALE_ROWS = 2.5
"""The stale time of an imported take, in row periods (see the module docstring)."""
MAX_REPORTED = 10
_TIMECODE = re.compile(r"^(\d{1,3}):(\d{2}):(\d{2})[:;](\d{1,3})(?:\.(\d+))?$")
_WIRE = {n.lower(): c for n, c in zip(WIRE_NAMES, CHANNELS)}
_F32 = struct.Struct("f")
FACE_CHANNELS = frozenset(CHANNELS[:52])


def f32(x: float) -> float:
    """`x` rounded to the nearest float32 (the phone's precision)."""
    return _F32.unpack(_F32.pack(x))[0] if math.isfinite(x) and abs(x) < 3.4e38 else x


def parse_timecode(text: str) -> tuple[int, int, float]:
    """``HH:MM:SS:FF.fff`` -> (seconds of the HH:MM:SS label, FF, sub-frame 0.fff). ValueError if malformed."""
    m = _TIMECODE.match(text.strip())
    if not m:
        raise ValueError(f"timecode {text!r} (expected HH:MM:SS:FF.fff)")
    h, mi, s, ff, frac = m.groups()
    if int(mi) > 59 or int(s) > 59:
        raise ValueError(f"timecode {text!r}: minutes and seconds go to 59")
    return (int(h) * 60 + int(mi)) * 60 + int(s), int(ff), float("0." + frac) if frac else 0.0


def parse_fps(value: float) -> Fraction:
    """A frame rate as an exact fraction (29.97 -> 30000/1001); ValueError outside (0, 1000]."""
    if not math.isfinite(value) or not 0 < value <= 1000:
        raise ValueError(f"--fps {value}: expected a frame rate in (0, 1000]")
    return Fraction(value).limit_denominator(1001)


def timecode(seconds: float, fps: Fraction) -> str:
    """The ``HH:MM:SS:FF.fff`` of a time (s) at `fps` (hours wrap at 24)."""
    milli = round(seconds * fps.numerator / fps.denominator * 1000)
    frame, sub = divmod(milli, 1000)
    secs, ff = divmod(frame, round(fps))
    h, rem = divmod(secs, 3600)
    return f"{h % 24:02d}:{rem // 60:02d}:{rem % 60:02d}:{ff:02d}.{sub:03d}"


def format_f32(v: float) -> str:
    """The shortest positional text that reads back as the same float32."""
    import numpy as np

    return np.format_float_positional(np.float32(v), unique=True, trim="-")


# -- reading a CSV ------------------------------------------------------------
@dataclass
class Row:
    line: int
    seconds: float          # device time of the row (s)
    values: dict | None     # channel -> float32 value; None: the face was lost on this row


@dataclass
class CsvTake:
    """A Live Link Face CSV, read. problems: one ``FILE:LINE: ...`` per skipped row."""

    path: str
    fps: Fraction
    fps_detected: bool
    rows: list = field(default_factory=list)
    problems: list = field(default_factory=list)
    unknown_columns: list = field(default_factory=list)
    nonfinite: int = 0

    @property
    def period(self) -> float | None:
        """Median spacing of consecutive rows (s), None with fewer than two."""
        t = [r.seconds for r in self.rows]
        return statistics.median(b - a for a, b in zip(t, t[1:])) if len(t) > 1 else None

    @property
    def face_rows(self) -> int:
        return sum(r.values is not None for r in self.rows)


def _detect_fps(stamps: list[tuple[int, float]]) -> int | None:
    """The nominal rate of (label seconds, FF + sub) stamps: where SS ticks over, FF falls by rate - step."""
    pairs = list(zip(stamps, stamps[1:]))
    within = [b[1] - a[1] for a, b in pairs if b[0] == a[0] and b[1] > a[1]]
    if not within:
        return None
    step = statistics.median(within)
    ticks = [step + a[1] - b[1] for a, b in pairs if b[0] == a[0] + 1]
    if not ticks:
        return None
    rate = round(statistics.median(ticks))
    return rate if rate > 0 else None  # rows with FF at or above it are reported one by one


class _CsvRows:
    """A csv.reader whose csv.Error (a field over csv's 131072-character limit, a NUL) is a
    DeviceError naming the file and line."""

    def __init__(self, path: str, reader) -> None:
        self.path, self.reader = path, reader

    @property
    def line_num(self) -> int:
        return self.reader.line_num

    def __iter__(self):
        return self

    def __next__(self) -> list:
        try:
            return next(self.reader)
        except csv.Error as exc:
            raise DeviceError(f"{self.path}:{self.reader.line_num}: not a Live Link Face CSV: {exc}") from None


def read_csv(path: str, fps: float | None = None) -> CsvTake:
    """Read a Live Link Face CSV (see the module docstring). Raises DeviceError if it is not one."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DeviceError(f"{path}: not a Live Link Face CSV (not UTF-8 text: {exc.reason})") from None
    reader = _CsvRows(path, csv.reader(io.StringIO(text)))
    header, head_line = None, 0
    for row in reader:
        if any(cell.strip() for cell in row):
            header, head_line = [c.strip() for c in row], reader.line_num
            break
    if header is None:
        raise DeviceError(f"{path}: empty file (expected a Live Link Face CSV header Timecode,BlendShapeCount,...)")
    index = {name.lower(): i for i, name in enumerate(header)}
    if "timecode" not in index or "blendshapecount" not in index:
        raise DeviceError(f"{path}:{head_line}: not a Live Link Face CSV: the header {','.join(header[:3])},... "
                          "has no Timecode and BlendShapeCount columns")
    order = {c: k for k, c in enumerate(CHANNELS)}  # samples in wire order, whatever the file's column order
    columns = sorted(((i, _WIRE[name.lower()], name) for i, name in enumerate(header) if name.lower() in _WIRE),
                     key=lambda col: order[col[1]])
    unknown = [n for n in header if n.lower() not in _WIRE and n.lower() not in ("timecode", "blendshapecount")]
    i_tc, i_count = index["timecode"], index["blendshapecount"]
    problems: list[str] = []
    nonfinite = 0
    raw = []  # (line, label seconds, FF, sub, values)
    for row in reader:
        line = reader.line_num
        if not any(cell.strip() for cell in row):
            continue
        try:
            if len(row) <= max(i_tc, i_count):
                raise ValueError(f"{len(row)} fields (expected the Timecode and BlendShapeCount columns)")
            label, ff, sub = parse_timecode(row[i_tc])
            try:
                count = int(row[i_count])
            except ValueError:
                raise ValueError(f"BlendShapeCount {row[i_count]!r} (expected a whole number)") from None
            if count < 0:
                raise ValueError(f"BlendShapeCount {count} (expected 0 or more)")
            values = None
            if count:
                values = {}
                for i, channel, name in columns:
                    if i >= len(row):
                        raise ValueError(f"{len(row)} fields, no {name} (expected {len(header)} with "
                                         f"BlendShapeCount {count})")
                    try:
                        v = float(row[i])
                    except ValueError:
                        raise ValueError(f"{name} {row[i]!r} (expected a number)") from None
                    if math.isfinite(v):
                        values[channel] = f32(v)
                    else:  # left out and counted, as the decoders do
                        nonfinite += 1
        except ValueError as exc:
            problems.append(f"{path}:{line}: {exc}; row skipped")
            continue
        raw.append((line, label, ff, sub, values))
    detected = fps is None
    if fps is None:
        found = _detect_fps([(label, ff + sub) for _, label, ff, sub, _ in raw])
        if found is None:
            top = max((ff for _, _, ff, _, _ in raw), default=0)
            if top >= DEFAULT_FPS:
                raise DeviceError(f"{path}: cannot tell the frame rate (frames up to {top}): pass --fps")
            found = DEFAULT_FPS
        rate = Fraction(found)
    else:
        rate = parse_fps(fps)
    take = CsvTake(path, rate, detected, unknown_columns=unknown, nonfinite=nonfinite)
    nominal = round(rate)
    day, prev = 0, None
    for line, label, ff, sub, values in raw:
        if ff >= nominal:
            problems.append(f"{path}:{line}: frame {ff} at {float(rate):g} fps (expected 0..{nominal - 1}); "
                            "row skipped")
            continue
        t = frame_seconds(label * nominal + ff, sub, rate.numerator, rate.denominator) + day * 86400
        if prev is not None and t <= prev:
            if prev - t > 43200:  # the timecode passed midnight
                day += 1
                t += 86400
            else:
                problems.append(f"{path}:{line}: timecode {timecode(t, rate)} is not after the previous row's "
                                f"({timecode(prev, rate)}); row skipped")
                continue
        take.rows.append(Row(line, t, values))
        prev = t
    take.problems = problems
    if not take.face_rows:
        raise DeviceError(f"{path}: no row with a face ({len(take.rows)} rows, {len(problems)} skipped"
                          + (f"; first: {problems[0]}" if problems else "") + ")")
    return take


# -- import -------------------------------------------------------------------
def take_url(csv_take: CsvTake, stale: float) -> str:
    query = urlencode({"stale": f"{stale:g}", "fps": f"{float(csv_take.fps):g}", "file": Path(csv_take.path).name})
    return f"livelink://127.0.0.1:11111?{query}"


def stale_time(period: float | None) -> float:
    """2.5 row periods rounded up to the ms (1 s without a period)."""
    if not period:
        return 1.0
    return math.ceil(STALE_ROWS * period * 1000 - 1e-6) / 1000


def _atomic(out: str, write) -> None:
    """Call ``write(tmp_path)``, then rename the temporary file over `out` (removed on failure)."""
    target = Path(out)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        write(str(tmp))
        os.replace(tmp, target)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def import_csv(path: str, out: str, *, fps: float | None = None, stale: float | None = None,
               alias: str = "face", compression: str = "zstd") -> dict:
    """Convert a Live Link Face CSV into an MCAP take at `out`; returns a summary."""
    from .recording import Recorder

    if stale is not None and (not math.isfinite(stale) or stale <= 0):
        raise ValueError(f"--stale {stale}: expected seconds > 0")
    take = read_csv(path, fps)
    stale = stale if stale is not None else stale_time(take.period)
    url = take_url(take, stale)
    samples = 0

    def write(tmp: str) -> None:
        nonlocal samples
        rec = Recorder(tmp, compression=compression, offset_ns=0)  # row times are the log times
        try:
            rec.add_device(alias, url)
            for row in take.rows:
                if row.values:
                    t_ns = round(row.seconds * 1e9)
                    batch = [Sample(ch, v, t_ns, row.seconds) for ch, v in row.values.items()]
                    samples += len(batch)
                    rec.write(alias, batch)
        finally:
            rec.close()

    _atomic(out, write)
    return {"csv": path, "take": out, "url": url, "fps": float(take.fps), "fps_detected": take.fps_detected,
            "rows": len(take.rows), "face_rows": take.face_rows, "lost_rows": len(take.rows) - take.face_rows,
            "samples": samples, "stale": stale, "period": take.period, "skipped": len(take.problems),
            "problems": take.problems, "unknown_columns": take.unknown_columns, "nonfinite": take.nonfinite}


# -- export -------------------------------------------------------------------
def _face_device(take, device: str | None) -> str:
    if device:
        if device not in take.devices:
            raise DeviceError(f"take {take.path} has no device {device!r} (it has {', '.join(take.devices) or 'none'})")
        return device
    faces = []
    for alias in take.devices:
        if any(s.channel in FACE_CHANNELS for _, s in take.samples(alias)):
            faces.append(alias)
    if not faces:
        raise DeviceError(f"take {take.path} has no face device (channels like jawOpen); "
                          f"it has {', '.join(take.devices) or 'none'}")
    if len(faces) > 1:
        raise DeviceError(f"take {take.path} has several face devices ({', '.join(faces)}): pick one with --device")
    return faces[0]


def _url_options(url: str) -> dict:
    try:
        return dict(parse_qsl(urlsplit(url).query))
    except ValueError:
        return {}


def _frames(batch, use_device: bool, t0: int):
    """(time s, samples) per frame of a batch: runs of samples with one device time, or the batch whole.
    Time None: samples without a device time in a take that has them (the values a punched-in take
    starts with), which only set what the next row holds."""
    if not use_device:
        yield (batch.log_ns - t0) / 1e9, batch.samples
        return
    start = 0
    samples = batch.samples
    for k in range(1, len(samples) + 1):
        if k == len(samples) or samples[k].device_time != samples[start].device_time:
            yield samples[start].device_time, samples[start:k]
            start = k


def export_csv(take_path: str, out: str, *, device: str | None = None, fps: float | None = None) -> dict:
    """Write a take's face device as a Live Link Face CSV at `out`; returns a summary."""
    from .take import read_take

    take = read_take(take_path)
    alias = _face_device(take, device)
    opts = _url_options(take.devices.get(alias, ""))
    if fps is None and opts.get("fps"):
        try:
            fps = float(opts["fps"])
        except ValueError:
            fps = None
    rate = parse_fps(float(fps if fps else DEFAULT_FPS))
    batches = [b for b in take.batches if b.alias == alias and b.samples]
    if not batches:
        raise DeviceError(f"take {take_path}: device {alias!r} recorded no samples")
    use_device = any(s.device_time is not None for b in batches for s in b.samples)
    t0 = batches[0].log_ns
    rows: list[tuple[float, dict]] = []
    state: dict = {}
    for b in batches:
        # one row per phone frame: a batch holds every datagram the device read at once, and each
        # frame's samples carry that frame's time (without device times: one row per batch)
        for t, frame in _frames(b, use_device, t0):
            for s in frame:
                if not isinstance(s.value, tuple):
                    state[s.channel] = s.value
            if t is None:
                continue
            if rows and t <= rows[-1][0]:  # the same instant (or a clock step back): one row
                rows[-1] = (rows[-1][0], dict(state))
            else:
                rows.append((t, dict(state)))
    times = [t for t, _ in rows]
    if times[-1] - times[0] > 86400:  # one per row period of the gaps: bounded by the span
        raise DeviceError(f"take {take_path}: device {alias!r} spans {times[-1] - times[0]:.4g} s, more than the "
                          "24 h a Live Link Face timecode can hold")
    period = statistics.median(b - a for a, b in zip(times, times[1:])) if len(times) > 1 else None
    step = max(period, float(1 / rate)) if period else None  # count-0 rows closer than a frame share a timecode
    try:
        stale = float(opts["stale"]) if "stale" in opts else stale_time(period)
    except ValueError:
        stale = stale_time(period)
    lost = 0
    lines = ["Timecode,BlendShapeCount," + ",".join(WIRE_NAMES)]
    for k, (t, values) in enumerate(rows):
        if k and period and t - rows[k - 1][0] > stale:
            j = 1
            while rows[k - 1][0] + j * step < t - step / 2:
                lines.append(f"{timecode(rows[k - 1][0] + j * step, rate)},0")
                lost += 1
                j += 1
        cells = [format_f32(values.get(name, 0.0)) for name in CHANNELS]
        lines.append(f"{timecode(t, rate)},{len(cells)}," + ",".join(cells))

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write("\n".join(lines) + "\n")
            f.flush()
            os.fsync(f.fileno())

    _atomic(out, write)
    return {"take": take_path, "csv": out, "device": alias, "fps": float(rate), "rows": len(rows) + lost,
            "face_rows": len(rows), "lost_rows": lost, "times": "device" if use_device else "log"}


# -- commands -----------------------------------------------------------------
def register(take_sub) -> None:
    """Add ``take import`` and ``take export`` to the ``take`` subcommands."""
    p = take_sub.add_parser("import", help="convert a Live Link Face CSV take into an MCAP take")
    p.add_argument("csv", metavar="FILE.csv")
    p.add_argument("-o", "--output", required=True, metavar="TAKE.mcap")
    p.add_argument("--fps", type=float, help="the take's frame rate (default: found from the timecodes, else 60)")
    p.add_argument("--stale", type=float, metavar="S",
                   help="seconds without a row before a replay calls the face lost (default: 2.5 row periods)")
    p.add_argument("--alias", default="face", help="the take's device alias (default: face)")
    p.set_defaults(func=cmd_import)

    p = take_sub.add_parser("export", help="write a take's face device as a Live Link Face CSV")
    p.add_argument("take", metavar="TAKE.mcap")
    p.add_argument("--format", choices=("livelink-csv",), default="livelink-csv")
    p.add_argument("-o", "--output", required=True, metavar="FILE.csv")
    p.add_argument("--device", metavar="ALIAS", help="the face device (default: the one with ARKit channels)")
    p.add_argument("--fps", type=float, help="timecode frame rate (default: the take's, else 60)")
    p.set_defaults(func=cmd_export)


def cmd_import(args) -> int:
    import sys

    if "." in args.alias or not args.alias:
        raise ValueError(f"--alias {args.alias!r}: expected a name without dots")
    r = import_csv(args.csv, args.output, fps=args.fps, stale=args.stale, alias=args.alias)
    for line in r["problems"][:MAX_REPORTED]:
        print(line, file=sys.stderr)
    if r["skipped"] > MAX_REPORTED:
        print(f"... {r['skipped'] - MAX_REPORTED} more rows skipped", file=sys.stderr)
    if r["unknown_columns"]:
        print(f"{args.csv}: columns not read: {', '.join(r['unknown_columns'])}", file=sys.stderr)
    how = "found from the timecodes" if r["fps_detected"] else "given"
    print(f"{args.output}: {r['face_rows']} rows with a face, {r['lost_rows']} face lost, {r['skipped']} skipped; "
          f"{r['fps']:g} fps ({how}), stale after {r['stale']:g} s; device {args.alias} = {r['url']}")
    return 0


def cmd_export(args) -> int:
    r = export_csv(args.take, args.output, device=args.device, fps=args.fps)
    print(f"{args.output}: {r['rows']} rows ({r['lost_rows']} face lost) from {r['device']} at {r['fps']:g} fps "
          f"(timecodes from {r['times']} time)")
    return 0
