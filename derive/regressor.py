"""Linear-in-parameters regressor and base (minimal identifiable) parameters.

The equations of motion are polynomial in the parameter symbols. Each distinct parameter
monomial (m2·l1·c2, J1, …) is a column of Y. Columns that are linearly dependent as
functions of (q, q', q'') are merged into base parameters by an exact rational row
reduction of their canonical trigonometric-polynomial coefficients.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix

from underact.derive.model import Regressor
from underact.derive.trigpoly import TrigPoly, TrigRing

TauTerm = tuple[TrigPoly, int | None]
"""One term of τ_i: a TrigPoly times the ring generator at that index (a velocity, an acceleration), or times 1."""


def regressor_from_trigpoly(tau: Sequence[Sequence[TauTerm]], R: TrigRing, param_positions: Sequence[int]) -> Regressor:
    """Split τ_i (TrigPoly, polynomial in parameters) into Y θ and compute base parameters.

    tau: for each of the n rows of H q'' + C q' + G + F, its terms (t, g) meaning t · x_g
    (x_g a generator of R: q''_j, q'_j) or t (g None): the products are formed here as
    shifts of monomial exponents, never as polynomial multiplications.
    param_positions: generator indices of R that are parameters (or atoms made of them).
    """
    columns = _parameter_columns(tau, set(param_positions))
    n = len(tau)

    def monom_expr(m: tuple[int, ...]) -> sp.Expr:
        return R.poly_to_sympy(R.poly.from_dict({m: QQ(1)}))

    order = sorted(columns, key=lambda m: (sum(m), str(monom_expr(m))))
    theta = [monom_expr(m) for m in order]

    basis: dict[tuple, int] = {}
    entries: dict[tuple[int, int], object] = {}
    Y_cols: list[list[sp.Expr]] = []
    for j, m in enumerate(order):
        col_exprs = []
        for i, row in enumerate(columns[m]):
            terms: dict[Any, dict[tuple[int, ...], Any]] = {}
            for (key, rest), c in row.items():
                b = basis.setdefault((i, key, rest), len(basis))
                entries[(b, j)] = c
                terms.setdefault(key, {})[rest] = c
            polys = {k: R.poly.from_dict(v) for k, v in terms.items()}
            col_exprs.append(TrigPoly(R, {k: v for k, v in polys.items() if v}).to_sympy())
        Y_cols.append(col_exprs)
    p = len(order)
    Y = sp.Matrix(n, p, lambda i, j: Y_cols[j][i]) if p else sp.zeros(n, 0)

    if p == 0:
        return Regressor(Y, [], Y, [], "exact")
    if R.has_irrational_constants:
        # irrational constants (cos 0.2, √2) hide linear relations from a rational row reduction
        variables = sorted(Y.free_symbols, key=str)
        Y_num, theta_num = numeric_base(Y, theta, variables)
        return Regressor(Y, theta, Y_num, theta_num, "numeric")
    theta_base, pivots = _rational_base(entries, (len(basis), p), theta)
    return Regressor(Y, theta, Y.extract(list(range(n)), list(pivots)), theta_base, "exact")


def _parameter_columns(tau: Sequence[Sequence[TauTerm]], pset: set[int]) -> dict[tuple[int, ...], list[dict]]:  # type: ignore[type-arg]
    """{parameter monomial: per row {(trig key, rest monomial): coefficient}}, cancelled terms dropped."""
    columns: dict[tuple[int, ...], list[dict]] = {}  # type: ignore[type-arg]
    n = len(tau)
    # each monomial of the coefficient ring splits into its parameter part and the rest
    # (parameters zeroed); memoized: a chain's equations repeat few distinct monomials
    split: dict[tuple[tuple[int, ...], int | None], tuple[tuple[int, ...], tuple[int, ...]]] = {}
    for i, row_terms in enumerate(tau):
        for t, g in row_terms:
            for key, coeff in t.items():
                for monom, c in coeff.items():
                    parts = split.get((monom, g))
                    if parts is None:
                        shifted = monom if g is None else (*monom[:g], monom[g] + 1, *monom[g + 1 :])
                        parts = split[(monom, g)] = (
                            tuple(e if k in pset else 0 for k, e in enumerate(shifted)),
                            tuple(0 if k in pset else e for k, e in enumerate(shifted)),
                        )
                    pm, rest = parts
                    rows = columns.get(pm)
                    if rows is None:
                        rows = columns[pm] = [{} for _ in range(n)]
                    row = rows[i]
                    known = row.get((key, rest))
                    row[(key, rest)] = c if known is None else known + c
    # terms that cancelled between H q'', C q', G and F: drop them, and columns left empty
    for pm in list(columns):
        rows = [{k: c for k, c in row.items() if c} for row in columns[pm]]
        if any(rows):
            columns[pm] = rows
        else:
            del columns[pm]
    return columns


def _rational_base(
    entries: Mapping[tuple[int, int], object], shape: tuple[int, int], theta: Sequence[sp.Expr]
) -> tuple[list[sp.Expr], tuple[int, ...]]:
    """The base parameters (rational combinations of θ) by an exact row reduction of the regressor's
    coefficient matrix (entries {(basis row, column): coefficient}, its shape), and the pivot columns."""
    sparse: dict[int, dict[int, object]] = {}
    for (b, j), c in entries.items():
        sparse.setdefault(b, {})[j] = c
    rref, pivots = DomainMatrix(sparse, shape, QQ).rref()
    rref_d = rref.to_sdm()
    theta_base: list[sp.Expr] = []
    for r, pc in enumerate(pivots):
        row = rref_d.get(r, {})
        combo = theta[pc]
        for c, v in row.items():
            if c != pc:
                combo = combo + sp.Rational(int(v.numerator), int(v.denominator)) * theta[c]
        theta_base.append(combo)
    return theta_base, tuple(pivots)


def numeric_base(
    Y: sp.Matrix, theta: Sequence[sp.Expr], variables: Sequence[sp.Symbol], seed: int = 0
) -> tuple[sp.Matrix, list[sp.Expr]]:
    """Base parameters from a pivoted QR of Y at seeded random points (relations rationalized).

    A relation is kept only if the rationalized coefficients reproduce the dependent column
    to 1e-9 at every sample; otherwise the column counts as independent.
    """
    import numpy as np
    import scipy.linalg

    n, p = Y.shape
    f = sp.lambdify(list(variables), Y, "numpy")
    rng = np.random.default_rng(seed)
    rows = max(40, 2 * p // max(n, 1) + 10)
    samples = np.vstack(
        [np.asarray(f(*rng.uniform(-2, 2, len(variables))), dtype=float).reshape(n, p) for _ in range(rows)]
    )
    _, Rq, piv = scipy.linalg.qr(samples, pivoting=True, mode="economic")
    diag = np.abs(np.diag(Rq))
    rank = int(np.sum(diag > 1e-9 * diag[0])) if diag.size and diag[0] > 0 else 0
    indep = sorted(piv[:rank].tolist())
    coef, *_ = np.linalg.lstsq(samples[:, indep], samples, rcond=None)
    theta_base = []
    for a, j in enumerate(indep):
        combo = theta[j]
        for c in range(p):
            if c not in indep and abs(coef[a, c]) > 1e-9:
                combo = combo + sp.nsimplify(coef[a, c], rational=True, tolerance=1e-10) * theta[c]
        theta_base.append(combo)
    return Y.extract(list(range(n)), indep), theta_base


def regressor_generic(
    tau: sp.Matrix, params: Sequence[sp.Symbol], variables: Sequence[sp.Symbol], seed: int = 0
) -> Regressor:
    """Regressor for models outside the trigonometric-polynomial class (numeric base parameters).

    Columns come from sympy Poly in the parameters; dependence between columns is found by
    :func:`numeric_base`.
    """
    n = tau.shape[0]
    cols: dict[tuple[int, ...], list[sp.Expr]] = {}
    for i in range(n):
        poly = sp.Poly(sp.expand(tau[i]), *params) if params else None
        if poly is None:
            continue
        for monom, coeff in poly.terms():
            cols.setdefault(monom, [sp.Integer(0)] * n)[i] += coeff
    order = sorted(cols, key=lambda m: (sum(m), str(m)))
    theta = [sp.Mul(*[p**e for p, e in zip(params, m)]) for m in order]
    Y = sp.Matrix(n, len(order), lambda i, j: cols[order[j]][i]) if order else sp.zeros(n, 0)
    if not order:
        return Regressor(Y, [], Y, [], "numeric")
    Y_base, theta_base = numeric_base(Y, theta, variables, seed)
    return Regressor(Y, theta, Y_base, theta_base, "numeric")
