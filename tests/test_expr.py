"""The restricted expression parser: grammar, exactness, and rejection of anything else."""

from __future__ import annotations

import pytest
import sympy as sp

from underact.derive.errors import ExpressionError
from underact.derive.expr import parse_expression

x, y = sp.symbols("x y")
NAMES = {"x": x, "y": y}


@pytest.mark.parametrize(
    "text, expected",
    [
        ("x + 2*y", x + 2 * y),
        ("-x^2", -(x**2)),  # ^ binds tighter than unary minus
        ("2^3^2", sp.Integer(2) ** 9),  # right associative
        ("x**2", x**2),
        ("x/2/y", x / (2 * y)),
        ("(x + y)*(x - y)", (x + y) * (x - y)),
        ("sin(x)^2 + cos(pi/2)", sp.sin(x) ** 2),
        ("sqrt(4) + exp(0) + tan(x)", 3 + sp.tan(x)),
        ("0.056", sp.Rational(7, 125)),
        ("1e-3", sp.Rational(1, 1000)),
        (".5*x", x / 2),
    ],
)
def test_grammar(text: str, expected: sp.Expr) -> None:
    got = parse_expression(text, NAMES)
    assert sp.expand(got - expected) == 0


def test_numbers_are_exact_rationals() -> None:
    e = parse_expression("0.1 + 0.2", NAMES)
    assert e == sp.Rational(3, 10)
    assert isinstance(e, sp.Rational)


@pytest.mark.parametrize(
    "text, token",
    [
        ("__import__('os').system('true')", "'"),
        ("x.real", "."),
        ("x; y", ";"),
        ("x @ y", "@"),
        ("lambda: 1", ":"),
        ("x[0]", "["),
        ("x == y", "="),
    ],
)
def test_foreign_characters_rejected(text: str, token: str) -> None:
    with pytest.raises(ExpressionError) as err:
        parse_expression(text, NAMES, field="joints[0].link.mass")
    msg = str(err.value)
    assert "joints[0].link.mass" in msg and repr(token) in msg


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("foo + 1", "unknown name 'foo'"),
        ("eval(x)", "unknown name 'eval'"),
        ("sin x", "function sin needs '('"),
        ("(x + y", "expected ')'"),
        ("x +", "end of expression"),
        ("", "empty expression"),
        ("x y", "unexpected token"),
        ("log(x)", "unknown name 'log'"),
    ],
)
def test_malformed_expressions_rejected(text: str, fragment: str) -> None:
    with pytest.raises(ExpressionError, match=None) as err:
        parse_expression(text, NAMES, field="f")
    assert fragment in str(err.value)


def test_non_string_rejected() -> None:
    with pytest.raises(ExpressionError):
        parse_expression(3, NAMES)  # type: ignore[arg-type]


def test_inverse_trigonometric_functions_and_atan2() -> None:
    x, y = sp.symbols("x y")
    names = {"x": x, "y": y}
    assert parse_expression("atan2(y, 2*x) + asin(x) - acos(y) + atan(1)", names) == (
        sp.atan2(y, 2 * x) + sp.asin(x) - sp.acos(y) + sp.pi / 4
    )
    with pytest.raises(ExpressionError, match="expected ','"):
        parse_expression("atan2(y)", names)
    with pytest.raises(ExpressionError):
        parse_expression("sin(x, y)", names)
