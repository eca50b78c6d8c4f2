"""Regressor identity for larger chains (numeric) and energy models outside the trig class."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from underact.derive import EnergyModel, Parameter, derive_model
from underact.derive.errors import DerivationError
from underact.derive.models import nlink
from underact.derive.spec import Coordinate, Friction


@pytest.mark.parametrize("links", [4, 6])
def test_regressor_identity_numeric(links: int, rng: np.random.Generator) -> None:
    d = derive_model(nlink(links))
    reg = d.regressor
    values = d.parameter_values()
    x = list(d.coordinates) + list(d.velocities) + list(d.accelerations)
    tau = d.H * sp.Matrix(d.accelerations) + d.C * sp.Matrix(d.velocities) + d.G + d.F
    theta = sp.Matrix(reg.theta).xreplace(values)
    theta_b = sp.Matrix(reg.theta_base).xreplace(values)
    f = sp.lambdify(x, [tau.xreplace(values), reg.Y * theta, reg.Y_base * theta_b], "numpy")
    rank_rows = []
    fy = sp.lambdify(x, reg.Y_base, "numpy")
    for _ in range(100):
        s = rng.uniform(-2, 2, len(x))
        a, b, c = (np.asarray(v, float).ravel() for v in f(*s))
        scale = max(1.0, float(np.max(np.abs(a))))
        assert np.max(np.abs(a - b)) < 1e-10 * scale
        assert np.max(np.abs(a - c)) < 1e-10 * scale
        rank_rows.append(np.asarray(fy(*s), float))
    # the base columns really are independent
    stacked = np.vstack(rank_rows)
    assert np.linalg.matrix_rank(stacked) == len(reg.theta_base)


def test_generic_energy_model_with_friction(rng: np.random.Generator) -> None:
    """T with 1/(2 + cos q) is no trigonometric polynomial: derived by plain sympy."""
    model = EnergyModel(
        name="odd",
        coordinates=[Coordinate("q1", friction=Friction(viscous="b")), Coordinate("q2")],
        kinetic="a*q1_dot^2/(2 + cos(q2))/2 + q2_dot^2/2 + k*cos(q2)*q1_dot*q2_dot/4",
        potential="k*(1 - cos(q1))",
        actuated=["q1"],
        parameters=[Parameter("a", 1.0), Parameter("k", 0.5), Parameter("b", 0.1)],
    )
    d = derive_model(model)
    assert d.method == "generic"
    n = d.n
    Hdot = sp.Matrix(n, n, lambda i, j: sum(sp.diff(d.H[i, j], q) * qd for q, qd in zip(d.coordinates, d.velocities)))
    N = Hdot - 2 * d.C
    f = sp.lambdify(d.coordinates + d.velocities + list(d.parameters), N + N.T, "numpy")
    for _ in range(50):
        assert np.max(np.abs(f(*rng.uniform(-2, 2, 2 * n + 3)))) < 1e-12
    assert d.F[0] == sp.Symbol("b") * sp.Symbol("q1_dot")
    tau = d.H * sp.Matrix(d.accelerations) + d.C * sp.Matrix(d.velocities) + d.G + d.F
    assert sp.simplify(tau - d.regressor.Y * sp.Matrix(d.regressor.theta)) == sp.zeros(2, 1)


def test_kinetic_energy_must_be_quadratic() -> None:
    model = EnergyModel(
        name="bad",
        coordinates=[Coordinate("q1")],
        kinetic="q1_dot^3",
        potential="0",
        actuated=["q1"],
    )
    with pytest.raises(DerivationError, match="not a quadratic form"):
        derive_model(model)


def test_coulomb_friction_in_regressor() -> None:
    model = EnergyModel(
        name="wheel",
        coordinates=[Coordinate("q1", friction=Friction(viscous="b", coulomb="fc"))],
        kinetic="J*q1_dot^2/2",
        potential="0",
        actuated=["q1"],
        parameters=[Parameter("J", 0.1), Parameter("b", 0.01), Parameter("fc", 0.02)],
    )
    d = derive_model(model)
    q1d = sp.Symbol("q1_dot")
    assert d.F[0] == sp.Symbol("b") * q1d + sp.Symbol("fc") * sp.sign(q1d)
    assert set(map(str, d.regressor.theta_base)) == {"J", "b", "fc"}
