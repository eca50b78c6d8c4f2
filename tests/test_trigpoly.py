"""The canonical trigonometric-polynomial algebra."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from underact.derive.trigpoly import NotTrigPolynomial, TrigRing, find_atoms, trig_equal

a, b, c = sp.symbols("a b c")
m, l = sp.symbols("m l")


def ring() -> TrigRing:
    return TrigRing((a, b, c), (m, l))


def test_angle_addition_collapses() -> None:
    R = ring()
    e = R.cos(a) * R.cos(b) - R.sin(a) * R.sin(b)
    assert e == R.from_sympy(sp.cos(a + b))
    assert len(e) == 1


def test_pythagoras_is_exactly_one() -> None:
    R = ring()
    assert R.sin(a) ** 2 + R.cos(a) ** 2 == R.const(1)


def test_canonical_sign_normalization() -> None:
    R = ring()
    assert R.from_sympy(sp.sin(b - a)) == -R.from_sympy(sp.sin(a - b))
    assert R.from_sympy(sp.cos(b - a)) == R.from_sympy(sp.cos(a - b))


def test_offsets_and_multiples() -> None:
    assert trig_equal(sp.sin(a + sp.pi / 2), sp.cos(a), [a])
    assert trig_equal(sp.sin(2 * a), 2 * sp.sin(a) * sp.cos(a), [a])
    assert trig_equal(sp.cos(3 * a), 4 * sp.cos(a) ** 3 - 3 * sp.cos(a), [a])
    assert not trig_equal(sp.sin(a) ** 2, sp.cos(a) ** 2, [a])


def test_derivatives_match_sympy(rng: np.random.Generator) -> None:
    R = ring()
    e = m * l * sp.sin(a + 2 * b) * sp.cos(c) ** 2 + l**2 * sp.cos(a - b)
    t = R.from_sympy(e)
    for s in (a, b, c, m, l):
        got = t.diff(s).to_sympy()
        want = sp.diff(e, s)
        f = sp.lambdify((a, b, c, m, l), got - want)
        for _ in range(20):
            assert abs(f(*rng.uniform(-3, 3, 5))) < 1e-12


def test_roundtrip_numerically(rng: np.random.Generator) -> None:
    R = ring()
    e = (m * sp.sin(a) + l * sp.cos(b - c)) ** 3 - sp.sin(a + b + c) * m
    back = R.from_sympy(e).to_sympy()
    f = sp.lambdify((a, b, c, m, l), back - e)
    for _ in range(50):
        assert abs(f(*rng.uniform(-3, 3, 5))) < 1e-11


def test_atoms_for_non_polynomial_constants() -> None:
    alpha = sp.Symbol("alpha")
    atoms, consts = find_atoms([sp.sqrt(2) * m, sp.cos(a + alpha), sp.sin(sp.Rational(1, 5))], [a], [m, alpha])
    assert atoms == [sp.sqrt(2)]
    assert set(consts) == {alpha, sp.Rational(1, 5)}
    R = TrigRing((a,), (m, alpha), tuple(atoms), tuple(consts))
    assert sp.simplify(R.from_sympy(sp.cos(a + alpha)).to_sympy() - sp.cos(a + alpha)) == 0
    # identities among constants stay exact: sqrt(2)^2 = 2, sin^2 + cos^2 = 1
    r2 = R.const(sp.sqrt(2))
    assert r2 * r2 * R.gen(m) == R.from_sympy(2 * m)
    e = sp.sin(alpha) ** 2 * sp.cos(a) + sp.cos(alpha) ** 2 * sp.cos(a)
    assert R.from_sympy(e) == R.cos(a)


@pytest.mark.parametrize("bad", [sp.sin(a) / (2 + sp.cos(a)), sp.sin(a * b), sp.sin(a / 2), sp.exp(a)])
def test_not_trig_polynomial(bad: sp.Expr) -> None:
    R = ring()
    with pytest.raises(NotTrigPolynomial):
        R.from_sympy(bad)


def test_poly_expr_is_exactly_what_sympy_builds() -> None:
    """The fast canonical construction equals ``as_expr`` (same args, same order, same hash) on random polynomials."""
    from sympy.polys.domains import QQ
    from sympy.polys.rings import ring as poly_ring

    from underact.derive.trigpoly import poly_expr

    gens = sp.symbols("x0:7")
    P = poly_ring(gens, QQ)[0]
    rng = np.random.default_rng(7)
    cases = [P.zero, P.one, P(QQ(-3, 4)), P.gens[2], -P.gens[0], P.gens[1] ** 5]
    for _ in range(300):
        terms = {}
        for _ in range(int(rng.integers(1, 12))):
            monom = tuple(int(e) for e in rng.integers(0, 3, len(gens)) * (rng.random(len(gens)) < 0.4))
            terms[monom] = QQ(int(rng.integers(-9, 10)), int(rng.integers(1, 5)))
        cases.append(P.from_dict({k: v for k, v in terms.items() if v}))
    for p in cases:
        ours, theirs = poly_expr(p), p.as_expr()
        assert ours == theirs and sp.srepr(ours) == sp.srepr(theirs) and hash(ours) == hash(theirs), p
