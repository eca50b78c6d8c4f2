"""sympy -> CasADi SX, keeping the expression graph shared.

The translation walks the sympy DAG once with a memo keyed by node, so a sub-expression
used many times becomes one SX node (CasADi's generated code then computes it once). No
string round-trip: structure, exact constants (as doubles) and sharing are preserved.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import casadi as ca
import sympy as sp

from underact.derive.errors import CodegenError


class NotTranslatable(CodegenError, ValueError):
    """A sympy construct without a CasADi counterpart here."""


_UNARY = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.atan: ca.atan,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


def to_casadi(exprs: Sequence[sp.Expr], symbols: Mapping[sp.Symbol, ca.SX]) -> list[ca.SX]:
    """Translate ``exprs``; every free symbol must be in ``symbols``."""
    memo: dict[sp.Basic, ca.SX] = {}

    def tr(e: sp.Basic) -> ca.SX:
        hit = memo.get(e)
        if hit is not None:
            return hit
        out = _node(e, tr, symbols)
        memo[e] = out
        return out

    return [tr(sp.sympify(e)) for e in exprs]


def to_casadi_matrix(M: sp.Matrix, symbols: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    """``M`` (rows, cols) as an SX matrix of the same shape (sympy is row-major, CasADi column-major)."""
    flat = to_casadi(list(M), symbols)
    rows, cols = M.shape
    out = ca.SX(rows, cols)
    for i in range(rows):
        for j in range(cols):
            out[i, j] = flat[i * cols + j]
    return out


def _pow(base: ca.SX, exp: sp.Expr) -> ca.SX:
    if exp.is_Integer:
        k = int(exp)
        if k == 0:
            return ca.SX(1.0)
        if k == 1:
            return base
        if k == 2:
            return base * base  # CasADi prints casadi_sq(x)
        if k == -1:
            return 1.0 / base
        if 2 < k <= 4:
            r = base
            for _ in range(k - 1):
                r = r * base
            return r
        return ca.constpow(base, float(k))
    if exp == sp.S.Half:
        return ca.sqrt(base)
    if exp == -sp.S.Half:
        return 1.0 / ca.sqrt(base)
    if exp.is_Rational and exp.q == 2 and exp.p > 0:  # x^(k/2) = x^floor * sqrt(x)
        return _pow(base, sp.Integer(exp.p // 2)) * ca.sqrt(base)
    if exp.is_number:
        return ca.constpow(base, float(exp))
    raise NotTranslatable(f"power with symbolic exponent {exp}")


def _representable(c: sp.Rational) -> bool:
    """Whether the rational c is a double well inside the normal range (so that rounding it loses nothing)."""
    magnitude = abs(c)
    return bool(sp.Rational(1, 10**150) < magnitude < 10**150)


def _product(e: sp.Mul, tr: Callable[[sp.Basic], ca.SX]) -> ca.SX:
    coeff, rest = e.as_coeff_Mul()
    factors = list(rest.args) if rest.is_Mul else [rest]
    sums = [f for f in factors if f.is_Add]
    if coeff.is_Rational and coeff != 0 and not _representable(coeff) and sums:
        # c·(Σ a_i t_i)·… with c outside the double range and huge a_i (exact rational data
        # from a file): distribute c exactly into the sum, so that no factor rounds to 0 or inf
        first = sums[0]
        others = [f for f in factors if f is not first]
        return tr(sp.Mul(sp.Add(*[coeff * term for term in first.args]), *others))
    # keep a leading −1 as negation, and divisions as divisions
    num, den = [], []
    for a in e.args:
        if a.is_Pow and a.exp.is_Integer and a.exp < 0:
            den.append(_pow(tr(a.base), -a.exp))
        else:
            num.append(tr(a))
    acc = num[0] if num else ca.SX(1.0)
    for a in num[1:]:
        acc = acc * a
    for d in den:
        acc = acc / d
    return acc


def _logical(e: sp.Basic, tr: Callable[[sp.Basic], ca.SX]) -> ca.SX | None:
    """Piecewise, ITE, true/false, relations and And/Or/Not as CasADi's if_else and logic (None: none of them)."""
    if isinstance(e, sp.Piecewise):
        out: ca.SX | None = None
        for expr, cond in reversed(e.args):
            val = tr(expr)
            out = val if (cond is sp.true or out is None) else ca.if_else(tr(cond), val, out)
        if out is None:
            raise NotTranslatable(f"empty Piecewise {e}")
        return out
    if isinstance(e, sp.logic.boolalg.ITE):
        return ca.if_else(tr(e.args[0]), tr(e.args[1]), tr(e.args[2]))
    if e is sp.true or e is sp.false:
        return ca.SX(1.0 if e is sp.true else 0.0)
    if isinstance(e, sp.core.relational.Relational):
        a, b = tr(e.lhs), tr(e.rhs)
        ops = {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}
        if e.rel_op in ops:
            return ops[e.rel_op]
    if isinstance(e, (sp.And, sp.Or, sp.Not)):
        args = [tr(a) for a in e.args]
        if isinstance(e, sp.Not):
            return ca.logic_not(args[0])
        acc = args[0]
        for a in args[1:]:
            acc = ca.logic_and(acc, a) if isinstance(e, sp.And) else ca.logic_or(acc, a)
        return acc
    return None


def _node(e: sp.Basic, tr: Callable[[sp.Basic], ca.SX], symbols: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    if e.is_Symbol:
        if e not in symbols:
            raise NotTranslatable(f"symbol {e} has no CasADi counterpart")
        return symbols[e]  # type: ignore[index]
    if (
        e.is_Number
        or e is sp.pi
        or e is sp.E
        or (e.is_number and not e.free_symbols and not isinstance(e, sp.Piecewise))
    ):
        return ca.SX(float(e))
    if e.is_Add:
        acc = tr(e.args[0])
        for a in e.args[1:]:
            acc = acc + tr(a)
        return acc
    if e.is_Mul:
        return _product(e, tr)
    if e.is_Pow:
        return _pow(tr(e.base), e.exp)
    for f, g in _UNARY.items():
        if isinstance(e, f):
            return g(tr(e.args[0]))
    if isinstance(e, sp.atan2):
        return ca.atan2(tr(e.args[0]), tr(e.args[1]))
    if isinstance(e, sp.Max):
        acc = tr(e.args[0])
        for a in e.args[1:]:
            acc = ca.fmax(acc, tr(a))
        return acc
    if isinstance(e, sp.Min):
        acc = tr(e.args[0])
        for a in e.args[1:]:
            acc = ca.fmin(acc, tr(a))
        return acc
    logical = _logical(e, tr)
    if logical is not None:
        return logical
    raise NotTranslatable(f"no CasADi rule for {type(e).__name__}: {e}")


class _Unsimplified:
    """A block in which CasADi forms expressions as written (no on-the-fly simplification)."""

    def __enter__(self) -> None:
        self.before = ca.GlobalOptions.getSimplificationOnTheFly()
        ca.GlobalOptions.setSimplificationOnTheFly(False)

    def __exit__(self, *exc: object) -> None:
        ca.GlobalOptions.setSimplificationOnTheFly(self.before)


def times_reciprocal(z: ca.SX, r: ca.SX) -> ca.SX:
    """z · r elementwise (z any shape, r = 1 / d a scalar), kept a multiplication.

    CasADi's on-the-fly simplification rewrites z · (1/d) into z / d (``SXElem::binary``: OP_MUL with an OP_INV
    operand), so a reciprocal formed once as ``1 / d`` becomes a division at every use again (an LDLᵀ solve of a
    dense n × n H: n(n+1)/2 divisions instead of n; a division costs 4–20 multiplications, 14 cycles on a
    Cortex-M4F). Here each product is formed without that rewrite; a zero or unit entry of z still folds, and so
    does d · (1/d), the one cancellation z / d would have had. Keep the result through :func:`shared`, which does
    not re-simplify."""
    if r.is_constant() or not r.is_op(ca.OP_INV):  # a number (folds) or no reciprocal node: nothing to keep
        return z * r
    out = ca.SX(z.shape[0], z.shape[1])
    for i in range(z.shape[0]):
        for j in range(z.shape[1]):
            e = z[i, j]
            if e.is_zero():
                continue
            if e.is_one():
                out[i, j] = r
                continue
            if ca.is_equal(e, r.dep(0), 1):  # d · (1/d) = 1, as d / d would simplify
                out[i, j] = 1
                continue
            with _Unsimplified():
                out[i, j] = e * r
    return out


def shared(expr: ca.SX) -> ca.SX:
    """``ca.cse(expr)`` — each repeated sub-expression once — without CasADi re-simplifying the rebuilt graph
    (which would turn :func:`times_reciprocal`'s products back into divisions). The expressions were simplified
    as they were formed; the elimination only merges equal nodes."""
    with _Unsimplified():
        return ca.cse(expr)
