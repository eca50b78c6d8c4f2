"""Restricted expression parser for model files.

Model files are data, so their expressions are never handed to ``eval``, ``sympify`` or
``parse_expr``. This module tokenizes and parses the small grammar below with a
recursive-descent parser and builds sympy objects directly:

    expr    := term (('+' | '-') term)*
    term    := unary (('*' | '/') unary)*
    unary   := ('+' | '-') unary | power
    power   := atom (('^' | '**') unary)?          (right associative, binds tighter than unary minus)
    atom    := NUMBER | NAME | FUNC '(' expr ')' | '(' expr ')'
    FUNC    := sin | cos | tan | sqrt | exp
    NAME    := a declared name (parameter, coordinate, velocity) or ``pi``

Numbers become exact rationals (``0.056`` -> 7/125), so derivations stay exact.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from underact.derive.errors import ExpressionError

FUNCTIONS: dict[str, type[sp.Function]] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "sqrt": sp.sqrt,  # type: ignore[dict-item]
    "exp": sp.exp,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
    "atan2": sp.atan2,  # two arguments: atan2(y, x)
}
_ARITY = {"atan2": 2}
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi}
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS)

_TOKEN = re.compile(
    r"\s*(?:(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<op>\*\*|[-+*/^(),]))"
)


@dataclass(frozen=True)
class Token:
    kind: str  # "number" | "name" | "op" | "end"
    text: str
    pos: int


def tokenize(text: str, *, field: str = "") -> list[Token]:
    """Split ``text`` into tokens; any character outside the grammar raises ExpressionError."""
    tokens: list[Token] = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            bad = text[pos:].lstrip()[:1]
            at = len(text) - len(text[pos:].lstrip())
            raise ExpressionError(
                f"unexpected character {bad!r} at position {at}",
                field=field,
                value=text,
                hint="expressions may use numbers, declared names, + - * / ^, parentheses, sin cos tan sqrt exp and pi",
            )
        kind = m.lastgroup or "op"
        start = m.start(kind)
        tokens.append(Token(kind, m.group(kind), start))
        pos = m.end()
    tokens.append(Token("end", "", len(text)))
    return tokens


def number_to_rational(text: str) -> sp.Rational:
    """Exact rational value of a decimal literal ('0.056' -> 7/125, '1e-3' -> 1/1000)."""
    frac = Fraction(text)
    return sp.Rational(frac.numerator, frac.denominator)


class _Parser:
    def __init__(self, text: str, names: Mapping[str, sp.Expr], field: str) -> None:
        self.text = text
        self.names = names
        self.field = field
        self.tokens = tokenize(text, field=field)
        self.i = 0

    def error(self, tok: Token, why: str) -> ExpressionError:
        shown = tok.text if tok.kind != "end" else "end of expression"
        return ExpressionError(
            f"{why}: offending token {shown!r} at position {tok.pos}",
            field=self.field,
            value=self.text,
            hint="expressions may use numbers, declared names, + - * / ^, parentheses, sin cos tan sqrt exp and pi",
        )

    @property
    def tok(self) -> Token:
        return self.tokens[self.i]

    def take(self) -> Token:
        t = self.tokens[self.i]
        self.i += 1
        return t

    def expect(self, text: str) -> None:
        if self.tok.text != text or self.tok.kind != "op":
            raise self.error(self.tok, f"expected {text!r}")
        self.i += 1

    def parse(self) -> sp.Expr:
        if self.tok.kind == "end":
            raise self.error(self.tok, "empty expression")
        e = self.expr()
        if self.tok.kind != "end":
            raise self.error(self.tok, "unexpected token")
        return e

    def expr(self) -> sp.Expr:
        e = self.term()
        while self.tok.kind == "op" and self.tok.text in "+-":
            op = self.take().text
            rhs = self.term()
            e = sp.Add(e, rhs) if op == "+" else sp.Add(e, sp.Mul(-1, rhs))
        return e

    def term(self) -> sp.Expr:
        e = self.unary()
        while self.tok.kind == "op" and self.tok.text in ("*", "/"):
            op = self.take().text
            rhs = self.unary()
            e = sp.Mul(e, rhs) if op == "*" else sp.Mul(e, sp.Pow(rhs, -1))
        return e

    def unary(self) -> sp.Expr:
        if self.tok.kind == "op" and self.tok.text in "+-":
            op = self.take().text
            e = self.unary()
            return e if op == "+" else sp.Mul(-1, e)
        return self.power()

    def power(self) -> sp.Expr:
        base = self.atom()
        if self.tok.kind == "op" and self.tok.text in ("^", "**"):
            self.take()
            return sp.Pow(base, self.unary())
        return base

    def atom(self) -> sp.Expr:
        tok = self.take()
        if tok.kind == "number":
            return number_to_rational(tok.text)
        if tok.kind == "op" and tok.text == "(":
            e = self.expr()
            self.expect(")")
            return e
        if tok.kind == "name":
            if tok.text in FUNCTIONS:
                if not (self.tok.kind == "op" and self.tok.text == "("):
                    raise self.error(self.tok, f"function {tok.text} needs '(' after it")
                self.take()
                args = [self.expr()]
                for _ in range(_ARITY.get(tok.text, 1) - 1):
                    self.expect(",")
                    args.append(self.expr())
                self.expect(")")
                return FUNCTIONS[tok.text](*args)  # type: ignore[return-value]
            if tok.text in CONSTANTS:
                return CONSTANTS[tok.text]
            if tok.text in self.names:
                return self.names[tok.text]
            known = ", ".join(sorted(self.names)) or "none declared"
            raise ExpressionError(
                f"unknown name {tok.text!r} at position {tok.pos}",
                field=self.field,
                value=self.text,
                hint=f"declare it under [parameters] or use one of: {known}",
            )
        raise self.error(tok, "unexpected token")


def parse_expression(text: str, names: Mapping[str, sp.Expr], *, field: str = "") -> sp.Expr:
    """Parse ``text`` in the restricted grammar, resolving names through ``names``.

    Parameters
    ----------
    text: the expression, e.g. ``"m2*l1*c2*cos(theta2)"``.
    names: allowed names -> sympy objects (parameters, coordinates, velocities).
    field: the field path reported in errors, e.g. ``"joints[1].link.mass"``.

    Raises
    ------
    ExpressionError: on any token outside the grammar, naming the field and the token.
    """
    if not isinstance(text, str):
        raise ExpressionError("expression must be a string", field=field, value=text)
    if len(text) > 10_000:
        raise ExpressionError("expression longer than 10 000 characters", field=field, value=text[:40] + "…")
    return _Parser(text, names, field).parse()
