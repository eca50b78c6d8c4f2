"""The closed form rewritten for code: single-angle trigonometry, and H's LDLᵀ factors in exact arithmetic.

The derivation keeps H, C and G as canonical trigonometric polynomials (``derive.trigpoly``):
cos(θ1 + θ2), cos 2θ2 — compact for algebra, but in C each distinct angle is a libm call, and
a Furuta pendulum's H carries cos 2θ2 beside the cos θ2 and sin θ2 its bias needs. Expanded
into products of single-angle sines and cosines, a kernel calls sin and cos once per joint
angle (gcc merges the pair into one ``sincos``).

And the LDLᵀ traced in CasADi (``recursive.ldl_factor``) cannot fold constants across its
products: the Pendubot's first pivot H11 − H12²/H22 stays eight operations, where in exact
arithmetic it is k0 + k2 cos² θ2 (the terms in cos θ2 cancel). Factoring the closed-form H
with the parameters folded as exact rationals gives pivots and multipliers that are short
polynomials (or ratios of them), each rounded to double once.

Both are candidates beside the others, chosen by operation cost (``derive.codegen.functions``),
and offered only where they stay small and quick to form: numeric parameters, at most
EXPAND_MAX_JOINTS joints, every expanded entry within EXPAND_MAX_TERMS terms, and every coefficient of
the factors within COEFFICIENT_RANGE (a float build must hold it).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import cast

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.fields import FracElement, field

from underact.derive.codegen.cost import expression_cost

# Measured with the built-ins, the planar chains and 24 seeded spatial chains: at three joints the single-angle
# form with the exact factors takes 0.3–2.5 s and is the cheapest forward dynamics of nlink 3 (operation cost 233
# against 239 traced); at four joints (nlink 4) it takes 6 s and costs 878 against the recursive kernels' 410.
EXPAND_MAX_JOINTS = 3
EXPAND_MAX_TERMS = 400  # terms of one expanded entry (or of a factor's numerator); beyond it: not offered
COEFFICIENT_RANGE = (1e-30, 1e30)  # a factor's coefficients, well inside float's 1.2e-38 … 3.4e38


@dataclass(frozen=True)
class ExpandedClosedForm:
    """The closed form in single-angle form, with the tip-first LDLᵀ factors of H (sympy, exact).

    H (n, n) [kg·m², kg·m, kg], bias = C q' + G (n, 1) [N·m or N], G (n, 1): the model's own, expanded.
    Factors of P H Pᵀ, P the reversal of the joint order (the tip pivots first, as in
    ``recursive.ldl_solve_tip_first``): lower[i][j] (i > j) the multipliers, pivots[j] = D_j.
    """

    H: sp.Matrix
    bias: sp.Matrix
    G: sp.Matrix
    lower: list[list[sp.Expr]]
    pivots: list[sp.Expr]


def _terms(e: sp.Expr) -> int:
    return len(sp.Add.make_args(e))


def single_angle(e: sp.Expr) -> sp.Expr | None:
    """``e`` with every trigonometric function of a sum or multiple of angles expanded (cos(θ1 + θ2) →
    cos θ1 cos θ2 − sin θ1 sin θ2, cos 2θ → 2 cos² θ − 1) and multiplied out; None past EXPAND_MAX_TERMS."""
    if _terms(e) > EXPAND_MAX_TERMS:
        return None
    out = sp.expand(sp.expand_trig(e))
    return out if _terms(out) <= EXPAND_MAX_TERMS else None


def compact(e: sp.Expr) -> sp.Expr:
    """The cheapest in C (:func:`expression_cost`) of ``e`` multiplied out, in Horner form, and with common
    factors pulled out (−2 k s θ1' θ2' − k s θ2'² → −k θ2' (2 θ1' + θ2') s); on a tie the first."""
    forms = [e, sp.factor_terms(e)]
    with contextlib.suppress(sp.PolynomialError):  # not a polynomial (a friction's sign(q')): the other forms
        forms.append(sp.horner(e))
    return min(forms, key=expression_cost)


def _matrix(M: sp.Matrix) -> sp.Matrix | None:
    entries = [single_angle(e) for e in M]
    if any(e is None for e in entries):
        return None
    return sp.Matrix(M.rows, M.cols, [compact(e) for e in entries])


def _expression(e: FracElement, back: dict[sp.Symbol, sp.Expr]) -> sp.Expr | None:
    """A factor's entry for code: a polynomial in the sines and cosines with rational coefficients, or a ratio of
    two scaled so that the denominator's largest coefficient is ±1 (the field keeps integer-sized coefficients
    that can pass 1e50), each in its cheapest form (:func:`compact`); None if a coefficient is outside
    COEFFICIENT_RANGE (it would overflow or vanish in float)."""
    scale = max(abs(c) for c in e.denom.coeffs())
    numerator, denominator = e.numer.quo_ground(scale), e.denom.quo_ground(scale)
    coefficients = [abs(float(c)) for c in (*numerator.coeffs(), *denominator.coeffs()) if c]
    low, high = COEFFICIENT_RANGE
    if any(not low <= c <= high for c in coefficients):
        return None
    if denominator.is_ground:
        return compact(sp.expand(numerator.as_expr().xreplace(back) / denominator.as_expr()))
    return compact(numerator.as_expr().xreplace(back)) / compact(denominator.as_expr().xreplace(back))


def tip_first_factors(H: sp.Matrix) -> tuple[list[list[sp.Expr]], list[sp.Expr]] | None:
    """Exact L D Lᵀ of P H Pᵀ (P the joint order reversed): (lower, D) as in :class:`ExpandedClosedForm`.

    Formed in the field of rational functions over QQ in H's sines, cosines and other symbols (each a generator:
    the arithmetic cancels common factors as it goes, far faster than ``sympy.cancel`` on expressions); None if H
    has a coefficient outside QQ, an entry passes the term budget or a coefficient leaves COEFFICIENT_RANGE."""
    n = H.rows
    atoms = sorted(set().union(*(e.atoms(sp.sin, sp.cos) | e.free_symbols for e in H)), key=sp.default_sort_key)
    generators = [sp.Dummy(f"g{k}") for k in range(len(atoms))]
    back = dict(zip(generators, atoms))
    if not generators:
        return None  # a constant H: the traced solve folds it already
    K, *_ = field(generators, QQ)
    order = list(reversed(range(n)))
    try:
        P = [[K.from_expr(H[i, j].xreplace(dict(zip(atoms, generators)))) for j in order] for i in order]
    except (ValueError, sp.CoercionFailed):  # a number outside QQ (√2, π): not offered
        return None
    lower: list[list[FracElement]] = [[K.zero] * n for _ in range(n)]
    pivots: list[FracElement] = []
    for j in range(n):
        pivots.append(P[j][j] - sum((lower[j][k] ** 2 * pivots[k] for k in range(j)), K.zero))
        for i in range(j + 1, n):
            lower[i][j] = (P[i][j] - sum((lower[i][k] * lower[j][k] * pivots[k] for k in range(j)), K.zero)) / pivots[j]
    entries = pivots + [lower[i][j] for i in range(n) for j in range(i)]
    if any(len(e.numer.terms()) > EXPAND_MAX_TERMS for e in entries):
        return None
    exact_pivots = [_expression(d, back) for d in pivots]
    exact_lower = [[_expression(lower[i][j], back) if i > j else sp.S.Zero for j in range(n)] for i in range(n)]
    if any(d is None for d in exact_pivots) or any(e is None for row in exact_lower for e in row):
        return None
    return cast(list[list[sp.Expr]], exact_lower), cast(list[sp.Expr], exact_pivots)


def expand_closed_form(H: sp.Matrix, C: sp.Matrix, G: sp.Matrix, qd: sp.Matrix) -> ExpandedClosedForm | None:
    """The single-angle closed form and H's exact tip-first factors, from H, C, G with numeric parameters
    (exact rationals) and the velocity column qd (n, 1); None where it would not stay small (see module)."""
    if H.rows > EXPAND_MAX_JOINTS:
        return None
    H_single, G_single = _matrix(H), _matrix(G)
    bias = _matrix(C * qd + G)
    if H_single is None or G_single is None or bias is None:
        return None
    factors = tip_first_factors(H_single)
    if factors is None:
        return None
    return ExpandedClosedForm(H_single, bias, G_single, *factors)
