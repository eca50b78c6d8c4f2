"""Fast numeric evaluation of a derived model (lambdified once): H(q), bias terms, forward dynamics.

Used by simulation and by python-control wrappers; the independent numpy reference that
validates generated C lives in ``verify`` and does not use this.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeAlias

import numpy as np
import sympy as sp

from underact.derive.model import DerivedModel
from underact.derive.resolve import exact

Vector: TypeAlias = Sequence[float] | np.ndarray
"""A vector of floats: a list, a tuple or a 1-D array."""


def _sign(x: float) -> float:
    return float((x > 0) - (x < 0))


MATH_MODULES: list[object] = [
    {
        "sign": _sign,
        "Abs": abs,
        "Max": max,
        "Min": min,
        "Heaviside": lambda x, h=0.5: 1.0 if x > 0 else (0.0 if x < 0 else h),
    },
    "math",
]


def scalar_function(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., list[float]]:
    """Lambdify ``exprs`` for scalar float arguments (math module: fast per call)."""
    f = sp.lambdify(list(args), list(exprs), modules=MATH_MODULES, cse=True)
    return f  # type: ignore[no-any-return]


class PlantFunctions:
    """Numeric H(q), n(q, q') = C q' + G + F and q'' = H⁻¹(B u − n) at one parameter set.

    State x = (q, q'), shape (2n,); input u, shape (m,).
    """

    def __init__(self, model: DerivedModel, parameter_set: str | None = None) -> None:
        self.model = model
        values = {k: exact(v) for k, v in model.parameter_values(parameter_set).items()}
        self.n, self.m = model.n, model.m
        x = list(model.coordinates) + list(model.velocities)
        H = model.H.xreplace(values)
        bias = (model.C * sp.Matrix(model.velocities) + model.G + model.F).xreplace(values)
        self._H = scalar_function(model.coordinates, list(H))
        self._bias = scalar_function(x, list(bias))
        self.B = np.array(model.B.tolist(), dtype=float)

    def mass_matrix(self, q: Vector) -> np.ndarray:
        return np.array(self._H(*q), dtype=float).reshape(self.n, self.n)

    def bias(self, x: Vector) -> np.ndarray:
        return np.array(self._bias(*x), dtype=float)

    def accelerations(self, x: Vector, u: Vector) -> np.ndarray:
        n = self.n
        return np.linalg.solve(self.mass_matrix(x[:n]), self.B @ np.asarray(u, dtype=float) - self.bias(x))

    def xdot(self, x: Vector, u: Vector) -> np.ndarray:
        """x' = (q', q'') for x = (q, q')."""
        xa = np.asarray(x, dtype=float)
        return np.concatenate([xa[self.n :], self.accelerations(xa, u)])


def linearization(
    model: DerivedModel, q_eq: Sequence[float], parameter_set: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, u_eq) of x' = f(x, u) at the rest point (q_eq, 0) holding u_eq = g1(q_eq).

    A = [[0, I], [−H⁻¹ ∂G/∂q, −H⁻¹ ∂F_viscous/∂q']], B = [[0], [H⁻¹ B]] (C q' is quadratic
    in q' and drops out; Coulomb friction is left out at rest). Requires g2(q_eq) = 0.
    """
    n = model.n
    values = {k: exact(v) for k, v in model.parameter_values(parameter_set).items()}
    point = {q: sp.Float(v, 30) for q, v in zip(model.coordinates, q_eq)}
    point.update(dict.fromkeys(model.velocities, 0))

    def num(M: sp.Matrix) -> np.ndarray:
        return np.array(M.xreplace(values).xreplace(point).evalf(30).tolist(), dtype=float)

    H = num(model.H)
    dG = num(model.G.jacobian(model.coordinates))
    viscous = model.F.replace(sp.sign, lambda x: sp.Integer(0))
    dF = num(viscous.jacobian(model.velocities))
    G = num(model.G).ravel()
    Bm = np.array(model.B.tolist(), dtype=float)
    Hinv = np.linalg.inv(H)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Hinv @ dG, -Hinv @ dF]])
    B = np.vstack([np.zeros((n, Bm.shape[1])), Hinv @ Bm])
    u_eq, *_ = np.linalg.lstsq(Bm, G, rcond=None)
    return A, B, u_eq


def wrap_angle(a: float) -> float:
    """a mapped to (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))
