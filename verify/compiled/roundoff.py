"""Running error bounds: how far rounding can move a generated kernel's outputs, sample by sample.

The C that CasADi writes for an SX function performs its instructions one by one, each a
single IEEE operation in the build's precision (``casadi_real``): an addition, a product, a
call to libm. Wilkinson's running error analysis (Higham, *Accuracy and Stability of
Numerical Algorithms*, 2nd ed., §3.3) follows that very sequence: every value v carries a
bound e on |v̂ − v|, the distance between what the kernel computes and the exact value,

    v = a ± b   e = e_a + e_b + u|v|
    v = a · b   e = |a| e_b + |b| e_a + e_a e_b + u|v|
    v = a / b   e = (e_a + |v| e_b) / (|b| − e_b) + u|v|          (∞ when e_b ≥ |b|)
    v = f(a)    e = max |f'| over [a − e_a, a + e_a] · e_a + LIBM_ULPS · 2u|v|

with u the unit roundoff of the precision (2⁻⁵³ double, 2⁻²⁴ float) and libm charged
LIBM_ULPS units in the last place. Constants are charged their rounding to the precision.
A discontinuous operation (sign, a comparison, fmin of two close values is continuous and
costs max(e_a, e_b)) whose argument lies within its own bound of the switch is charged
the whole jump. The bound is evaluated on the double values of the inputs, so it holds to
first order in u; it is ∞ where the first-order analysis does not apply (a divisor or a
logarithm's argument that its error may reach). It does not depend on the sample: the
check ``|kernel − reference| ≤ bound`` is the same claim at every state, so adding samples
can only find a violation, never move a tolerance.

The numpy reference that the kernels are compared with computes in a wider precision (long
double) and is charged its own rounding apart (underact.verify.compiled.validate).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from underact.derive.errors import UnderactError

# libm accuracy charged per call: glibc's double and float routines are within 1 ulp,
# newlib's and picolibc's within 2; 1 ulp ≤ 2u|v|
LIBM_ULPS = 2
CHUNK = 8192  # samples evaluated at once: bounds the work arrays to CHUNK × sz_w doubles


class Precision(enum.StrEnum):
    """The ``casadi_real`` of a build."""

    DOUBLE = "double"
    FLOAT = "float"

    @property
    def unit_roundoff(self) -> float:
        return 2.0**-53 if self is Precision.DOUBLE else 2.0**-24


class UnboundedOperation(UnderactError):
    """A kernel uses an operation that the running error analysis has no rule for."""


@dataclass(frozen=True)
class _Instruction:
    op: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    constant: float


@cache
def _program(f: ca.Function) -> tuple[tuple[_Instruction, ...], int, tuple[int, ...], tuple[int, ...]]:
    """An SX Function's instruction list (an MX one expanded), its work size, its inputs' and outputs' offsets."""
    if f.is_a("MXFunction"):
        # a kernel that calls others (the RK4 step calls the forward dynamics): the same
        # floating-point operations in the same order, inlined
        f = f.expand()
    if not f.is_a("SXFunction"):
        raise UnboundedOperation(f"{f.name()} is not an SX function: no instruction list to bound")
    prog = []
    width = 1
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = tuple(int(i) for i in f.instruction_input(k))
        outs = tuple(int(o) for o in f.instruction_output(k))
        const = float(f.instruction_constant(k)) if op == ca.OP_CONST else 0.0
        prog.append(_Instruction(op, ins, outs, const))
        if op != ca.OP_OUTPUT and outs:
            width = max(width, outs[0] + 1)
        if op not in (ca.OP_INPUT, ca.OP_CONST) and ins:
            width = max(width, max(ins) + 1)
    in_off = tuple(int(v) for v in np.cumsum([0] + [f.nnz_in(i) for i in range(f.n_in())]))
    out_off = tuple(int(v) for v in np.cumsum([0] + [f.nnz_out(i) for i in range(f.n_out())]))
    return tuple(prog), width, in_off, out_off


def _representable(c: float, precision: Precision) -> bool:
    if precision is Precision.FLOAT:
        return bool(np.float32(c) == c) and abs(c) <= 2.0**24 and float(c).is_integer()
    return float(c).is_integer() and abs(c) <= 2.0**53


def running_bound(f: ca.Function, X: np.ndarray, precision: Precision | str) -> np.ndarray:
    """Bounds on |kernel − exact| for every output nonzero at every sample.

    f: the SX Function the C was generated from; X: (N, Σ nnz_in) inputs, the nonzeros of
    the inputs side by side as the batch harness passes them; returns (N, Σ nnz_out) bounds
    in the outputs' units, ∞ where none can be given.
    """
    p = Precision(precision)
    X = np.asarray(X, dtype=np.float64)
    prog, width, in_off, out_off = _program(f)
    if X.ndim != 2 or X.shape[1] != in_off[-1]:
        raise ValueError(f"{f.name()}: inputs of shape (N, {in_off[-1]}) expected, got {X.shape}")
    n_out = out_off[-1]
    out = np.zeros((X.shape[0], n_out))
    for lo in range(0, X.shape[0], CHUNK):
        out[lo : lo + CHUNK] = _evaluate(prog, width, in_off, out_off, n_out, X[lo : lo + CHUNK], p)
    return out


def _evaluate(
    prog: tuple[_Instruction, ...],
    width: int,
    in_off: tuple[int, ...],
    out_off: tuple[int, ...],
    n_out: int,
    X: np.ndarray,
    p: Precision,
) -> np.ndarray:
    u = p.unit_roundoff
    lib = LIBM_ULPS * 2 * u
    N = X.shape[0]
    val = [np.zeros(N)] * width
    err = [np.zeros(N)] * width
    res = np.zeros((N, n_out))
    with np.errstate(all="ignore"):
        for ins in prog:
            op, i = ins.op, ins.inputs
            if op == ca.OP_INPUT:
                val[ins.outputs[0]] = X[:, in_off[i[0]] + i[1]]
                err[ins.outputs[0]] = np.zeros(N)
                continue
            if op == ca.OP_OUTPUT:
                res[:, out_off[ins.outputs[0]] + ins.outputs[1]] = err[i[0]]
                continue
            if op == ca.OP_CONST:
                c = ins.constant
                val[ins.outputs[0]] = np.full(N, c)
                err[ins.outputs[0]] = np.zeros(N) if _representable(c, p) else np.full(N, u * abs(c))
                continue
            a, ea = val[i[0]], err[i[0]]
            b, eb = (val[i[1]], err[i[1]]) if len(i) > 1 else (a, ea)
            rule = _RULES.get(op)
            if rule is None:
                raise UnboundedOperation(f"no rounding rule for CasADi operation {op} ({_op_name(op)})")
            v, e = rule(a, ea, b, eb, u, lib)
            e = np.where(np.isnan(e), np.inf, e)
            val[ins.outputs[0]], err[ins.outputs[0]] = v, e
    return res


def _op_name(op: int) -> str:
    names = [k for k in dir(ca) if k.startswith("OP_") and getattr(ca, k) == op]
    return names[0] if names else "unknown"


Rule = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]


def _switch(dist: np.ndarray, e: np.ndarray, jump: float | np.ndarray) -> np.ndarray:
    """Error of a quantity that jumps by ``jump`` where its argument crosses a switch ``dist`` away."""
    return np.where(np.abs(dist) > e, 0.0, jump)


def _div(a: np.ndarray, ea: np.ndarray, b: np.ndarray, eb: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    v = a / b
    margin = np.abs(b) - eb
    e = np.where(margin > 0, (ea + np.abs(v) * eb) / margin, np.inf) + u * np.abs(v)
    return v, e


def _sqrt(a: np.ndarray, ea: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.sqrt(a)
    # |√x − √y| ≤ min(|x − y| / √y, √|x − y|); sqrt is correctly rounded
    e = np.minimum(np.where(v > 0, ea / v, np.inf), np.sqrt(ea)) + u * v
    return v, e


def _smooth(f: Callable[[np.ndarray], np.ndarray], slope: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Rule:
    """f(a) with |f'| ≤ slope(a, e_a) on [a − e_a, a + e_a], from libm."""

    def rule(
        a: np.ndarray, ea: np.ndarray, b: np.ndarray, eb: np.ndarray, u: float, lib: float
    ) -> tuple[np.ndarray, np.ndarray]:
        v = f(a)
        return v, slope(a, ea) * ea + lib * np.abs(v)

    return rule


def _arc_slope(a: np.ndarray, ea: np.ndarray) -> np.ndarray:
    """max 1/√(1 − x²) on the interval: ∞ if it reaches ±1."""
    top = np.abs(a) + ea
    return np.where(top < 1, 1 / np.sqrt(1 - np.minimum(top, 1) ** 2), np.inf)


def _atan2(
    y: np.ndarray, ey: np.ndarray, x: np.ndarray, ex: np.ndarray, u: float, lib: float
) -> tuple[np.ndarray, np.ndarray]:
    v = np.arctan2(y, x)
    r = np.hypot(x, y)
    reach = ex + ey
    # |∇ atan2| = 1/r; across the branch cut (x < 0, y = 0) it jumps by 2π
    e = np.where(r > reach, reach / np.maximum(r - reach, 1e-300), 2 * math.pi)
    e = np.where((x < ex) & (np.abs(y) <= ey), 2 * math.pi, e)
    return v, e + lib * np.abs(v)


def _constpow(
    a: np.ndarray, ea: np.ndarray, c: np.ndarray, ec: np.ndarray, u: float, lib: float
) -> tuple[np.ndarray, np.ndarray]:
    v = a**c
    reach = np.where(c >= 1, np.abs(a) + ea, np.abs(a) - ea)
    integer = np.equal(np.mod(c, 1), 0)
    ok = (reach > 0) | ((c >= 1) & integer)
    slope = np.where(ok, np.abs(c) * np.abs(reach) ** (c - 1), np.inf)
    e = np.where(ec > 0, np.inf, slope * ea) + lib * np.abs(v)
    return v, e


def _pow(
    a: np.ndarray, ea: np.ndarray, b: np.ndarray, eb: np.ndarray, u: float, lib: float
) -> tuple[np.ndarray, np.ndarray]:
    v = a**b
    lo = a - ea
    ok = lo > 0
    top = a + ea
    slope_a = np.abs(b) * np.maximum(lo ** (b - 1), top ** (b - 1))
    slope_b = np.maximum(np.abs(lo**b * np.log(lo)), np.abs(top**b * np.log(top)))
    e = np.where(ok, slope_a * ea + slope_b * eb, np.inf) + lib * np.abs(v)
    return v, e


def _if_else_zero(
    c: np.ndarray, ec: np.ndarray, x: np.ndarray, ex: np.ndarray, u: float, lib: float
) -> tuple[np.ndarray, np.ndarray]:
    v = np.where(c != 0, x, 0.0)
    return v, np.where(ec > 0, np.abs(x) + ex, np.where(c != 0, ex, 0.0))


def _compare(f: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Rule:
    def rule(
        a: np.ndarray, ea: np.ndarray, b: np.ndarray, eb: np.ndarray, u: float, lib: float
    ) -> tuple[np.ndarray, np.ndarray]:
        return f(a, b).astype(float), _switch(a - b, ea + eb, 1.0)

    return rule


def _logic(f: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Rule:
    def rule(
        a: np.ndarray, ea: np.ndarray, b: np.ndarray, eb: np.ndarray, u: float, lib: float
    ) -> tuple[np.ndarray, np.ndarray]:
        return f(a != 0, b != 0).astype(float), np.where((ea > 0) | (eb > 0), 1.0, 0.0)

    return rule


def _rounded(v: np.ndarray, e: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    return v, e + u * np.abs(v)


_RULES: dict[int, Rule] = {
    ca.OP_ASSIGN: lambda a, ea, b, eb, u, lib: (a, ea),
    ca.OP_ADD: lambda a, ea, b, eb, u, lib: _rounded(a + b, ea + eb, u),
    ca.OP_SUB: lambda a, ea, b, eb, u, lib: _rounded(a - b, ea + eb, u),
    ca.OP_MUL: lambda a, ea, b, eb, u, lib: _rounded(a * b, np.abs(a) * eb + np.abs(b) * ea + ea * eb, u),
    ca.OP_DIV: lambda a, ea, b, eb, u, lib: _div(a, ea, b, eb, u),
    ca.OP_INV: lambda a, ea, b, eb, u, lib: _div(np.ones_like(a), np.zeros_like(a), a, ea, u),
    ca.OP_NEG: lambda a, ea, b, eb, u, lib: (-a, ea),
    ca.OP_TWICE: lambda a, ea, b, eb, u, lib: (2 * a, 2 * ea),
    ca.OP_SQ: lambda a, ea, b, eb, u, lib: _rounded(a * a, 2 * np.abs(a) * ea + ea * ea, u),
    ca.OP_SQRT: lambda a, ea, b, eb, u, lib: _sqrt(a, ea, u),
    ca.OP_FABS: lambda a, ea, b, eb, u, lib: (np.abs(a), ea),
    ca.OP_FMIN: lambda a, ea, b, eb, u, lib: (np.minimum(a, b), np.maximum(ea, eb)),
    ca.OP_FMAX: lambda a, ea, b, eb, u, lib: (np.maximum(a, b), np.maximum(ea, eb)),
    ca.OP_SIGN: lambda a, ea, b, eb, u, lib: (np.sign(a), _switch(a, ea, 2.0)),
    ca.OP_COPYSIGN: lambda a, ea, b, eb, u, lib: (
        np.copysign(a, b),
        np.where(np.abs(b) > eb, ea, 2 * np.abs(a) + ea),
    ),
    ca.OP_IF_ELSE_ZERO: _if_else_zero,
    ca.OP_LT: _compare(np.less),
    ca.OP_LE: _compare(np.less_equal),
    ca.OP_EQ: _compare(np.equal),
    ca.OP_NE: _compare(np.not_equal),
    ca.OP_NOT: lambda a, ea, b, eb, u, lib: ((a == 0).astype(float), _switch(a, ea, 1.0)),
    ca.OP_AND: _logic(np.logical_and),
    ca.OP_OR: _logic(np.logical_or),
    ca.OP_SIN: _smooth(np.sin, lambda a, e: np.minimum(np.abs(np.cos(a)) + e, 1.0)),
    ca.OP_COS: _smooth(np.cos, lambda a, e: np.minimum(np.abs(np.sin(a)) + e, 1.0)),
    ca.OP_TAN: _smooth(
        np.tan,
        lambda a, e: np.where(np.abs(np.cos(a)) > e, 1 / np.maximum(np.abs(np.cos(a)) - e, 1e-300) ** 2, np.inf),
    ),
    ca.OP_ASIN: _smooth(np.arcsin, _arc_slope),
    ca.OP_ACOS: _smooth(np.arccos, _arc_slope),
    ca.OP_ATAN: _smooth(np.arctan, lambda a, e: 1 / (1 + np.maximum(np.abs(a) - e, 0) ** 2)),
    ca.OP_ATAN2: _atan2,
    ca.OP_EXP: _smooth(np.exp, lambda a, e: np.exp(a + e)),
    ca.OP_LOG: _smooth(np.log, lambda a, e: np.where(a > e, 1 / np.maximum(a - e, 1e-300), np.inf)),
    ca.OP_SINH: _smooth(np.sinh, lambda a, e: np.cosh(np.abs(a) + e)),
    ca.OP_COSH: _smooth(np.cosh, lambda a, e: np.cosh(np.abs(a) + e)),
    ca.OP_TANH: _smooth(np.tanh, lambda a, e: np.ones_like(a)),
    ca.OP_HYPOT: lambda a, ea, b, eb, u, lib: (np.hypot(a, b), ea + eb + lib * np.hypot(a, b)),
    ca.OP_CONSTPOW: _constpow,
    ca.OP_POW: _pow,
}
