"""The mapping's input expression language: a tokenizer and a recursive-descent parser.

Grammar (whitespace free between tokens)::

    expr    := term (("+" | "-") term)*
    term    := unary (("*" | "/") unary)*
    unary   := ("-" | "+") unary | primary
    primary := NUMBER | CHANNEL | FUNC "(" expr ("," expr)* ")" | "(" expr ")"
    CHANNEL := ALIAS "." PART ("." PART)*      e.g. glove.thumb  desk.cc.0.7  body.Head.yaw
    FUNC    := min | max | abs | clamp | mix | fresh

There is nothing else: no attribute access on values, no calls of other names,
no subscripts, strings, comparisons, keywords or statements, and names that
start with ``__`` are refused. The parser never evaluates anything; it builds a
small tree (`Num`, `Chan`, `Neg`, `Bin`, `Call`) that `runtime.show.program`
compiles into array operations. Every error is an `ExprError` carrying the
character offset of the offending text, which the mapping loader turns into
``FILE:LINE:COL``.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from typing import Union

__all__ = ["ExprError", "Num", "Chan", "Neg", "Bin", "Call", "Node", "FUNCTIONS", "parse_expr",
           "channels_of", "to_text", "MAX_DEPTH", "MAX_LENGTH"]

MAX_DEPTH = 64
"""Deepest nesting of parentheses, calls and unary signs while parsing, and the greatest height
of the tree (operators, calls and signs above a number or channel): a chain ``a+b+c+…`` parses
without recursion but is a tree one level deeper per term, which every walker after the
parser (the compiler, `to_text`) recurses through. A guard against stack exhaustion."""
MAX_LENGTH = 4096
"""Longest expression text accepted (characters)."""

FUNCTIONS: dict[str, tuple[int, int | None, str]] = {
    # name: (min args, max args or None, signature for messages)
    "min": (1, None, "min(a, b, ...)"),
    "max": (1, None, "max(a, b, ...)"),
    "abs": (1, 1, "abs(x)"),
    "clamp": (3, 3, "clamp(x, lo, hi)"),
    "mix": (3, 3, "mix(a, b, t)"),
    "fresh": (2, 2, "fresh(a, b)"),
}


class ExprError(ValueError):
    """A malformed expression. offset : index into the expression text of the offending character."""

    def __init__(self, offset: int, message: str) -> None:
        super().__init__(message)
        self.offset = offset
        self.message = message


@dataclass(frozen=True)
class Num:
    value: float
    pos: int


@dataclass(frozen=True)
class Chan:
    name: str  # "glove.thumb"
    pos: int


@dataclass(frozen=True)
class Neg:
    x: "Node"
    pos: int


@dataclass(frozen=True)
class Bin:
    op: str  # + - * /
    a: "Node"
    b: "Node"
    pos: int


@dataclass(frozen=True)
class Call:
    fn: str
    args: tuple
    pos: int


Node = Union[Num, Chan, Neg, Bin, Call]

_NUM = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # ASCII digits only: '²'.isdigit()
_HEAD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_PART = re.compile(r"[A-Za-z0-9_]+")
_WS = " \t\r\n"
_DIGITS = "0123456789"
_HINTS = {
    "'": "strings are not part of the language",
    '"': "strings are not part of the language",
    "[": "subscripts and lists are not part of the language",
    "]": "subscripts and lists are not part of the language",
    "{": "braces are not part of the language",
    "}": "braces are not part of the language",
    "=": "assignments and comparisons are not part of the language (an expression computes a number)",
    "<": "comparisons are not part of the language",
    ">": "comparisons are not part of the language",
    "!": "comparisons are not part of the language",
    ";": "one expression only, no statements",
    ":": "not an expression",
    "%": "operator '%' is not supported (expected + - * /)",
    "@": "operator '@' is not supported (expected + - * /)",
    "&": "operator '&' is not supported (expected + - * /)",
    "|": "operator '|' is not supported (expected + - * /)",
    "^": "operator '^' is not supported (expected + - * /; curves do powers: curve = \"gamma:G\")",
    "~": "operator '~' is not supported (expected + - * /)",
    "\\": "line continuations are not part of the language",
    "`": "backquotes are not part of the language",
    "$": "not an expression",
    "?": "conditionals are not part of the language (use fresh(a, b) or clamp)",
    "#": "comments go outside the TOML string",
}


def _dunder(part: str, pos: int) -> None:
    if part.startswith("__"):
        raise ExprError(pos, f"dunder names like '{part}' are not allowed")


def _tokens(text: str) -> list[tuple[str, object, int]]:
    """(kind, value, offset) tokens; kinds: num name op end, or a final "bad" carrying its ExprError.

    A bad character ends the list instead of raising, so the parser reports
    whichever problem comes first in the text.
    """
    out: list[tuple[str, object, int]] = []
    try:
        _scan(text, out)
    except ExprError as exc:
        out.append(("bad", exc, exc.offset))
    return out


def _scan(text: str, out: list) -> None:
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in _WS:
            i += 1
            continue
        if c in _DIGITS or (c == "." and i + 1 < n and text[i + 1] in _DIGITS):
            m = _NUM.match(text, i)
            value = float(m.group())
            if not math.isfinite(value):
                raise ExprError(i, f"number {m.group()} is out of range (expected a finite number)")
            j = m.end()
            if j < n and (text[j].isalnum() or text[j] in "_."):
                if text[j] == ".":
                    raise ExprError(j, "attribute access is not supported (a channel is written ALIAS.CHANNEL)")
                raise ExprError(j, f"expected an operator after the number {m.group()}")
            out.append(("num", value, i))
            i = j
            continue
        if c.isascii() and (c.isalpha() or c == "_"):
            m = _HEAD.match(text, i)
            parts = [m.group()]
            _dunder(parts[0], i)
            j = m.end()
            while j < n and text[j] == ".":
                p = _PART.match(text, j + 1)
                if p is None:
                    raise ExprError(j + 1, f"expected a channel name after '{'.'.join(parts)}.'")
                _dunder(p.group(), j + 1)
                parts.append(p.group())
                j = p.end()
            out.append(("name", ".".join(parts), i))
            i = j
            continue
        if c in "+-*/(),":
            if c == "*" and text.startswith("**", i):
                raise ExprError(i, "operator '**' is not supported (expected + - * /; curves do powers: curve = \"gamma:G\")")
            if c == "/" and text.startswith("//", i):
                raise ExprError(i, "operator '//' is not supported (expected + - * /)")
            out.append(("op", c, i))
            i += 1
            continue
        if c == ".":
            raise ExprError(i, "attribute access is not supported (a channel is written ALIAS.CHANNEL, no spaces)")
        hint = _HINTS.get(c)
        if hint is None:
            hint = f"unexpected character {c!r} (expected a number, a channel ALIAS.CHANNEL, a function, + - * / or parentheses)"
        raise ExprError(i, hint)
    out.append(("end", None, n))


class _Parser:
    def __init__(self, text: str) -> None:
        self.toks = _tokens(text)
        self.i = 0
        self.depth = 0

    def peek(self) -> tuple[str, object, int]:
        tok = self.toks[self.i]
        if tok[0] == "bad":
            raise tok[1]
        return tok

    def take(self) -> tuple[str, object, int]:
        tok = self.peek()
        self.i += 1
        return tok

    def expect(self, op: str, what: str) -> None:
        kind, value, pos = self.peek()
        if kind == "op" and value == op:
            self.i += 1
            return
        raise ExprError(pos, f"expected {what}, found {_describe(kind, value)}")

    def enter(self, pos: int) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExprError(pos, f"expression nested too deeply (at most {MAX_DEPTH} levels)")

    def expr(self) -> Node:
        node = self.term()
        while True:
            kind, value, pos = self.peek()
            if kind == "op" and value in "+-":
                self.i += 1
                node = Bin(value, node, self.term(), pos)
            else:
                return node

    def term(self) -> Node:
        node = self.unary()
        while True:
            kind, value, pos = self.peek()
            if kind == "op" and value in "*/":
                self.i += 1
                node = Bin(value, node, self.unary(), pos)
            else:
                return node

    def unary(self) -> Node:
        kind, value, pos = self.peek()
        if kind == "op" and value in "+-":
            self.i += 1
            self.enter(pos)
            x = self.unary()
            self.depth -= 1
            return Neg(x, pos) if value == "-" else x
        node = self.primary()
        kind, value, pos = self.peek()
        if kind == "op" and value == "(":
            raise ExprError(pos, "only the functions " + ", ".join(sorted(FUNCTIONS)) + " can be called")
        return node

    def primary(self) -> Node:
        kind, value, pos = self.take()
        if kind == "num":
            return Num(value, pos)
        if kind == "op" and value == "(":
            self.enter(pos)
            node = self.expr()
            self.expect(")", "')'")
            self.depth -= 1
            return node
        if kind == "name":
            nxt = self.toks[self.i]  # a look only: a bad token after an unknown name is the second problem
            is_call = nxt[0] == "op" and nxt[1] == "("
            if "." in value:
                if is_call:
                    raise ExprError(pos, f"'{value}' is a channel, not a function (functions: {', '.join(sorted(FUNCTIONS))})")
                return Chan(value, pos)
            if is_call:
                return self.call(value, pos)
            if value in FUNCTIONS:
                raise ExprError(pos, f"function '{value}' needs arguments: {FUNCTIONS[value][2]}")
            raise ExprError(pos, f"unknown name '{value}' (a channel is written ALIAS.CHANNEL without spaces, e.g. glove.thumb)")
        raise ExprError(pos, f"expected a number, a channel or '(', found {_describe(kind, value)}")

    def call(self, name: str, pos: int) -> Node:
        if name not in FUNCTIONS:
            near = difflib.get_close_matches(name, FUNCTIONS, n=1)
            hint = f"did you mean {near[0]}? " if near else ""
            raise ExprError(pos, f"unknown function '{name}' ({hint}expected one of: {', '.join(sorted(FUNCTIONS))})")
        self.i += 1  # the "("
        self.enter(pos)
        args = [self.expr()]
        while True:
            kind, value, p = self.peek()
            if kind == "op" and value == ",":
                self.i += 1
                args.append(self.expr())
                continue
            break
        self.expect(")", f"',' or ')' to close {name}(")
        self.depth -= 1
        lo, hi, sig = FUNCTIONS[name]
        if len(args) < lo or (hi is not None and len(args) > hi):
            raise ExprError(pos, f"{name}() takes {_count(lo, hi)}, got {len(args)} ({sig})")
        return Call(name, tuple(args), pos)


def _count(lo: int, hi: int | None) -> str:
    if hi is None:
        return f"at least {lo} argument" + ("s" if lo > 1 else "")
    return f"{lo} argument" + ("s" if lo > 1 else "")


def _describe(kind: str, value: object) -> str:
    if kind == "end":
        return "the end of the expression"
    if kind == "num":
        return f"the number {value:g}"
    if kind == "name":
        return f"'{value}'"
    return f"'{value}'"


def parse_expr(text: str) -> Node:
    """Parse one input expression into a tree. Raises ExprError(offset, message), nothing else."""
    if not isinstance(text, str):
        raise ExprError(0, f"an expression is a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExprError(MAX_LENGTH, f"expression too long ({len(text)} characters, at most {MAX_LENGTH})")
    p = _Parser(text)
    if p.peek()[0] == "end":
        raise ExprError(0, "empty expression (expected e.g. \"glove.thumb\" or \"max(glove.thumb, face.jawOpen)\")")
    node = p.expr()
    kind, value, pos = p.peek()
    if kind != "end":
        if kind == "op" and value == ")":
            raise ExprError(pos, "unbalanced ')'")
        if kind == "op" and value == ",":
            raise ExprError(pos, "',' outside a function call (one expression only)")
        raise ExprError(pos, f"expected an operator (+ - * /) or the end, found {_describe(kind, value)}")
    _check_height(node)
    return node


def _children(n: Node) -> tuple:
    if isinstance(n, Neg):
        return (n.x,)
    if isinstance(n, Bin):
        return (n.a, n.b)
    if isinstance(n, Call):
        return n.args
    return ()


def _check_height(root: Node) -> None:
    """ExprError at the first node more than MAX_DEPTH levels above the leaves (without recursion)."""
    height: dict[int, int] = {}
    stack = [(root, False)]
    while stack:
        n, visited = stack.pop()
        kids = _children(n)
        if not visited:
            stack.append((n, True))
            stack.extend((k, False) for k in kids)
            continue
        h = 1 + max(height[id(k)] for k in kids) if kids else 0
        if h > MAX_DEPTH:
            raise ExprError(n.pos, f"expression nested too deeply: more than {MAX_DEPTH} levels of operators, "
                                   "calls and signs (a chain a+b+c+... is a level per term: group it, "
                                   "(a+b+c)+(d+e+f) is 3 levels)")
        height[id(n)] = h


def channels_of(node: Node) -> list[Chan]:
    """Every channel reference in the tree, in source order."""
    out: list[Chan] = []
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, Chan):
            out.append(n)
        elif isinstance(n, Neg):
            stack.append(n.x)
        elif isinstance(n, Bin):
            stack += [n.b, n.a]
        elif isinstance(n, Call):
            stack += reversed(n.args)
    return out


def to_text(node: Node) -> str:
    """Canonical text of a tree (fully parenthesised); parse_expr(to_text(t)) == t up to positions."""
    if isinstance(node, Num):
        return repr(float(node.value))
    if isinstance(node, Chan):
        return node.name
    if isinstance(node, Neg):
        return f"(-{to_text(node.x)})"
    if isinstance(node, Bin):
        return f"({to_text(node.a)} {node.op} {to_text(node.b)})"
    return f"{node.fn}({', '.join(to_text(a) for a in node.args)})"
