import numpy as np
import pytest

from runtime.motion import BasicMotion, Library
from runtime.timeline import TimelineError, read_timeline


def _write(tmp_path, text):
    p = tmp_path / "t.csv"
    p.write_text(text)
    return p


def test_linear_interpolation_and_held_ends(tmp_path):
    tl = read_timeline(_write(tmp_path, "time,a,b\n0,0,1\n2,1,0\n3,0.5,0.5\n"))
    assert tl.duration == 3.0
    assert np.allclose(tl.sample(1.0), [0.5, 0.5])
    assert np.allclose(tl.sample(2.5), [0.75, 0.25])
    assert np.allclose(tl.sample(-1), [0, 1]) and np.allclose(tl.sample(9), [0.5, 0.5])
    lib = Library(2, [BasicMotion(n, [0], [[[1, 0, 0]]]) for n in ("z", "b", "a")])
    assert np.allclose(tl.weight_vector(1.0, lib), [0.0, 0.5, 0.5])


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty timeline"),
        ("t,a\n0,1\n", "first column must be 'time'"),
        ("time,a\n", "no rows"),
        ("time,a\n0,1,2\n", "3 fields"),
        ("time,a\n0,x\n", "not a number"),
        ("time,a\n0,nan\n", "NaN"),
        ("time,a\n1,0\n1,1\n", "increase strictly"),
        ("time,a,a\n0,1,1\n", "duplicate column"),
    ],
)
def test_bad_timelines_name_the_problem(tmp_path, text, message):
    with pytest.raises(TimelineError, match=message):
        read_timeline(_write(tmp_path, text))


def test_unknown_motion_column_is_named(tmp_path):
    tl = read_timeline(_write(tmp_path, "time,jaw_opn\n0,1\n"))
    lib = Library(1, [BasicMotion("jaw_open", [0], [[[1, 0, 0]]])])
    with pytest.raises(TimelineError, match=r"\['jaw_opn'\] name no motion.*jaw_open"):
        tl.weight_vector(0, lib)


def test_messages_give_the_files_own_line_numbers(tmp_path):
    """Catches line numbers that count only the kept rows (comments and blank lines skipped),
    so the user looks at the wrong line."""
    text = "# a take from the desk\ntime,a\n\n0,0\n# a note\n1,x\n"
    with pytest.raises(TimelineError, match=r"t.csv:6: not a number"):
        read_timeline(_write(tmp_path, text))
    with pytest.raises(TimelineError, match=r"t.csv:5: time must increase strictly .*on line 3"):
        read_timeline(_write(tmp_path, "time,a\n# x\n2,0\n\n1,1\n"))


def test_excel_csv_utf8_with_a_byte_order_mark_reads(tmp_path):
    """Catches Excel's "CSV UTF-8" (a BOM before 'time') failing as "first column must be 'time'"."""
    p = tmp_path / "bom.csv"
    p.write_bytes("time,jaw_open\r\n0,0\r\n1,0.5\r\n".encode("utf-8-sig"))
    tl = read_timeline(p)
    assert tl.names == ["jaw_open"] and tl.duration == 1.0


@pytest.mark.parametrize("sep, word", [(";", "semicolons"), ("\t", "tabs")])
def test_another_separator_is_named(tmp_path, sep, word):
    """Catches a semicolon- or tab-separated file (Excel in many locales) failing with a confusing
    message about the first column instead of saying what separator it found."""
    p = _write(tmp_path, f"time{sep}jaw_open\n0{sep}0,5\n")
    with pytest.raises(TimelineError, match=rf"t.csv:1: the fields are separated by {word}"):
        read_timeline(p)
