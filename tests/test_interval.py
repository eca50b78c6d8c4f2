"""Interval arithmetic (verify/properties/interval.py): its enclosures contain every value they claim to, and so do
the derivative enclosures of its automatic differentiation (the sliding-mode certificate's mean-value form)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from helpers import SEED
from underact.verify.properties.interval import Interval, enclose, enclose_gradient

x, y, d = sp.symbols("x y d")
EXPRESSIONS = [
    sp.sin(x) * y**2 / (3 + sp.cos(x * y)),
    (1 + d) * sp.cos(x + y) ** 3 - d**2 * sp.sin(2 * x) + sp.sqrt(2 + sp.sin(y)),
    (x * y - d) / (4 + x**2) ** 2 + 1 / sp.sqrt(5 + sp.cos(d * x)),
]


@pytest.mark.parametrize("expr", EXPRESSIONS, ids=["ratio", "powers", "roots"])
def test_value_and_gradient_enclosures_contain_every_sampled_value(expr: sp.Expr) -> None:
    rng = np.random.default_rng(SEED)
    variables = [x, y, d]
    f = sp.lambdify(variables, expr, "numpy")
    grads = [sp.lambdify(variables, sp.diff(expr, z), "numpy") for z in variables]
    for _ in range(40):
        centre = rng.uniform(-2, 2, 3)
        half = rng.uniform(1e-3, 0.7, 3)
        box = {z: Interval(float(c - h), float(c + h)) for z, c, h in zip(variables, centre, half)}
        value = enclose(expr, box)
        gradient = enclose_gradient(expr, box, variables)
        points = centre + half * rng.uniform(-1, 1, (500, 3))
        cols = [points[:, k] for k in range(3)]
        got = np.broadcast_to(f(*cols), (500,))
        assert np.all((value.lo <= got) & (got <= value.hi))
        for k, (g, iv) in enumerate(zip(grads, gradient)):
            want = np.broadcast_to(np.asarray(g(*cols), float), (500,))
            if iv is None:  # said to be exactly 0
                assert np.all(want == 0), variables[k]
            else:
                assert np.all((iv.lo <= want) & (want <= iv.hi)), (variables[k], iv, want.min(), want.max())


def test_a_variable_the_expression_lacks_has_no_derivative_and_batches_work() -> None:
    box = {
        x: Interval(np.array([0.0, 1.0]), np.array([0.5, 1.5])),
        y: Interval(np.array([1.0, 1.0]), np.array([2.0, 2.0])),
    }
    gx, gy, gd = enclose_gradient(x**2 * y, box, [x, y, d])
    assert gd is None and gx is not None and gy is not None
    assert np.all(gx.lo <= np.array([0.0, 2.0])) and np.all(gx.hi >= np.array([2.0, 6.0]))  # 2xy over each box
