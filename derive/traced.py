"""A chain's dynamics as numbers without its closed form: the recursive algorithms, traced once in CasADi.

What a :class:`~underact.derive.model.RecursiveModel` (and any chain) offers to the numerical parts of
underact — the set-point solver, the LQR design, the property checks — where a
:class:`~underact.derive.model.DerivedModel` lambdifies its symbolic H, C, G. Parameters are folded at
one parameter set; every function is a CasADi SX Function (exact algorithmic derivatives, no finite
differences), evaluated in double.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import casadi as ca
import numpy as np
import sympy as sp

from underact.derive.codegen import recursive
from underact.derive.codegen.casadi_bridge import to_casadi_matrix
from underact.derive.errors import DerivationError
from underact.derive.model import Model
from underact.derive.resolve import Resolved, exact

Vector: TypeAlias = Sequence[float] | np.ndarray  # (n,) or (m,)


class TracedDynamics:
    """H(q), C(q, q'), G(q), ∂G/∂q, forward dynamics and energy of a chain, at ``parameter_set``.

    Arrays: q, q' (n,), u (m,); H (n, n) [kg·m² …], G (n,) [N·m or N], q'' (n,).
    """

    def __init__(self, model: Model, parameter_set: str | None = None) -> None:
        res = model.source
        if not isinstance(res, Resolved) or res.kind != "chain":
            raise DerivationError(f"model {model.name}: the recursive algorithms need a chain of joints and links")
        values = {k: exact(v) for k, v in model.parameter_values(parameter_set).items()}
        n, m = model.n, model.m
        self.n, self.m = n, m
        chain = recursive.trace_chain(res, {}, values)
        q, qd, u = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("u", m)
        sub = {**dict(zip(model.coordinates, ca.vertsplit(q))), **dict(zip(model.velocities, ca.vertsplit(qd)))}
        zero = ca.SX.zeros(n, 1)
        H = recursive.crba(chain, q)
        G = recursive.rnea(chain, q, zero, zero)
        F = to_casadi_matrix(model.F.xreplace(values), sub)
        viscous = to_casadi_matrix(model.F.replace(sp.sign, lambda x: sp.Integer(0)).xreplace(values), sub)
        B = ca.DM([[float(v) for v in row] for row in model.B.tolist()]) if m else ca.DM(n, 0)
        bias = recursive.rnea(chain, q, qd, zero)
        qdd = ca.solve(H, ca.mtimes(B, u) - bias - F)
        E = 0.5 * ca.dot(qd, ca.mtimes(H, qd)) + recursive.potential(chain, q)
        self._H = ca.Function("H", [q], [H])
        self._G = ca.Function("G", [q], [G])
        self._dG = ca.Function("dG", [q], [ca.jacobian(G, q)])
        self._C = ca.Function("C", [q, qd], [recursive.christoffel(H, q, qd)])
        self._bias = ca.Function("bias", [q, qd], [bias + F])
        self._fd = ca.Function("fd", [q, qd, u], [qdd])
        self._dF = ca.Function("dF", [q, qd], [ca.jacobian(viscous, qd)])
        self._E = ca.Function("E", [q, qd], [E])
        self.B = np.array(B, float).reshape(n, m)

    def mass_matrix(self, q: Vector) -> np.ndarray:
        return np.array(self._H(q), float)

    def gravity(self, q: Vector) -> np.ndarray:
        return np.array(self._G(q), float).ravel()

    def value(self, q: Vector) -> np.ndarray:
        """G(q), (n,) (the set-point solver's name for it)."""
        return self.gravity(q)

    def jacobian(self, q: Vector) -> np.ndarray:
        """∂G/∂q, (n, n) (the set-point solver's name for it)."""
        return self.gravity_jacobian(q)

    def gravity_jacobian(self, q: Vector) -> np.ndarray:
        """∂G/∂q, (n, n)."""
        return np.array(self._dG(q), float)

    def coriolis(self, q: Vector, qd: Vector) -> np.ndarray:
        """The Christoffel C(q, q'), (n, n) (:func:`~underact.derive.codegen.recursive.christoffel`)."""
        return np.array(self._C(q, qd), float)

    def bias(self, q: Vector, qd: Vector) -> np.ndarray:
        """C q' + G + F(q'), (n,)."""
        return np.array(self._bias(q, qd), float).ravel()

    def forward_dynamics(self, q: Vector, qd: Vector, u: Vector) -> np.ndarray:
        return np.array(self._fd(q, qd, u), float).ravel()

    def energy(self, q: Vector, qd: Vector) -> float:
        """T + V [J]."""
        return float(self._E(q, qd))

    def linearization(self, q_eq: Vector) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, u_eq) at the rest point (q_eq, 0), as :func:`underact.derive.numeric.linearization` defines
        them: A = [[0, I], [−H⁻¹ ∂G/∂q, −H⁻¹ ∂F_viscous/∂q']], B = [[0], [H⁻¹ B]], u_eq = B⁺ G(q_eq)."""
        n = self.n
        H = self.mass_matrix(q_eq)
        Hinv = np.linalg.inv(H)
        dF = np.array(self._dF(q_eq, np.zeros(n)), float)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Hinv @ self.gravity_jacobian(q_eq), -Hinv @ dF]])
        Bc = np.vstack([np.zeros((n, self.m)), Hinv @ self.B])
        u_eq, *_ = np.linalg.lstsq(self.B, self.gravity(q_eq), rcond=None)
        return A, Bc, u_eq
