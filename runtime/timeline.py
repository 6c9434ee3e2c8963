"""Weight timelines (CSV): the first column is ``time`` in seconds, the others motion names.

Frames sample the timeline by linear interpolation between rows; before the first
row and after the last, the end rows hold. Motions without a column rest at 0.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MimesysError
from .limits import check_span
from .motion import Library

__all__ = ["Timeline", "read_timeline", "TimelineError"]


class TimelineError(MimesysError):
    """A weight timeline is malformed or names motions the library lacks."""


@dataclass
class Timeline:
    """times : (N,) float64 seconds, strictly increasing; values : (N, C) float64; names : C motion names."""

    times: np.ndarray
    names: list[str]
    values: np.ndarray
    source: str = "<timeline>"

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float) -> np.ndarray:
        """(C,) float64 weights at time t (seconds)."""
        if len(self.times) == 1:
            return self.values[0].copy()
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        t0, t1 = self.times[i], self.times[i + 1]
        a = float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
        return (1.0 - a) * self.values[i] + a * self.values[i + 1]

    def weight_vector(self, t: float, library: Library) -> np.ndarray:
        """(K,) weights in library order at time t."""
        w = np.zeros(len(library))
        w[self._columns(library)] = self.sample(t)
        return w

    def _columns(self, library: Library) -> np.ndarray:
        missing = [n for n in self.names if n not in library]
        if missing:
            raise TimelineError(
                f"{self.source}: column(s) {missing} name no motion of the library "
                f"(it has {', '.join(library.names[:12])}{'...' if len(library) > 12 else ''})"
            )
        return np.array([library.index(n) for n in self.names], np.int64)


SEPARATORS = {";": "semicolons", "\t": "tabs", "|": "vertical bars"}


def read_timeline(path: str | os.PathLike) -> Timeline:
    """Parse a timeline CSV. Comment (``#``) and blank lines are skipped; messages give the
    file's own line numbers. A UTF-8 byte-order mark (Excel's "CSV UTF-8") is accepted; a
    file separated by semicolons or tabs (Excel in many locales) is refused by name."""
    p = Path(path)
    if not p.is_file():
        raise TimelineError(f"{p}: timeline file not found")
    rows: list[tuple[int, list[str]]] = []
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            for row in reader:
                if row and not row[0].lstrip().startswith("#") and any(x.strip() for x in row):
                    rows.append((reader.line_num, row))
    except UnicodeDecodeError as exc:
        raise TimelineError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start}); save it as CSV UTF-8") from None
    except csv.Error as exc:  # e.g. a field longer than csv's limit of 131072 characters
        raise TimelineError(f"{p}:{reader.line_num}: not CSV: {exc}") from None
    if not rows:
        raise TimelineError(f"{p}: empty timeline (expected a header 'time,MOTION,...' and rows)")
    head_line, first = rows[0]
    header = [h.strip() for h in first]
    if len(header) == 1:
        found = [sep for sep in SEPARATORS if sep in header[0]]
        if found:
            raise TimelineError(
                f"{p}:{head_line}: the fields are separated by {SEPARATORS[found[0]]} ({found[0]!r}), not commas; "
                f"save the timeline with comma separators and '.' decimals"
            )
    if header[0] != "time":
        raise TimelineError(f"{p}:{head_line}: the first column must be 'time' (seconds), got {header[0]!r}")
    if len(set(header)) != len(header):
        raise TimelineError(f"{p}:{head_line}: duplicate column names in the header {header}")
    data, lines = [], []
    for lineno, row in rows[1:]:
        if len(row) != len(header):
            raise TimelineError(f"{p}:{lineno}: {len(row)} fields, the header has {len(header)}")
        try:
            values = [float(x) for x in row]
        except ValueError:
            raise TimelineError(f"{p}:{lineno}: not a number in {row}") from None
        if not np.isfinite(values).all():
            raise TimelineError(f"{p}:{lineno}: NaN or inf in {row}")
        data.append(values)
        lines.append(lineno)
    if not data:
        raise TimelineError(f"{p}: the timeline has a header but no rows")
    arr = np.asarray(data, np.float64)
    if (np.diff(arr[:, 0]) <= 0).any():
        i = int(np.flatnonzero(np.diff(arr[:, 0]) <= 0)[0]) + 1
        raise TimelineError(f"{p}:{lines[i]}: time must increase strictly from row to row "
                            f"({arr[i, 0]:g} s after {arr[i - 1, 0]:g} s on line {lines[i - 1]})")
    check_span(float(arr[-1, 0]), f"{p}: the timeline", TimelineError)  # frames 0 .. last time · fps
    return Timeline(times=arr[:, 0], names=header[1:], values=arr[:, 1:], source=str(p))
