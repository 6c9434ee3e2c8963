"""The mapping's expression language: what it accepts, what it refuses and where, fuzzed."""

from __future__ import annotations

import builtins
import json
import math
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from runtime.errors import MimesysError
from runtime.show.expr import (MAX_DEPTH, Bin, Call, Chan, ExprError, Neg, Num, channels_of, parse_expr,
                               to_text)
from runtime.show.mapping import MappingError, parse_mapping
from runtime.show.program import Program


def shape(node):
    """A tree without positions, for comparisons."""
    if isinstance(node, Num):
        return ("num", node.value)
    if isinstance(node, Chan):
        return ("chan", node.name)
    if isinstance(node, Neg):
        return ("neg", shape(node.x))
    if isinstance(node, Bin):
        return (node.op, shape(node.a), shape(node.b))
    return (node.fn,) + tuple(shape(a) for a in node.args)


# -- accepted forms -------------------------------------------------------------

@pytest.mark.parametrize("text, tree", [
    ("glove.thumb", ("chan", "glove.thumb")),
    ("desk.cc.0.7", ("chan", "desk.cc.0.7")),
    ("body.Head.yaw", ("chan", "body.Head.yaw")),
    ("face._neutral", ("chan", "face._neutral")),
    ("1.5e-1", ("num", 0.15)),
    (".5", ("num", 0.5)),
    ("-glove.a", ("neg", ("chan", "glove.a"))),
    ("1 - 2 - 3", ("-", ("-", ("num", 1.0), ("num", 2.0)), ("num", 3.0))),
    ("1 + 2 * 3", ("+", ("num", 1.0), ("*", ("num", 2.0), ("num", 3.0)))),
    ("8 / 4 / 2", ("/", ("/", ("num", 8.0), ("num", 4.0)), ("num", 2.0))),
    ("-(1 + 2) * 3", ("*", ("neg", ("+", ("num", 1.0), ("num", 2.0))), ("num", 3.0))),
    ("- - 1", ("neg", ("neg", ("num", 1.0)))),
    ("+1", ("num", 1.0)),
    ("max(a.b, c.d, 1)", ("max", ("chan", "a.b"), ("chan", "c.d"), ("num", 1.0))),
    ("clamp(a.b, 0, 1)", ("clamp", ("chan", "a.b"), ("num", 0.0), ("num", 1.0))),
    ("mix(a.b, a.c, 0.25)", ("mix", ("chan", "a.b"), ("chan", "a.c"), ("num", 0.25))),
    ("fresh(face.jawOpen, glove.thumb)", ("fresh", ("chan", "face.jawOpen"), ("chan", "glove.thumb"))),
    ("abs(\n  a.b\t)", ("abs", ("chan", "a.b"))),
])
def test_accepted_forms_parse_to_the_expected_tree(text, tree):
    """Catches precedence/associativity mistakes (1-2-3 as 1-(2-3)) and names split at digits or '_'."""
    assert shape(parse_expr(text)) == tree


def test_positions_point_at_the_token():
    """Catches errors reported at the wrong character (the loader turns offsets into line:col)."""
    t = parse_expr("max(glove.thumb,  face.jawOpen)")
    assert [(c.name, c.pos) for c in channels_of(t)] == [("glove.thumb", 4), ("face.jawOpen", 18)]


# -- refused forms ----------------------------------------------------------------

@pytest.mark.parametrize("text, offset, words", [
    ("", 0, "empty"),
    ("   ", 0, "empty"),
    ("glove.thumb.__class__", 12, "dunder"),
    ("__import__('os')", 0, "dunder"),
    ("a.__b", 2, "dunder"),
    ("(glove.thumb).real", 13, "attribute access"),
    ("max(1, 2).real", 9, "attribute access"),
    ("1.5.x", 3, "attribute access"),
    ("glove .thumb", 0, "without spaces"),
    ("foo(1)", 0, "unknown function 'foo'"),
    ("mux(1, 2, 3)", 0, "did you mean mix"),
    ("eval(1)", 0, "unknown function 'eval'"),
    ("thumb", 0, "unknown name 'thumb'"),
    ("max", 0, "needs arguments"),
    ("glove.thumb(1)", 0, "is a channel, not a function"),
    ("(glove.thumb)(1)", 13, "can be called"),
    ("abs(1, 2)", 0, "abs() takes 1 argument"),
    ("clamp(1, 2)", 0, "clamp() takes 3 arguments"),
    ("fresh(1)", 0, "fresh() takes 2 arguments"),
    ("x = 1", 0, "unknown name 'x'"),
    ("a.b = 1", 4, "assignments"),
    ("a.b == 1", 4, "comparisons"),
    ("a.b < 1", 4, "comparisons"),
    ("2 ** 3", 2, "'**'"),
    ("7 // 2", 2, "'//'"),
    ("7 % 2", 2, "'%'"),
    ("'text'", 0, "strings"),
    ("[1, 2]", 0, "lists"),
    ("{1: 2}", 0, "braces"),
    ("a.b; a.c", 3, "statements"),
    ("lambda: 1", 0, "unknown name 'lambda'"),
    ("a.b : 1", 4, "not an expression"),
    ("import os", 0, "unknown name 'import'"),
    ("a.b if a.c else 1", 4, "expected an operator"),
    ("1, 2", 1, "outside a function call"),
    ("(1 + 2", 6, "expected ')'"),
    ("1 + 2)", 5, "unbalanced"),
    ("max(1 2)", 6, "',' or ')'"),
    ("1 +", 3, "the end of the expression"),
    ("2x", 1, "expected an operator"),
    ("1e999", 0, "out of range"),
    ("glove.", 6, "expected a channel name"),
    ("glove.thümb", 8, "unexpected character"),
    ("a.b ? 1 : 0", 4, "conditionals"),
    ("\u00b2", 0, "unexpected character"),       # '²'.isdigit() is True: found by the fuzz below
    ("1 + \u0661", 4, "unexpected character"),   # an Arabic-Indic digit
    ("a.b\u00b2", 3, "unexpected character"),
])
def test_refused_forms_say_where_and_why(text, offset, words):
    """Catches a grammar hole (attribute access, calls of other names, dunders, statements) or a wrong offset."""
    with pytest.raises(ExprError) as info:
        parse_expr(text)
    assert info.value.offset == offset
    assert words in info.value.message


def test_nesting_is_bounded_not_a_recursion_error():
    """Catches a RecursionError (or a crashed interpreter) on '((((...' from a hostile or generated file."""
    for text in ("(" * 10_000 + "1" + ")" * 10_000, "-" * 10_000 + "1", "abs(" * 5000 + "1" + ")" * 5000):
        with pytest.raises(ExprError) as info:
            parse_expr(text)
        assert "nested too deeply" in info.value.message or "too long" in info.value.message
    parse_expr("(" * (MAX_DEPTH - 1) + "1" + ")" * (MAX_DEPTH - 1))


def test_hostile_text_never_runs():
    """Catches any route from a mapping file to eval/exec/compile (the parser must only build a tree)."""
    calls = []
    # the parser's own lazy imports first: importing a module whose bytecode is not cached compiles it
    parse_mapping('[devices]\nglove = "sim://glove"\n[[motion]]\nname = "m"\ninput = "glove.thumb"\n', ["m"])
    saved = builtins.eval, builtins.exec, builtins.compile
    builtins.eval = lambda *a, **k: calls.append("eval")
    builtins.exec = lambda *a, **k: calls.append("exec")
    builtins.compile = lambda *a, **k: calls.append("compile")
    try:
        for text in ("__import__('os').system('false')", "glove.__class__.__bases__", "(lambda: 0)()",
                     "exec('1')", "().__class__", "open('x')", "glove.thumb + exec"):
            body = f'[devices]\nglove = "sim://glove"\n[[motion]]\nname = "m"\ninput = {json.dumps(text)}\n'
            with pytest.raises(MappingError):
                parse_mapping(body, ["m"])
    finally:
        builtins.eval, builtins.exec, builtins.compile = saved
    assert calls == []


# -- fuzz ---------------------------------------------------------------------------

EXPR_CHARS = string.ascii_letters[:8] + "_.0123456789 +-*/(),'\"=[]{}<>:;!%^&|~`#\\\n\t" + "éü\u00a0"
WORDS = st.sampled_from(["glove.thumb", "face.jawOpen", "max", "min", "abs", "clamp", "mix", "fresh", "__x__",
                         "(", ")", ",", ".", "+", "-", "*", "/", "**", "1", "0.5", "1e3", " ", "a.b.c", "x",
                         "lambda", "=", "'", "__import__", ".real", "desk.cc.0.7"])


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(EXPR_CHARS, max_size=60), st.lists(WORDS, max_size=25).map("".join), st.text(max_size=40)))
def test_fuzz_parser_only_raises_expr_error(text):
    """Catches any other exception (IndexError, ValueError from float(), RecursionError) escaping the parser."""
    try:
        tree = parse_expr(text)
    except ExprError as exc:
        assert 0 <= exc.offset <= len(text)
        return
    assert channels_of(tree) is not None  # a tree came back: walking it works


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(EXPR_CHARS, max_size=60), st.lists(WORDS, max_size=25).map("".join)))
def test_fuzz_mapping_errors_name_the_offending_character(text):
    """Catches positions off by one or pointing outside the string, and non-MappingError escapes via the loader."""
    body = f'[devices]\nglove = "sim://glove"\nface = "vmc://127.0.0.1:1"\na = "osc://127.0.0.1:2"\n' \
           f'[[motion]]\nname = "m"\ninput = {json.dumps(text)}\n'
    try:
        parse_mapping(body, ["m"], source="fuzz.toml")
    except MappingError as exc:
        assert str(exc).startswith("fuzz.toml:")
        try:
            parse_expr(text)
            return  # the syntax is fine: refused for its channels' devices
        except ExprError as e:
            offset = e.offset
        simple = not any(c in text for c in '"\\\n\t\r') and all(0x20 <= ord(c) < 0x7f for c in text)
        if simple:  # one line, no escapes: the column is exactly 'input = "' + offset
            assert (exc.line, exc.col) == (7, 10 + offset)
        else:
            assert exc.line >= 7


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_fuzz_whole_files_only_raise_mapping_error(text):
    """Catches tomllib errors, TypeErrors on odd value types or scanner crashes escaping parse_mapping."""
    try:
        parse_mapping(text, ["m", "jawOpen"])
    except MappingError as exc:
        assert isinstance(exc, MimesysError) and exc.problems


TOKENISH = st.sampled_from(['[devices]\n', 'a = "osc://x"\n', '[[motion]]\n', 'name = "m"\n', 'input = "a.b"\n',
                            'range = [0, 1]\n', 'curve = "gamma:2"\n', 'filter = "ema:alpha=0.5"\n', '[auto]\n',
                            'a = "arkit"\n', 'clamp = [1, 0]\n', 'input = 3\n', 'name = 3\n', '[profiles.x]\n',
                            '"q.k" = 1\n', 'motion = 1\n', '[[expression]]\n', "input = '''a.b'''\n", '#c\n',
                            'deadzone = 1\n', 'release = -1\n', 'on_loss = "x"\n', 'x.y.z = [1, {a = 2}]\n'])


@settings(max_examples=300, deadline=None)
@given(st.lists(TOKENISH, max_size=14).map("".join))
def test_fuzz_structured_files_only_raise_mapping_error(text):
    """Catches crashes on valid TOML of unexpected shape (a number where a table is due, dotted keys...)."""
    try:
        m = parse_mapping(text, ["m", "jawOpen"])
    except MappingError as exc:
        for line, col, _ in exc.problems:
            assert line is None or 1 <= line <= text.count("\n") + 1
        return
    m.state()  # whatever parsed also compiles


# structured trees: to_text -> parse round trip, and evaluation against a direct interpretation

NAMES = ["a.x", "a.y", "b.z", "b.w.0"]
nums = st.floats(0, 1e3, allow_nan=False).map(lambda v: Num(v, 0))
leaves = st.one_of(nums, st.sampled_from(NAMES).map(lambda n: Chan(n, 0)))


def _call(fn, lo, hi):
    return lambda children: st.lists(children, min_size=lo, max_size=hi).map(lambda a: Call(fn, tuple(a), 0))


trees = st.recursive(leaves, lambda c: st.one_of(
    c.map(lambda x: Neg(x, 0)),
    st.tuples(st.sampled_from("+-*/"), c, c).map(lambda t: Bin(t[0], t[1], t[2], 0)),
    _call("min", 1, 3)(c), _call("max", 1, 3)(c), _call("abs", 1, 1)(c), _call("clamp", 3, 3)(c),
    _call("mix", 3, 3)(c), _call("fresh", 2, 2)(c)), max_leaves=12)


def interpret(node, values: dict, live: dict) -> float:
    """Direct float64 reading of a tree (independent of the array program)."""
    f64 = np.float64
    if isinstance(node, Num):
        return f64(node.value)
    if isinstance(node, Chan):
        return f64(values[node.name])
    if isinstance(node, Neg):
        return -interpret(node.x, values, live)
    if isinstance(node, Bin):
        a, b = interpret(node.a, values, live), interpret(node.b, values, live)
        return {"+": a + b, "-": a - b, "*": a * b, "/": a / b}[node.op]
    xs = [interpret(a, values, live) for a in node.args]
    if node.fn in ("min", "max", "abs", "clamp") and any(math.isnan(x) for x in xs):
        return f64("nan")
    if node.fn == "min":
        return min(xs)
    if node.fn == "max":
        return max(xs)
    if node.fn == "abs":
        return abs(xs[0])
    if node.fn == "clamp":
        return min(max(xs[0], xs[1]), xs[2])
    if node.fn == "mix":
        return xs[0] + (xs[1] - xs[0]) * xs[2]
    devices = {c.name.split(".")[0] for c in channels_of(node.args[0])}
    return xs[0] if all(live[d] for d in devices) else xs[1]


@settings(max_examples=300, deadline=None)
@given(trees, st.lists(st.floats(-10, 10, allow_nan=False), min_size=4, max_size=4), st.booleans(), st.booleans())
def test_structured_trees_round_trip_and_compute_like_their_reading(tree, vals, live_a, live_b):
    """Catches a parser that changes a tree's meaning, and an array program that computes something else."""
    text = to_text(tree)
    assert shape(parse_expr(text)) == shape(tree)
    values = dict(zip(NAMES, vals))
    live = {"a": live_a, "b": live_b}
    prog = Program(lambda alias, base: "unity")
    code = prog.compile(tree)
    prog.finish()
    buf = np.zeros(prog.n_slots)
    for s, i in zip(prog.leaf_slots, range(len(prog.leaves))):
        buf[s] = values[prog.leaves[i].name]
    for s, v in prog.consts:
        buf[s] = v
    for s, alias in prog.live:
        buf[s] = float(live[alias])
    with np.errstate(all="ignore"):
        prog.run(buf)
        want = interpret(tree, values, live)
    got = buf[code.slot]
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
