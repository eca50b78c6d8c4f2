"""Deciding whether an expression of a model is identically zero, and saying how.

Two methods, reported by name:

- ``exact (canonical trigonometric polynomial)``: the expression is brought into the
  canonical form of :mod:`derive.trigpoly`; zero iff no term remains. The remainder is the
  offending term when it is not zero.
- ``randomized identity test``: for expressions outside that class, evaluation at several
  random points with 50 significant digits; a non-zero expression vanishes at a random point
  with probability zero, and 50 digits put rounding far below any real remainder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp

from underact.derive.trigpoly import NotTrigPolynomial, TrigRing, find_atoms

EXACT = "exact (canonical trigonometric polynomial)"
RANDOMIZED = "randomized identity test (6 points, 50 digits)"


@dataclass
class ZeroTest:
    """Outcome of a zero test. ``remainder`` is the canonical non-zero rest (exact method)."""

    is_zero: bool
    method: str
    remainder: sp.Expr | None = None
    witness: dict[str, float] | None = None  # a point where a randomized test saw a non-zero value


def canonical_ring(exprs: Sequence[sp.Expr], angles: Sequence[sp.Symbol]) -> TrigRing:
    others = sorted(set().union(*[sp.sympify(e).free_symbols for e in exprs]) - set(angles), key=str) if exprs else []
    atoms, consts = find_atoms(exprs, angles, others)
    return TrigRing(tuple(angles), tuple(others), tuple(atoms), tuple(consts))


def zero_tests(exprs: Sequence[sp.Expr], angles: Sequence[sp.Symbol], seed: int = 0) -> list[ZeroTest]:
    """Zero-test every expression of ``exprs`` (sin/cos appear only of ``angles``)."""
    exprs = [sp.sympify(e) for e in exprs]
    try:
        R = canonical_ring(exprs, angles)
        out = []
        for e in exprs:
            t = R.from_sympy(e)
            out.append(ZeroTest(t.is_zero(), EXACT, None if t.is_zero() else t.to_sympy()))
        return out
    except NotTrigPolynomial:
        return [_randomized(e, seed) for e in exprs]


def _randomized(e: sp.Expr, seed: int) -> ZeroTest:
    symbols = sorted(e.free_symbols, key=str)
    rng = np.random.default_rng(seed)
    f = sp.lambdify(symbols, e, "mpmath")
    with mpmath.workdps(50):
        for _ in range(6):
            point = [
                mpmath.mpf(float(v)) + mpmath.mpf(int(rng.integers(1, 10**9))) / 10**18
                for v in rng.uniform(-2, 2, len(symbols))
            ]
            value = f(*point)
            if abs(value) > mpmath.mpf(10) ** -35:
                return ZeroTest(False, RANDOMIZED, None, {str(s): float(p) for s, p in zip(symbols, point)})
    return ZeroTest(True, RANDOMIZED)


def time_derivative(
    expr: sp.Expr,
    coordinates: Sequence[sp.Symbol],
    velocities: Sequence[sp.Symbol],
    accelerations: Sequence[sp.Symbol] = (),
) -> sp.Expr:
    """d/dt of ``expr``(q, q') along a motion: Σ ∂/∂q q' (+ Σ ∂/∂q' q'' if accelerations are given)."""
    out = sum((sp.diff(expr, q) * qd for q, qd in zip(coordinates, velocities)), sp.Integer(0))
    if accelerations:
        out += sum((sp.diff(expr, qd) * qdd for qd, qdd in zip(velocities, accelerations)), sp.Integer(0))
    return out
