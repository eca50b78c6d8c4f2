"""What a generated kernel costs per call, estimated from its CasADi instructions (ranks candidates)."""

from __future__ import annotations

import casadi as ca
import sympy as sp

from underact.derive.codegen.casadi_bridge import to_casadi

# Relative cost of one CasADi operation, in additions: a libm call (sin, cos, …) costs about as much
# as twenty arithmetic operations on a desktop core and more on a Cortex-M4F; a division or a square
# root about four. Inputs, outputs and constants are free. Only the ranking of candidates uses these.
_LIBM_OPS = frozenset(
    getattr(ca, f"OP_{name}")
    for name in ("SIN", "COS", "TAN", "EXP", "LOG", "POW", "CONSTPOW", "ASIN", "ACOS", "ATAN", "ATAN2", "TANH")
)
_SLOW_OPS = frozenset((ca.OP_DIV, ca.OP_SQRT))
_FREE_OPS = frozenset((ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST))


def operation_cost(f: ca.Function) -> int:
    """Estimated cost of one call of SX Function ``f``, in additions (libm call 20, division 4, other 1)."""
    total = 0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        total += 0 if op in _FREE_OPS else 20 if op in _LIBM_OPS else 4 if op in _SLOW_OPS else 1
    return total


def expression_cost(e: sp.Expr) -> int:
    """:func:`operation_cost` of the sympy expression ``e`` translated as CasADi would emit it (its free symbols
    inputs, its numbers constants)."""
    symbols = sorted(e.free_symbols, key=str)
    x = ca.SX.sym("x", len(symbols))
    return operation_cost(ca.Function("cost", [x], to_casadi([e], {s: x[i] for i, s in enumerate(symbols)})))
