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

Limits (stated in the README, enforced while parsing, before any work grows with them):
at most MAX_LENGTH characters, MAX_DEPTH levels of nesting (parentheses, unary signs,
function calls, powers), literals of at most MAX_LITERAL_CHARS characters with a
magnitude in [1e-100, 1e100] (or 0); an exponent must be a number of magnitude at most
MAX_EXPONENT; the result must be real and finite where it is a number (no ``sqrt(-1)``,
``1/0``, ``0/0``), and its expansion (multiplying out every product and integer power)
must have at most MAX_EXPANDED_TERMS terms, estimated from the tree, never attempted.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Callable, Mapping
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

MAX_LENGTH = 10_000
MAX_DEPTH = 64
MAX_LITERAL_CHARS = 40
MAX_MAGNITUDE = Fraction(10) ** 100
MAX_EXPONENT = 32
MAX_EXPANDED_TERMS = 100_000

_TOKEN = re.compile(
    r"[ \t]*(?:(?P<number>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)"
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


def number_to_rational(text: str, *, field: str = "", expression: str = "") -> sp.Rational:
    """Exact rational value of a decimal literal ('0.056' -> 7/125, '1e-3' -> 1/1000).

    Raises ExpressionError for literals longer than MAX_LITERAL_CHARS or outside [1e-100, 1e100]
    (checked on the text first: ``1e9999999`` is refused without building the number).
    """
    mantissa, _, exponent = text.lower().partition("e")
    digits = mantissa.replace(".", "").lstrip("0")
    scale = (len(mantissa.split(".")[0].lstrip("0")) or -(len(mantissa) - len(mantissa.rstrip("0")))) if digits else 0
    if (
        len(text) > MAX_LITERAL_CHARS
        or (exponent and abs(int(exponent)) > 1000)
        or (digits and not -110 <= scale + int(exponent or 0) <= 110)
    ):
        raise ExpressionError(
            f"number literal {text[:20]}{'…' if len(text) > 20 else ''} is outside what underact reads",
            field=field,
            value=expression[:60],
            hint=f"literals have at most {MAX_LITERAL_CHARS} characters and a magnitude in [1e-100, 1e100]",
        )
    frac = Fraction(text)
    if frac != 0 and not (1 / MAX_MAGNITUDE <= abs(frac) <= MAX_MAGNITUDE):
        raise ExpressionError(
            f"number literal {text} is outside [1e-100, 1e100]",
            field=field,
            value=expression[:60],
            hint="write the value in SI units; underact computes in double precision",
        )
    return sp.Rational(frac.numerator, frac.denominator)


def expanded_terms(e: sp.Basic, cap: int = MAX_EXPANDED_TERMS) -> int:
    """Upper estimate of the number of terms of ``e`` multiplied out (sums add, products multiply, an integer
    power p of k terms gives C(k + p − 1, p)); stops growing past ``cap``. Never expands."""
    if isinstance(e, sp.Add):
        return min(cap + 1, sum(expanded_terms(a, cap) for a in e.args))
    if isinstance(e, sp.Mul):
        total = 1
        for a in e.args:
            total = min(cap + 1, total * expanded_terms(a, cap))
        return total
    if isinstance(e, sp.Pow) and e.exp.is_Integer and e.exp > 0:
        k, p = expanded_terms(e.base, cap), int(e.exp)
        return min(cap + 1, math.comb(k + p - 1, p)) if k > 1 else 1
    return 1


class _Parser:
    def __init__(self, text: str, names: Mapping[str, sp.Expr], field: str) -> None:
        self.text = text
        self.names = names
        self.field = field
        self.tokens = tokenize(text, field=field)
        self.i = 0
        self.depth = 0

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

    def enter(self, tok: Token) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExpressionError(
                f"expression nests deeper than {MAX_DEPTH} levels at position {tok.pos}",
                field=self.field,
                value=self.text[:60] + ("…" if len(self.text) > 60 else ""),
                hint="simplify it, or declare a parameter for a sub-expression",
            )

    def unary(self) -> sp.Expr:
        if self.tok.kind == "op" and self.tok.text in "+-":
            tok = self.take()
            self.enter(tok)
            e = self.unary()
            self.depth -= 1
            return e if tok.text == "+" else sp.Mul(-1, e)
        return self.power()

    def power(self) -> sp.Expr:
        base = self.atom()
        if self.tok.kind == "op" and self.tok.text in ("^", "**"):
            tok = self.take()
            self.enter(tok)
            exponent = self.unary()
            self.depth -= 1
            if exponent.free_symbols or not exponent.is_real or abs(exponent) > MAX_EXPONENT:
                shown = str(exponent) if len(str(exponent)) < 40 else str(exponent)[:40] + "…"
                raise ExpressionError(
                    f"exponent {shown} at position {tok.pos} is not a number of magnitude at most {MAX_EXPONENT}",
                    field=self.field,
                    value=self.text[:60] + ("…" if len(self.text) > 60 else ""),
                    hint="exponents are numbers such as 2, 1/2 or -3 (use exp() for other powers)",
                )
            if base.is_Rational and base != 0 and abs(float(exponent)) * abs(_log10(base)) > 100:
                raise ExpressionError(
                    f"power at position {tok.pos} is outside [1e-100, 1e100]",
                    field=self.field,
                    value=self.text[:60] + ("…" if len(self.text) > 60 else ""),
                    hint="write the value in SI units; underact computes in double precision",
                )
            return sp.Pow(base, exponent)
        return base

    def atom(self) -> sp.Expr:
        tok = self.take()
        if tok.kind == "number":
            return number_to_rational(tok.text, field=self.field, expression=self.text)
        if tok.kind == "op" and tok.text == "(":
            self.enter(tok)
            e = self.expr()
            self.expect(")")
            self.depth -= 1
            return e
        if tok.kind == "name":
            if tok.text in FUNCTIONS:
                if not (self.tok.kind == "op" and self.tok.text == "("):
                    raise self.error(self.tok, f"function {tok.text} needs '(' after it")
                self.take()
                self.enter(tok)
                args = [self.expr()]
                for _ in range(_ARITY.get(tok.text, 1) - 1):
                    self.expect(",")
                    args.append(self.expr())
                self.expect(")")
                self.depth -= 1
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
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"expression longer than {MAX_LENGTH} characters",
            field=field,
            value=text[:40] + "…",
            hint="declare parameters for sub-expressions",
        )
    e = _Parser(text, names, field).parse()
    if e.has(sp.zoo, sp.nan, sp.oo, -sp.oo, sp.I):
        raise ExpressionError(
            f"not a finite real expression: it evaluates to {_worst(e)}",
            field=field,
            value=text[:60],
            hint="no division by zero, no square root of a negative number",
        )
    try:
        _constants_finite(e)
    except (OverflowError, ValueError, ZeroDivisionError) as err:
        raise ExpressionError(
            f"a constant in this expression is not a finite double ({err})",
            field=field,
            value=text[:60],
            hint="values a model needs fit in a double (below 1e308); nest exp less deeply",
        ) from None
    if expanded_terms(e) > MAX_EXPANDED_TERMS:
        raise ExpressionError(
            f"multiplied out, this expression would have more than {MAX_EXPANDED_TERMS} terms (its exponent and sums)",
            field=field,
            value=text[:60],
            hint="lower the exponent or the number of terms; a physical model needs far fewer",
        )
    return e


_FLOAT_FUNCTIONS: dict[type[sp.Basic], Callable[..., float]] = {
    sp.sin: math.sin,
    sp.cos: math.cos,
    sp.tan: math.tan,
    sp.exp: math.exp,
    sp.log: math.log,
    sp.asin: math.asin,
    sp.acos: math.acos,
    sp.atan: math.atan,
    sp.atan2: math.atan2,
}


def float_value(e: sp.Basic, values: Mapping[sp.Symbol, float] | None = None) -> float:
    """``e`` evaluated in doubles, bottom up, with ``values`` for its symbols: OverflowError, ValueError or
    ZeroDivisionError where a double cannot hold a step (exp(exp(exp(100))) fails at once, where sympy's
    arbitrary-precision evalf would work for minutes). Only the grammar's operations (KeyError otherwise)."""
    if isinstance(e, sp.Symbol):
        if values is None or e not in values:
            raise KeyError(str(e))
        return float(values[e])
    if isinstance(e, sp.Rational):
        return float(Fraction(int(e.p), int(e.q)))  # OverflowError past 1e308
    if e is sp.pi:
        return math.pi
    if e is sp.E:
        return math.e
    if isinstance(e, sp.Float):
        return float(e)
    args = [float_value(a, values) for a in e.args]
    if isinstance(e, sp.Add):
        out = math.fsum(args)
    elif isinstance(e, sp.Mul):
        out = math.prod(args)
    elif isinstance(e, sp.Pow):
        out = math.pow(args[0], args[1])
    elif type(e) in _FLOAT_FUNCTIONS:
        out = _FLOAT_FUNCTIONS[type(e)](*args)
    else:
        raise KeyError(type(e).__name__)
    if not math.isfinite(out):
        raise OverflowError(f"{str(e)[:40]} overflows a double")
    return out


def _constants_finite(e: sp.Basic) -> None:
    """Every symbol-free part of ``e`` holds in a double (float_value), else its error."""
    if not e.args:
        return
    if not e.free_symbols:
        with contextlib.suppress(KeyError):  # an operation outside the grammar: sympy's checks judge it
            float_value(e)
        return
    for a in e.args:
        _constants_finite(a)


def _log10(r: sp.Rational) -> float:
    """log10 |r| of a nonzero rational, from its integers' digit counts (never overflows)."""
    p, q = abs(int(r.p)), int(r.q)
    return (math.log10(p) if p.bit_length() < 1000 else len(str(p))) - (
        math.log10(q) if q.bit_length() < 1000 else len(str(q))
    )


def _worst(e: sp.Expr) -> str:
    for atom, name in ((sp.nan, "nan (0/0)"), (sp.zoo, "complex infinity (x/0)"), (sp.I, "an imaginary number")):
        if e.has(atom):
            return name
    return "infinity"
