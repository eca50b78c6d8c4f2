"""The running error bound of a kernel holds for the kernel's own arithmetic, and catches errors above rounding."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from underact.verify.compiled.roundoff import Precision, UnboundedOperation, running_bound

F32 = np.float32

# float32 versions of the operations, as the C of a float build performs them
_OPS = {
    ca.OP_ASSIGN: lambda a, b: a,
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_NEG: lambda a, b: -a,
    ca.OP_TWICE: lambda a, b: a + a,
    ca.OP_SQ: lambda a, b: a * a,
    ca.OP_SQRT: lambda a, b: np.sqrt(a),
    ca.OP_SIN: lambda a, b: np.sin(a),
    ca.OP_COS: lambda a, b: np.cos(a),
    ca.OP_ATAN2: lambda a, b: np.arctan2(a, b),
    ca.OP_EXP: lambda a, b: np.exp(a),
    ca.OP_INV: lambda a, b: F32(1) / a,
    ca.OP_FMIN: lambda a, b: np.minimum(a, b),
    ca.OP_SIGN: lambda a, b: np.sign(a),
    ca.OP_CONSTPOW: lambda a, b: a**b,
}


def _float32_run(f: ca.Function, X: np.ndarray) -> np.ndarray:
    """Execute f's instruction list in float32, vectorized over the rows of X (what a float kernel computes)."""
    w: dict[int, np.ndarray] = {}
    out = np.zeros((X.shape[0], f.nnz_out(0)), dtype=F32)
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            w[outs[0]] = X[:, ins[1]].astype(F32)
        elif op == ca.OP_OUTPUT:
            out[:, outs[1]] = w[ins[0]]
        elif op == ca.OP_CONST:
            w[outs[0]] = np.full(X.shape[0], F32(f.instruction_constant(k)))
        else:
            b = w[ins[1]] if len(ins) > 1 else w[ins[0]]
            w[outs[0]] = _OPS[op](w[ins[0]], b).astype(F32)
    return out


def _test_function() -> ca.Function:
    x = ca.SX.sym("x", 3)
    cancel = (x[0] + 1000.0) - 1000.0  # catastrophic cancellation: error 1000·u, result small
    trig = ca.sin(3 * x[1]) * ca.cos(x[0] * x[2]) + 0.1 * ca.atan2(x[1], x[2])
    quotient = (x[0] * x[1] - 0.3) / (2.5 + x[2] ** 2)
    switching = ca.sign(x[0] - x[1]) * 0.7 + ca.fmin(x[0], x[2])
    root = ca.sqrt(x[0] ** 2 + x[1] ** 2 + 1e-3) * ca.exp(-x[2])
    return ca.Function("f", [x], [ca.vertcat(cancel, trig, quotient, switching, root, 0 * x[0])])


def test_bound_holds_for_float32_execution(rng: np.random.Generator) -> None:
    f = _test_function()
    X = rng.uniform(-2, 2, (200_000, 3)).astype(F32).astype(np.float64)
    exact = np.array(f(X.T)).T  # double: exact to within 2⁻²⁹ of the float bound
    got = _float32_run(f, X).astype(np.float64)
    bound = running_bound(f, X, Precision.FLOAT)
    err = np.abs(got - exact)
    assert np.all(err <= bound + 1e-15 * np.abs(exact)), float(np.max(err / np.maximum(bound, 1e-300)))
    # and it is a bound, not a wide margin: the worst sample uses a good part of it
    ratio = np.where(bound > 0, err / np.where(bound > 0, bound, 1), 0)
    assert 0.05 <= float(ratio.max()) <= 1.0
    # the identically zero output is exact and bounded by exactly 0
    assert np.all(bound[:, 5] == 0) and np.all(got[:, 5] == 0)


def test_an_error_above_rounding_exceeds_the_bound(rng: np.random.Generator) -> None:
    f = _test_function()
    X = rng.uniform(-2, 2, (20_000, 3)).astype(F32).astype(np.float64)
    exact = np.array(f(X.T)).T
    bound = running_bound(f, X, Precision.FLOAT)
    wrong = exact * (1 + 1e-5)  # a coefficient off by 1e-5: far below "plausible", far above float rounding
    assert np.mean(np.abs(wrong - exact)[:, 1] > bound[:, 1]) > 0.9


def test_bound_does_not_depend_on_the_sample(rng: np.random.Generator) -> None:
    f = _test_function()
    X = rng.uniform(-2, 2, (30_000, 3))
    whole = running_bound(f, X, Precision.DOUBLE)
    part = running_bound(f, X[:5000], Precision.DOUBLE)
    assert np.array_equal(whole[:5000], part)


def test_unknown_operation_is_a_clear_error() -> None:
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [ca.erf(x)])
    with pytest.raises(UnboundedOperation, match="OP_ERF"):
        running_bound(f, np.zeros((3, 1)), Precision.DOUBLE)
