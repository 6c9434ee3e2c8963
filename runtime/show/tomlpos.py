"""Where things are in a TOML text: line and column of tables, keys, values and string characters.

`tomllib` gives values without positions, so errors about a value ("unknown
motion", a bad expression) are located by this small scanner of the same text.
It runs only on text `tomllib` has accepted and only needs to find top-level
keys of each table, so it skips values (strings, arrays, inline tables) without
interpreting them. Anything it cannot place falls back to the table header or
line 1, column 1; it never raises.
"""

from __future__ import annotations

import bisect
import re

__all__ = ["Positions"]

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _unquote(quoted: str) -> str:
    """The key a quoted TOML key names (basic keys may hold escapes: tomllib decodes them)."""
    if quoted[0] == "'" or "\\" not in quoted:
        return quoted[1:-1]
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    return tomllib.loads(f"k = {quoted}")["k"]


class Positions:
    """Offsets in `text` of table headers, keys and values.

    tables : {(table, index): header offset}; index counts [[array]] tables, None for [tables].
    keys   : {(table, index, key): (key offset, value offset)}; table "" is the root.
    """

    def __init__(self, text: str) -> None:
        self.text = text
        self.line_starts = [0] + [m.end() for m in re.finditer(r"\n", text)]
        self.tables: dict[tuple, int] = {}
        self.keys: dict[tuple, tuple[int, int]] = {}
        self._counts: dict[str, int] = {}
        try:
            self._scan()
        except (IndexError, ValueError):  # a construct this scanner does not follow: keep what it found
            pass

    # -- lookups -------------------------------------------------------------
    def linecol(self, offset: int) -> tuple[int, int]:
        """1-based (line, column) of character `offset` (columns count characters)."""
        offset = max(0, min(offset, len(self.text)))
        line = bisect.bisect_right(self.line_starts, offset) - 1
        return line + 1, offset - self.line_starts[line] + 1

    def table(self, table: str, index: int | None = None) -> int:
        return self.tables.get((table, index), 0)

    def key(self, table: str, index: int | None, key: str) -> int:
        """Offset of `key` in that table (the table header where it is not found)."""
        hit = self.keys.get((table, index, key))
        return hit[0] if hit else self.table(table, index)

    def value(self, table: str, index: int | None, key: str) -> int:
        """Offset of the first character of `key`'s value (the table header where it is not found)."""
        hit = self.keys.get((table, index, key))
        return hit[1] if hit else self.table(table, index)

    def string_char(self, value_offset: int, k: int, decoded: str | None = None) -> int:
        """Offset of character k of the string value starting at `value_offset` (its quote).

        Escapes, multi-line strings and line-ending backslashes are followed;
        k = len(string) is the closing quote. `decoded` (the value tomllib gave)
        is checked against the text; on any mismatch the value's start is returned.
        """
        t = self.text
        try:
            q = t[value_offset]
            if q not in "\"'":
                return value_offset
            triple = t.startswith(q * 3, value_offset)
            i = value_offset + (3 if triple else 1)
            if triple and t.startswith("\r\n", i):
                i += 2
            elif triple and t.startswith("\n", i):
                i += 1
            offsets: list[int] = []
            while len(offsets) <= k:
                if t.startswith(q * 3 if triple else q, i):
                    if triple and t.startswith(q, i + 3):  # up to two quotes belong to the content
                        offsets.append(i)
                        i += 1
                        continue
                    offsets.append(i)
                    break
                c = t[i]
                if q == '"' and c == "\\":
                    n = t[i + 1]
                    if triple and n in " \t\r\n":
                        j = i + 1
                        while t[j] in " \t\r\n":
                            j += 1
                        i = j
                        continue
                    offsets.append(i)
                    i += {"u": 6, "U": 10}.get(n, 2)
                    continue
                if c == "\r" and t.startswith("\r\n", i):
                    offsets.append(i)
                    i += 2
                    continue
                offsets.append(i)
                i += 1
            if decoded is not None:
                for j, off in enumerate(offsets[:min(k, len(decoded))]):
                    if t[off] != decoded[j] and t[off] not in "\\\r":
                        return value_offset
            return offsets[k] if k < len(offsets) else offsets[-1]
        except IndexError:
            return value_offset

    # -- scanner -------------------------------------------------------------
    def _scan(self) -> None:
        t, n = self.text, len(self.text)
        i = 0
        table: tuple = ("", None)
        while i < n:
            c = t[i]
            if c in " \t\r\n":
                i += 1
            elif c == "#":
                i = self._eol(i)
            elif c == "[":
                start = i
                array = t.startswith("[[", i)
                j = i + (2 if array else 1)
                name, j = self._key(j, "]")
                i = self._eol(j + (2 if array else 1))
                if array:
                    idx = self._counts.get(name, 0)
                    self._counts[name] = idx + 1
                    table = (name, idx)
                else:
                    table = (name, None)
                self.tables.setdefault(table, start)
            else:
                key_at = i
                name, j = self._key(i, "=")
                j += 1
                while t[j] in " \t":
                    j += 1
                self.keys.setdefault((table[0], table[1], name), (key_at, j))
                i = self._skip_value(j)

    def _eol(self, i: int) -> int:
        j = self.text.find("\n", i)
        return len(self.text) if j < 0 else j + 1

    def _key(self, i: int, end: str) -> tuple[str, int]:
        """A (dotted) key starting at i up to `end` -> (normalised "a.b", offset of `end`)."""
        t = self.text
        parts = []
        while True:
            while t[i] in " \t":
                i += 1
            c = t[i]
            if c in "\"'":
                j = i + 1
                while t[j] != c:
                    j += 2 if (c == '"' and t[j] == "\\") else 1
                parts.append(_unquote(t[i:j + 1]))
                i = j + 1
            else:
                m = _BARE.match(t, i)
                if m is None:
                    raise ValueError("no key")
                parts.append(m.group())
                i = m.end()
            while t[i] in " \t":
                i += 1
            if t[i] == ".":
                i += 1
                continue
            if t[i] == end:
                return ".".join(parts), i
            raise ValueError("unexpected key text")

    def _skip_value(self, i: int) -> int:
        """Offset just past the value starting at i."""
        t = self.text
        c = t[i]
        if c in "\"'":
            if t.startswith(c * 3, i):
                j = i + 3
                while True:
                    if c == '"' and t[j] == "\\":
                        j += 2
                        continue
                    if t.startswith(c * 3, j):
                        j += 3
                        while j < len(t) and t[j] == c:
                            j += 1
                        return j
                    j += 1
            j = i + 1
            while t[j] != c:
                j += 2 if (c == '"' and t[j] == "\\") else 1
            return j + 1
        if c in "[{":
            close = "]" if c == "[" else "}"
            j = i + 1
            while True:
                while t[j] in " \t\r\n,":
                    j += 1
                if t[j] == "#":
                    j = self._eol(j)
                    continue
                if t[j] == close:
                    return j + 1
                if c == "{":
                    _, j = self._key(j, "=")
                    j += 1
                    while t[j] in " \t":
                        j += 1
                nj = self._skip_value(j)
                if nj <= j:  # no progress: text this scanner does not follow (never loop)
                    raise ValueError("stuck")
                j = nj
        j = i
        while j < len(t) and t[j] not in ",]}\n#":
            j += 1
        return j
