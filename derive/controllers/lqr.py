"""LQR at an admissible equilibrium, designed with python-control."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import sympy as sp

from underact.derive.controllers.law import ControllerFamily, ControllerLaw, LQRSettings, reference_symbols
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.numeric import linearization
from underact.derive.resolve import exact
from underact.derive.spec import JointType


def lqr_gain(
    model: DerivedModel, q_eq: Sequence[float], Q: np.ndarray | None = None, R: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(K, u_eq): python-control's ``lqr`` on the linearization at (q_eq, 0)."""
    A, B, u_eq = linearization(model, q_eq)
    n2 = A.shape[0]
    Q = np.eye(n2) if Q is None else np.asarray(Q, float)
    R = np.eye(B.shape[1]) if R is None else np.asarray(R, float)
    K, _, _ = control.lqr(A, B, Q, R)
    K = np.asarray(K, float)
    poles = np.linalg.eigvals(A - B @ K)
    if np.max(poles.real) >= -1e-9:
        raise ModelError(
            f"(A, B) is not stabilizable: closed-loop eigenvalue {poles[np.argmax(poles.real)]:.3g} "
            "not in the open left half-plane",
            field="q_eq",
            value=[float(v) for v in q_eq],
            hint="check `underact verify` controllability",
        )
    return K, u_eq


def lqr(
    model: DerivedModel,
    q_eq: Sequence[float],
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    u_max: float | None = None,
) -> ControllerLaw:
    """u = g1(r) − K x̃, x̃ = (wrap(q − r), q'), angles wrapped to (−π, π]; K designed at r = q_eq.

    The reference r (the firmware struct's ``ref``, default q_eq) is honoured: the law holds the
    equilibrium at r with its holding torque g1(r); K stays the gain designed at q_eq, so r
    should stay near it (and be an equilibrium: g2(r) = 0).

    Raises ModelError if (q_eq, 0) is not an equilibrium (g2(q_eq) ≠ 0) or the pair (A, B)
    is not stabilizable (python-control then fails).
    """
    G = np.array(
        model.G.xreplace({k: sp.Float(v) for k, v in model.parameter_values().items()})
        .xreplace(dict(zip(model.coordinates, q_eq)))
        .evalf()
        .tolist(),
        float,
    ).ravel()
    if np.max(np.abs(G[model.passive]), initial=0.0) > 1e-9 * max(1.0, float(np.max(np.abs(G)))):
        raise ModelError("LQR needs an equilibrium: g2(q_eq) ≠ 0", field="q_eq", value=list(q_eq))
    try:
        K, _ = lqr_gain(model, q_eq, Q, R)
    except Exception as err:  # python-control raises several types for a non-stabilizable pair
        raise ModelError(
            f"LQR design failed at this equilibrium: {err}",
            field="q_eq",
            value=list(q_eq),
            hint="check `underact verify` controllability",
        ) from err
    n, m = model.n, model.m
    x = list(model.coordinates) + list(model.velocities)
    r = reference_symbols(model)
    Ks = [[sp.Symbol(f"K_{i + 1}_{j + 1}") for j in range(2 * n)] for i in range(m)]
    x_err = []
    for q, ref, t in zip(model.coordinates, r, model.joint_types):
        d = q - ref
        x_err.append(sp.atan2(sp.sin(d), sp.cos(d)) if t is JointType.REVOLUTE else d)
    x_err += list(model.velocities)
    # the holding torque g1(r) at the reference: u_eq at r = q_eq, and the equilibrium's torque wherever ref moves
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    holding = model.G.xreplace(values).xreplace(dict(zip(model.coordinates, r)))
    u = sp.Matrix([holding[a] - sum(Ks[i][j] * x_err[j] for j in range(2 * n)) for i, a in enumerate(model.actuated)])
    gains = {str(Ks[i][j]): float(K[i, j]) for i in range(m) for j in range(2 * n)}
    return ControllerLaw(
        name="lqr",
        family=ControllerFamily.LQR,
        model=model,
        x=x,
        r=r,
        c=[],
        k=[s for row in Ks for s in row],
        u=u,
        dc=sp.zeros(0, 1),
        gains=gains,
        c0={},
        u_max=u_max,
        settings=LQRSettings(tuple(float(v) for v in q_eq)),
        reference=tuple(float(v) for v in q_eq),
        description=f"LQR at q = {list(q_eq)} (python-control lqr, Q = {'I' if Q is None else 'given'}, R = "
        f"{'I' if R is None else 'given'})",
    )
