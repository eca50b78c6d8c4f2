"""Built-in models against the paper's closed forms and textbook equations (exact)."""

from __future__ import annotations

import sympy as sp

from helpers import derived
from underact.derive.trigpoly import trig_equal

S = sp.Symbol


def _exact_zero(M: sp.Matrix, angles: list[sp.Symbol]) -> bool:
    return all(trig_equal(e, 0, angles) for e in M)


def test_pendubot_matches_paper_3_6_and_3_8() -> None:
    d = derived("pendubot")
    m1, m2, l1, c1, c2, J1, J2 = (S(n) for n in ["m1", "m2", "l1", "c1", "c2", "J1", "J2"])
    t2 = S("theta2")
    t1d, t2d = S("theta1_dot"), S("theta2_dot")
    h = m2 * l1 * c2
    M = sp.Matrix(
        [
            [
                m1 * c1**2 + m2 * l1**2 + m2 * c2**2 + 2 * m2 * l1 * c2 * sp.cos(t2) + J1 + J2,
                m2 * c2**2 + m2 * l1 * c2 * sp.cos(t2) + J2,
            ],
            [m2 * c2**2 + m2 * l1 * c2 * sp.cos(t2) + J2, m2 * c2**2 + J2],
        ]
    )
    C = sp.Matrix([[-h * t2d * sp.sin(t2), -h * (t1d + t2d) * sp.sin(t2)], [h * t1d * sp.sin(t2), 0]])
    assert sp.expand(d.H - M) == sp.zeros(2, 2)
    assert sp.expand(d.C - C) == sp.zeros(2, 2)
    assert sp.zeros(2, 1) == d.G
    Hdot = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(d.H[i, j], q) * qd for q, qd in zip(d.coordinates, d.velocities)))
    skew_38 = sp.Matrix([[0, h * sp.sin(t2) * (2 * t1d + t2d)], [-h * sp.sin(t2) * (2 * t1d + t2d), 0]])
    assert sp.expand(Hdot - 2 * d.C - skew_38) == sp.zeros(2, 2)
    assert [str(q) for q in d.coordinates] == ["theta1", "theta2"]
    assert d.actuated == [0] and d.passive == [1]


def test_pendubot_parameter_sets() -> None:
    d = derived("pendubot")
    assert d.default_set == "table1"
    assert d.parameter_values()[S("J2")] == 0.001785
    assert d.parameter_values("table1-j2-small")[S("J2")] == 0.0001785


def test_furuta_matches_4_2_with_consistent_D() -> None:
    d = derived("furuta")
    I0, L0, m, l1, J1, g = (S(n) for n in ["I0", "L0", "m2", "l1", "J1", "g"])
    t2, t1d, t2d = S("theta2"), S("theta1_dot"), S("theta2_dot")
    M = sp.Matrix(
        [
            [I0 + m * (L0**2 + l1**2 * sp.sin(t2) ** 2), m * L0 * l1 * sp.cos(t2)],
            [m * L0 * l1 * sp.cos(t2), J1 + m * l1**2],
        ]
    )
    D = sp.Matrix(
        [
            [
                m * l1**2 * t2d * sp.sin(2 * t2) / 2,
                -m * l1 * L0 * t2d * sp.sin(t2) + m * l1**2 * t1d * sp.sin(2 * t2) / 2,
            ],
            [-m * l1**2 * t1d * sp.sin(2 * t2) / 2, 0],
        ]
    )
    G = sp.Matrix([0, -m * l1 * g * sp.sin(t2)])
    angles = list(d.coordinates)
    assert _exact_zero(d.H - M, angles)
    assert _exact_zero(d.C - D, angles)
    assert _exact_zero(d.G - G, angles)
    # erratum 7: the consistent H' − 2D
    Hdot = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(d.H[i, j], q) * qd for q, qd in zip(d.coordinates, d.velocities)))
    k = m * l1 * (l1 * t1d * sp.sin(2 * t2) - L0 * t2d * sp.sin(t2))
    assert _exact_zero(Hdot - 2 * d.C - sp.Matrix([[0, -k], [k, 0]]), angles)


def test_furuta_rigid_adds_J1_sin2() -> None:
    rigid, paper = derived("furuta-rigid"), derived("furuta")
    J1, t2 = S("J1"), S("theta2")
    diff = rigid.H - paper.H
    assert _exact_zero(diff - sp.Matrix([[J1 * sp.sin(t2) ** 2, 0], [0, 0]]), list(paper.coordinates))
    assert _exact_zero(rigid.G - paper.G, list(paper.coordinates))


def test_acrobot_textbook() -> None:
    """Spong / Tedrake closed form with θ1 from the downward vertical."""
    d = derived("acrobot")
    m1, m2, l1, lc1, lc2, I1, I2, g = (S(n) for n in ["m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"])
    t1, t2, t1d, t2d = S("theta1"), S("theta2"), S("theta1_dot"), S("theta2_dot")
    c2, s2 = sp.cos(t2), sp.sin(t2)
    M = sp.Matrix(
        [
            [
                I1 + I2 + m2 * l1**2 + 2 * m2 * l1 * lc2 * c2 + m1 * lc1**2 + m2 * lc2**2,
                I2 + m2 * lc2**2 + m2 * l1 * lc2 * c2,
            ],
            [I2 + m2 * lc2**2 + m2 * l1 * lc2 * c2, I2 + m2 * lc2**2],
        ]
    )
    C = sp.Matrix([[-2 * m2 * l1 * lc2 * s2 * t2d, -m2 * l1 * lc2 * s2 * t2d], [m2 * l1 * lc2 * s2 * t1d, 0]])
    G = sp.Matrix(
        [(m1 * lc1 + m2 * l1) * g * sp.sin(t1) + m2 * g * lc2 * sp.sin(t1 + t2), m2 * g * lc2 * sp.sin(t1 + t2)]
    )
    angles = [t1, t2]
    assert _exact_zero(d.H - M, angles)
    # Tedrake's C differs from the Christoffel one; the products C q' agree
    assert _exact_zero((d.C - C) * sp.Matrix([t1d, t2d]), angles)
    assert _exact_zero(d.G - G, angles)
    assert [d.coordinates[i] for i in d.actuated] == [t2]
    assert d.permutation == [1, 0]


def test_cartpole_textbook() -> None:
    d = derived("cartpole")
    mc, mp, l, g = (S(n) for n in ["mc", "mp", "l", "g"])
    th, thd = S("theta"), S("theta_dot")
    M = sp.Matrix([[mc + mp, mp * l * sp.cos(th)], [mp * l * sp.cos(th), mp * l**2]])
    C = sp.Matrix([[0, -mp * l * thd * sp.sin(th)], [0, 0]])
    G = sp.Matrix([0, mp * g * l * sp.sin(th)])
    assert sp.expand(d.H - M) == sp.zeros(2, 2)
    assert sp.expand(d.C - C) == sp.zeros(2, 2)
    assert sp.expand(d.G - G) == sp.zeros(2, 1)
    assert d.joint_types[0].value == "prismatic"


def test_regressor_identity_symbolic_2dof() -> None:
    for name in ("pendubot", "pendubot-vertical", "furuta", "furuta-rigid", "acrobot", "cartpole"):
        d = derived(name)
        qdd, qd = sp.Matrix(d.accelerations), sp.Matrix(d.velocities)
        tau = d.H * qdd + d.C * qd + d.G + d.F
        reg = d.regressor
        full = reg.Y * sp.Matrix(reg.theta)
        base = reg.Y_base * sp.Matrix(reg.theta_base)
        angles = [q for q, t in zip(d.coordinates, d.joint_types) if t.value == "revolute"]
        assert _exact_zero(tau - full, angles), name
        assert _exact_zero(tau - base, angles), name
        assert len(reg.theta_base) < len(reg.theta), name


def test_known_base_parameter_counts() -> None:
    # classic results: horizontal 2R planar arm 3, with gravity 5; cart-pole 4
    assert len(derived("pendubot").regressor.theta_base) == 3
    assert len(derived("pendubot-vertical").regressor.theta_base) == 5
    assert len(derived("acrobot").regressor.theta_base) == 5
    assert len(derived("cartpole").regressor.theta_base) == 4
