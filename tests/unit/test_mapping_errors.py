"""Mapping file errors: each names FILE:LINE:COL of the offending text and what was expected."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from runtime.errors import MimesysError
from runtime.show.mapping import MappingError, load_mapping, parse_mapping

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

NAMES = ["jaw_open", "smile_l", "smile_r", "jawOpen"]
HEAD = '[devices]\nglove = "sim://glove"\nface = "vmc://127.0.0.1:39539"\n'


def problem(text: str, names=NAMES, **kw) -> MappingError:
    with pytest.raises(MappingError) as info:
        parse_mapping(text, names, source="m.toml", **kw)
    return info.value


def at(text: str, needle: str, nth: int = 0) -> tuple[int, int]:
    """(line, col) of the nth occurrence of `needle` in `text`, counted by hand for the expectations."""
    i = -1
    for _ in range(nth + 1):
        i = text.index(needle, i + 1)
    line = text.count("\n", 0, i) + 1
    return line, i - (text.rfind("\n", 0, i) + 1) + 1


@pytest.mark.parametrize("body, needle, words", [
    ('name = "jaw_opn"\ninput = "glove.thumb"', '"jaw_opn"', "unknown motion 'jaw_opn' (nearest: jaw_open"),
    ('name = "jaw_open"\ninput = "max(glove.thumb, fo(1))"', "fo(1)", "unknown function 'fo'"),
    ('name = "jaw_open"\ninput = "glove.thumb.__class__"', "__class__", "dunder"),
    ('name = "jaw_open"\ninput = "(glove.thumb).real"', ".real", "attribute access"),
    ('name = "jaw_open"\ninput = "glov.thumb"', "glov.", "unknown device 'glov'"),
    ('name = "jaw_open"\ninput = "glove.thumb  +"', ' +"', "end of the expression"),  # the closing quote
    ('name = "jaw_open"\ninput = "glove.thumb"\nfliter = "none"', "fliter", "did you mean filter"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nrange = [1, 1]', "[1, 1]", "empty"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nrange = [0, "1"]', '[0, "1"]', "two finite numbers"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nclamp = [1, 0]', "[1, 0]", "lo <= hi"),
    ('name = "jaw_open"\ninput = "glove.thumb"\ndeadzone = 1.0', "1.0", "[0, 1)"),
    ('name = "jaw_open"\ninput = "glove.thumb"\ngain = "2"', '"2"', "finite number"),
    ('name = "jaw_open"\ninput = "glove.thumb"\ngain = nan', "nan", "finite number"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nrelease = -0.1', "-0.1", ">= 0 seconds"),
    ('name = "jaw_open"\ninput = "glove.thumb"\non_loss = "freeze"', '"freeze"', "release\" or \"hold"),
    ('name = "jaw_open"\ninput = "glove.thumb"\ncurve = "gamma:-1"', "-1", "> 0"),
    ('name = "jaw_open"\ninput = "glove.thumb"\ncurve = "cubic"', 'cubic"', "unknown curve"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nfilter = "one_euro:beta=x"', "x\"", "not a number"),
    ('name = "jaw_open"\ninput = "glove.thumb"\nfilter = 3', "3\n", "a filter is a string"),
    ('name = "jaw_open"\ninput = ["glove.thumb"]', '["glove.thumb"]', "expression string"),
    ('name = 3\ninput = "glove.thumb"', "3\n", "name must be a string"),
    ('name = "jaw_open"\ninput = "1 / (2 - 2)"', '"1 /', "always inf"),
    ('input = "glove.thumb"', "[[motion]]", "needs name"),
    ('name = "jaw_open"', "[[motion]]", "needs input"),
])
def test_entry_problems_name_the_offending_text(body, needle, words):
    """Catches errors pointing at the entry (or line 1) instead of the value, and messages without the fix."""
    text = HEAD + "\n[[motion]]\n" + body + "\n"
    exc = problem(text)
    line, col = at(text, needle)
    if needle == ' +"':
        col += 2
    assert (exc.line, exc.col) == (line, col), str(exc)
    assert words in exc.message
    assert str(exc).startswith(f"m.toml:{exc.line}:{exc.col}: ")


@pytest.mark.parametrize("value, needle", [
    ('"""\nmax(glove.thumb,\n    glove.indx, __x)"""', "__x"),          # multi-line basic: line and column
    ("'''max(glove.thumb, __x)'''", "__x"),                              # multi-line literal
    ("'max(glove.thumb, __x)'", "__x"),                                  # literal
    ('"glove.\\u0074humb + __x"', "__x"),                                # an escape before the error
    ('"glove.thumb\\t+ __x"', "__x"),                                     # \t decodes to whitespace
    ('"""max(glove.thumb, \\\n      __x)"""', "__x"),                    # line-ending backslash
])
def test_expression_positions_follow_toml_strings(value, needle):
    """Catches columns counted in the decoded string instead of the file (escapes, multi-line strings)."""
    text = HEAD + f'[[motion]]\nname = "jaw_open"\ninput = {value}\n'
    exc = problem(text)
    assert (exc.line, exc.col) == at(text, needle), str(exc)


def test_crlf_and_tabs_keep_positions():
    """Catches columns shifted by a Windows line ending or a tab."""
    text = HEAD.replace("\n", "\r\n") + '[[motion]]\r\nname = "jaw_open"\r\ninput =\t"max(glove.thumb, 2 ** 3)"\r\n'
    exc = problem(text)
    assert (exc.line, exc.col) == at(text, "**")


def test_toml_syntax_errors_carry_tomllib_positions():
    """Catches a TOML syntax error turned into a bare traceback or a position-less message."""
    exc = problem(HEAD + 'broken = "no end\n')
    assert (exc.line, exc.col) == (4, 17) and "expected valid TOML" in exc.message
    exc = problem("[devices]\nglove = ")
    assert (exc.line, exc.col) == (2, 9)
    exc = problem("[devices]\n" + "a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert exc.line is not None


def test_duplicates_and_every_problem_reported_at_once():
    """Catches a second entry silently replacing the first, and only the first of several problems shown."""
    text = HEAD + ('[[motion]]\nname = "jaw_open"\ninput = "glove.thumb"\n'
                   '[[motion]]\nname = "jaw_open"\ninput = "glove.index"\n'
                   '[[motion]]\nname = "smile_x"\ninput = "glove.thumb"\n'
                   '[[motion]]\nname = "smile_l"\ninput = "glove.thumb"\ncurve = "gama:2"\n')
    exc = problem(text)
    assert [(l, c) for l, c, _ in exc.problems] == [at(text, '"jaw_open"', 1), at(text, '"smile_x"'),
                                                     at(text, 'gama:2"')]
    assert "mapped twice (first at m.toml:4:1)" in exc.problems[0][2]
    assert str(exc).count("\nm.toml:") == 2


def test_devices_and_auto_problems():
    """Catches bad aliases, non-URL devices and [auto] typos accepted."""
    exc = problem('[devices]\n"my glove" = "sim://glove"\nface = 3\n[auto]\nfcae = "arkit"\n')
    assert [(l, c) for l, c, _ in exc.problems] == [(2, 1), (3, 8), (5, 1)]
    assert "unknown device 'fcae'" in exc.problems[2][2]
    exc = problem(HEAD + '[auto]\nface = "on"\n')
    assert (exc.line, exc.col, "expected \"arkit\" or \"off\"" in exc.message) == (5, 8, True)
    exc = problem(HEAD, aliases={"bad alias": "vmc://x"})
    assert str(exc).startswith("--input: bad alias=vmc://x:")


def test_shapes_of_tables():
    """Catches a crash (TypeError) on a mapping whose tables have the wrong TOML type."""
    assert "array of tables" in problem("motion = 3\n").message
    assert "must be a table" in problem("motion = [1, 2]\n").message
    assert "must be a table" in problem('devices = "x"\n').message
    assert "array of tables" in problem("expression = 1\n").message


def test_unknown_tables_warn_and_numbers_are_inputs():
    """Catches a forward-compatible table refused, and a constant input rejected."""
    m = parse_mapping(HEAD + '[layers]\nx = 1\n[[motion]]\nname = "jaw_open"\ninput = 0.25\n', NAMES, source="m.toml")
    assert m.warnings == ["m.toml:4:1: unknown table [layers] ignored (known: devices, auto, motion, expression, "
                          "profiles, calibration)"]
    assert [e.input for e in m.entries] == ["0.25", "face.jawOpen"] and m.motion_names == NAMES


def test_load_mapping_files(tmp_path):
    """Catches an unreadable or non-UTF-8 file raising OSError/UnicodeError instead of a MappingError."""
    with pytest.raises(MappingError) as info:
        load_mapping(tmp_path / "none.toml", NAMES)
    assert str(info.value).startswith(str(tmp_path / "none.toml") + ": cannot read")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'[devices]\nglove = "sim://gl\xffove"\n')
    with pytest.raises(MappingError) as info:
        load_mapping(bad, NAMES)
    assert (info.value.line, "UTF-8" in info.value.message) == (2, True)
    assert isinstance(info.value, MimesysError)
    good = tmp_path / "good.toml"
    good.write_bytes(b"\xef\xbb\xbf" + (HEAD + '[[motion]]\nname = "smile_l"\ninput = "glove.index"\n').encode())
    m = load_mapping(good, NAMES, aliases={"glove": "serial:///dev/ttyUSB0?protocol=5dt"})
    assert m.source == str(good) and m.devices["glove"] == "serial:///dev/ttyUSB0?protocol=5dt"


def test_document_round_trips_edits_with_comments():
    """Catches a document that loses comments or layout when calibration writes a range back."""
    text = HEAD + '\n# the jaw\n[[motion]]\nname = "jaw_open"   # thumb\ninput = "glove.thumb"\nrange = [0.1, 0.9]\n'
    m = parse_mapping(text, NAMES)
    doc = m.document()
    assert doc.as_string() == text
    doc["motion"][0]["range"] = [0.2, 0.8]
    out = doc.as_string()
    assert "# the jaw" in out and "# thumb" in out and "range = [0.2, 0.8]" in out
    parse_mapping(out, NAMES)


def test_positions_in_the_frog_mapping_and_tricky_toml():
    """Catches the position scanner losing its place after comments, inline tables or strings with '#', '[', '='."""
    from pathlib import Path

    from runtime.show.tomlpos import Positions

    frog = (Path(__file__).parents[2] / "rigs" / "frog" / "mapping.toml").read_text(encoding="utf-8")
    tricky = ('# [[motion]] in a comment\n'
              'title = "a # not a comment [x] = 1"\n'
              "path = 'C:\\dir\\' # literal\n"
              'deep = [[1, "]"], {a = "}", b = [2, 3]}, """\n[[motion]]\nname = "fake"\n"""]\n'
              'multi = """ "quoted" "" \\""" ok"""\n'
              '"quoted key" = 1\n'
              'dotted.key = { x = [1,\n  2, # c\n  3] }\n'
              '[[motion]]\nname = "first"\ninput = \'\'\'a.b\'\'\'\n'
              '[ devices ]\nglove = "x"\n'
              '[[motion]]\n  name   =   "second"  # two\n')
    for text in (frog, tricky):
        data = tomllib.loads(text)
        pos = Positions(text)
        motions = data.get("motion", [])
        assert motions
        for k, m in enumerate(motions):
            at = pos.value("motion", k, "name")
            assert text[at:at + len(m["name"]) + 2] == f'"{m["name"]}"', (k, m["name"])
            assert text[pos.table("motion", k):].startswith("[[motion]]")
    pos = Positions(tricky)
    assert tricky[pos.value("devices", None, "glove"):].startswith('"x"')
    assert tricky[pos.key("", None, "quoted key"):].startswith('"quoted key"')
    assert ("", None, "dotted.key") in pos.keys


_scalars = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=False, allow_infinity=False), st.booleans(),
                     st.text(max_size=12))
_values = st.recursive(_scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                     st.dictionaries(st.text(min_size=1, max_size=6), c, max_size=3)),
                       max_leaves=8)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.text(min_size=1, max_size=8), _values, min_size=1, max_size=5),
       st.lists(st.dictionaries(st.text(min_size=1, max_size=8), _values, min_size=1, max_size=4), max_size=3))
def test_positions_scanner_finds_every_key_of_written_toml(root, motions):
    """Catches the scanner stopping early (every later error reported at 1:1) or looping on valid TOML."""
    import tomlkit

    from runtime.show.tomlpos import Positions

    doc = tomlkit.document()
    for k, v in root.items():
        doc[k] = v
    if motions:
        aot = tomlkit.aot()
        for m in motions:
            aot.append(tomlkit.item(m))
        doc["motion"] = aot
    text = tomlkit.dumps(doc)
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # tomlkit wrote something TOML does not accept: not our concern here
    pos = Positions(text)
    for table, idx, data in [("", None, {k: v for k, v in root.items() if not isinstance(v, dict)})] + \
            [("motion", i, m) for i, m in enumerate(motions)]:
        for key, value in data.items():
            if isinstance(value, dict) or (isinstance(value, list) and value and all(isinstance(x, dict) for x in value)):
                continue  # written as a sub-table
            assert (table, idx, key) in pos.keys, (table, idx, key, text)
