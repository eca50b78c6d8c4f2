"""Fast numeric evaluation of a derived model (lambdified once): H(q), bias terms, forward dynamics.

Used by simulation and by python-control wrappers; the independent numpy reference that
validates generated C lives in ``verify`` and does not use this.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TypeAlias

import numpy as np
import sympy as sp

from underact.derive.model import DerivedModel, Model, RecursiveModel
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


_FLOAT_RANGE = 10**300


def float_safe(e: sp.Expr) -> sp.Expr:
    """``e`` with no integer beyond a double's range: exact rotations of spatial chains and trees give
    rational coefficients whose sympy form can be a tiny rational times a sum of integers above 1e308
    (``c·(a·q + b)``), which overflow as Python floats; distributing the products makes each
    coefficient the exact, moderate number it is."""
    huge = any(abs(a.p) > _FLOAT_RANGE or a.q > _FLOAT_RANGE for a in e.atoms(sp.Rational))
    return sp.expand_mul(e) if huge else e


def scalar_function(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., list[float]]:
    """Lambdify ``exprs`` for scalar float arguments (math module: fast per call)."""
    f = sp.lambdify(list(args), [float_safe(sp.sympify(e)) for e in exprs], modules=MATH_MODULES, cse=True)
    return f  # type: ignore[no-any-return]


class PlantFunctions:
    """Numeric H(q), n(q, q') = C q' + G + F and q'' = H⁻¹(B u − n) at one parameter set.

    State x = (q, q'), shape (2n,); input u, shape (m,).

    Coulomb friction F_c,i = c_i sign(q'_i) is kept apart (``coulomb``, shape (n,)) so that
    a simulation can treat it as the set-valued law it is: a joint at rest whose holding
    force λ_i stays within ±c_i sticks (``stuck``: q''_i = 0), one that moves or breaks
    away slips with c_i sign(q'_i) (in a simulation: with a slip direction held until q'_i = 0).
    """

    def __init__(self, model: DerivedModel, parameter_set: str | None = None) -> None:
        self.model = model
        values = {k: exact(v) for k, v in model.parameter_values(parameter_set).items()}
        self.n, self.m = model.n, model.m
        x = list(model.coordinates) + list(model.velocities)
        H = model.H.xreplace(values)
        F = model.F.xreplace(values)
        self.coulomb = np.array(
            [float(F[i].coeff(sp.sign(model.velocities[i]))) for i in range(self.n)], dtype=float
        )  # [N·m] or [N]
        smooth = F.replace(sp.sign, lambda _a: sp.Integer(0))
        bias = (model.C * sp.Matrix(model.velocities) + model.G + smooth).xreplace(values)
        self._H = scalar_function(model.coordinates, list(H))
        self._bias = scalar_function(x, list(bias))
        self.B = np.array(model.B.tolist(), dtype=float)

    def mass_matrix(self, q: Vector) -> np.ndarray:
        return np.array(self._H(*q), dtype=float).reshape(self.n, self.n)

    def bias(self, x: Vector) -> np.ndarray:
        """C q' + G + viscous friction + Coulomb friction at the velocities' signs, shape (n,)."""
        xa = np.asarray(x, dtype=float)
        return np.array(self._bias(*xa), dtype=float) + self.coulomb * np.sign(xa[self.n :])

    def _coulomb(self, x: np.ndarray, direction: Mapping[int, float] | None) -> np.ndarray:
        """Coulomb forces c_i sign(q'_i), or c_i direction[i] where a slip direction is given."""
        signs = np.sign(x[self.n :])
        for i, d in (direction or {}).items():
            signs[i] = d
        return self.coulomb * signs

    def holding_forces(
        self, x: Vector, u: Vector, locked: frozenset[int], direction: Mapping[int, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q'', λ): accelerations with the ``locked`` joints held at rest, and the force λ_i that holds each.

        Joints outside ``locked`` slip with Coulomb force c_i sign(q'_i) (or c_i direction[i]).
        λ has one entry per locked joint in increasing order: the friction a stuck joint needs.
        """
        n = self.n
        xa = np.asarray(x, dtype=float)
        rhs = self.B @ np.asarray(u, dtype=float) - np.array(self._bias(*xa), dtype=float)
        S = sorted(locked)
        free = [i for i in range(n) if i not in locked]
        rhs_free = rhs[free] - self._coulomb(xa, direction)[free]
        H = self.mass_matrix(xa[:n])
        qdd = np.zeros(n)
        if free:
            qdd[free] = np.linalg.solve(H[np.ix_(free, free)], rhs_free)
        lam = rhs[S] - H[np.ix_(S, free)] @ qdd[free] if S else np.zeros(0)
        return qdd, lam

    def accelerations(
        self,
        x: Vector,
        u: Vector,
        stuck: frozenset[int] = frozenset(),
        direction: Mapping[int, float] | None = None,
    ) -> np.ndarray:
        """q'' (n,). stuck: joints held by static friction (q'' = 0); direction: the slip direction
        of Coulomb joints, held over an integration segment so that the right-hand side is smooth
        while the solver locates q'_i = 0 (default: the sign of q'_i)."""
        xa = np.asarray(x, dtype=float)
        if not stuck:
            return np.linalg.solve(
                self.mass_matrix(xa[: self.n]),
                self.B @ np.asarray(u, dtype=float)
                - np.array(self._bias(*xa), dtype=float)
                - self._coulomb(xa, direction),
            )
        qdd, _ = self.holding_forces(xa, u, stuck, direction)
        return qdd

    def xdot(
        self,
        x: Vector,
        u: Vector,
        stuck: frozenset[int] = frozenset(),
        direction: Mapping[int, float] | None = None,
    ) -> np.ndarray:
        """x' = (q', q'') for x = (q, q'); stuck joints have q'' = 0 (and q' = 0)."""
        xa = np.asarray(x, dtype=float)
        return np.concatenate([xa[self.n :], self.accelerations(xa, u, stuck, direction)])


def linearization(
    model: Model, q_eq: Sequence[float], parameter_set: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, u_eq) of x' = f(x, u) at the rest point (q_eq, 0) holding u_eq = g1(q_eq).

    A = [[0, I], [−H⁻¹ ∂G/∂q, −H⁻¹ ∂F_viscous/∂q']], B = [[0], [H⁻¹ B]] (C q' is quadratic
    in q' and drops out; Coulomb friction is left out at rest). Requires g2(q_eq) = 0.
    A model without its closed form is linearized by algorithmic differentiation of its
    traced recursive dynamics (:class:`underact.derive.traced.TracedDynamics`).
    """
    if isinstance(model, RecursiveModel):
        from underact.derive.traced import TracedDynamics

        return TracedDynamics(model, parameter_set).linearization(q_eq)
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


def gravity_at(model: Model, q: Sequence[float]) -> np.ndarray:
    """G(q), shape (n,), at the model's active parameters (closed form, or the traced RNEA)."""
    if isinstance(model, RecursiveModel):
        from underact.derive.traced import TracedDynamics

        return TracedDynamics(model).gravity(q)
    return np.array(
        model.G.xreplace({k: sp.Float(v) for k, v in model.parameter_values().items()})
        .xreplace(dict(zip(model.coordinates, q)))
        .evalf()
        .tolist(),
        float,
    ).ravel()


def mass_matrix_at(model: Model, q: Sequence[float], parameter_set: str | None = None) -> np.ndarray:
    """H(q), (n, n), at the model's active (or the given) parameter set: its closed form, or the traced CRBA."""
    if isinstance(model, RecursiveModel):
        from underact.derive.traced import TracedDynamics

        return TracedDynamics(model, parameter_set).mass_matrix(q)
    return PlantFunctions(model, parameter_set).mass_matrix(q)


def wrap_angle(a: float) -> float:
    """a mapped to (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))
