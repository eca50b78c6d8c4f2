"""Admissible set points (the zero-dynamics condition) and controllability of linearizations.

A constant set point q_d can be held only if the unactuated rows balance at rest:
g2(q_d) = 0 (the paper's Sec. 2; README "Paper errata" for its notation); the actuated
torque then is u = g1(q_d) (:mod:`underact.derive.setpoint` finds such a point next to a
pose). At such an equilibrium the linearization is

    A = [[0, I], [−H⁻¹ ∂G/∂q, −H⁻¹ ∂F/∂q']],   B = [[0], [H⁻¹ B]]

(C q' is quadratic in q' and drops out; Coulomb friction is not differentiable at rest and
is left out). Controllability is judged with python-control's ``ctrb`` and the PBH test.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from underact.derive.model import DerivedModel, Model, RecursiveModel
from underact.derive.numeric import gravity_at, linearization
from underact.derive.resolve import exact


@dataclass
class SetPointResult:
    name: str
    point: dict[str, float]
    admissible: bool
    g2: list[float]  # unactuated rows of G at the point
    torque: list[float]  # u = g1(q_d) holding the point (if admissible)


@dataclass
class Linearization:
    A: np.ndarray  # (2n, 2n)
    B: np.ndarray  # (2n, m)
    rank: int  # numerical rank of ctrb(A, B) (unreliable when sigma_min is tiny; the verdict uses PBH)
    sigma_min: float  # σmin/σmax of the controllability matrix
    sigma_max: float
    uncontrollable_eigenvalues: list[complex]
    pbh_margin: float  # min over eigenvalues λ of σmin([A − λI, B]) / σmax: distance-to-uncontrollability figure

    @property
    def controllable(self) -> bool:
        """By the PBH test (robust where the controllability matrix is badly scaled)."""
        return not self.uncontrollable_eigenvalues


def _numeric(model: DerivedModel, expr: sp.Expr | sp.Matrix, point: Mapping[str, float]) -> np.ndarray:
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    values.update({q: sp.Float(point[str(q)], 30) for q in model.coordinates})
    values.update(dict.fromkeys(model.velocities, 0))
    return np.array(sp.Matrix(expr).xreplace(values).evalf(30).tolist(), dtype=float)


def check_set_point(model: Model, point: Mapping[str, float], name: str = "") -> SetPointResult:
    """g2 at ``point``: from the closed form at 30 digits, or (a model without it) the traced RNEA in double."""
    if isinstance(model, RecursiveModel):
        G = gravity_at(model, [point[str(q)] for q in model.coordinates])
    else:
        G = _numeric(model, model.G, point).ravel()
    g2 = [float(G[i]) for i in model.passive]
    # scale: size of the gravity terms over the configuration space (|G| at a few points)
    scale = max(1.0, float(np.max(np.abs(G))) if G.size else 1.0)
    admissible = all(abs(x) <= 1e-9 * scale for x in g2)
    return SetPointResult(name, dict(point), admissible, g2, [float(G[i]) for i in model.actuated])


def admissible_set(model: Model, timeout: float = 5.0) -> str:
    """A description of {q : g2(q) = 0}."""
    if isinstance(model, RecursiveModel):
        return "where g2(q) = 0 (no closed form to write it with; `underact setpoint MODEL --near …` finds one)"
    g2 = [model.G[i] for i in model.passive]
    if all(sp.expand(g) == 0 for g in g2):
        return "every configuration (g2 ≡ 0: no gravity on the unactuated joints)"
    if len(g2) == 1 and len(sp.Add.make_args(sp.expand(g2[0]))) == 1:
        target = model.coordinates[model.passive[0]]
        result: list[object] = []

        def work() -> None:
            try:
                result.append(sp.solve(sp.Eq(g2[0], 0), target))
            except (NotImplementedError, ValueError) as err:  # sympy gives up
                result.append(err)

        t = threading.Thread(target=work, daemon=True)
        t.start()
        t.join(timeout)
        if result and isinstance(result[0], list) and result[0]:
            sols = ", ".join(f"{target} = {sp.sstr(s)}" for s in result[0])
            return f"g2 = {sp.sstr(g2[0])} = 0, i.e. {sols} (mod 2π)"
    return "where " + " = 0 and ".join(sp.sstr(g) for g in g2) + " = 0"


def linearize(model: Model, point: Mapping[str, float]) -> Linearization:
    n = model.n
    A, B, _ = linearization(model, [point[str(q)] for q in model.coordinates])
    import control

    Wc = np.asarray(control.ctrb(A, B))
    s = np.linalg.svd(Wc, compute_uv=False)
    tol = max(Wc.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0) * 1e3
    rank = int(np.sum(s > tol))
    unc: list[complex] = []
    margin = math.inf
    for lam in np.linalg.eigvals(A):
        M = np.hstack([A - lam * np.eye(2 * n), B])
        sv = np.linalg.svd(M, compute_uv=False)
        rel = float(sv[2 * n - 1] / max(sv[0], 1e-300))
        margin = min(margin, rel)
        if rel <= 1e-9 and not any(abs(lam - u) < 1e-9 for u in unc):
            unc.append(complex(lam))
    return Linearization(
        A, B, rank, float(s[-1] / s[0]) if s.size and s[0] > 0 else 0.0, float(s[0]) if s.size else 0.0, unc, margin
    )
