"""Derived chains against sympy.physics.mechanics (Kane), at seeded random states.

Tolerance: both sides are evaluated in double precision from different expression trees
of size up to ~10⁴ operations with O(1) parameters; rounding differences stay near
1e-14·‖H‖, so 1e-10 (relative to the entry scale, floored at 1) leaves four orders of
margin while any modelling error (a wrong sign, a missing inertia term) shows at O(1e-3).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from underact.derive import ChainModel, Joint, Link, Origin, Parameter, derive_model
from underact.derive.models import nlink
from underact.derive.resolve import resolve
from underact.derive.spec import Friction
from underact.verify.reference.mechanics import mechanics_chain

TOL = 1e-10


def _compare(spec: ChainModel, rng: np.random.Generator, states: int = 100) -> None:
    res = resolve(spec)
    d = derive_model(res)
    mm = mechanics_chain(res, "kane")
    values = d.parameter_values()
    x = list(d.coordinates) + list(d.velocities)
    sub = {k: sp.Float(v, 17) for k, v in values.items()}
    ours = sp.lambdify(
        x, [d.H.xreplace(sub), (d.C * sp.Matrix(d.velocities)).xreplace(sub), d.G.xreplace(sub)], "numpy"
    )
    ref = sp.lambdify(
        x, [mm.mass_matrix.xreplace(sub), (-mm.forcing - mm.gravity).xreplace(sub), mm.gravity.xreplace(sub)], "numpy"
    )
    n = d.n
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, n)
        qd = rng.uniform(-3, 3, n)
        for name, a, b in zip(("H", "Cq'", "G"), ours(*q, *qd), ref(*q, *qd)):
            a, b = np.asarray(a, float), np.asarray(b, float)
            scale = max(1.0, float(np.max(np.abs(b))))
            assert np.max(np.abs(a - b)) <= TOL * scale, f"{spec.name} {name} at q={q}, q'={qd}"


@pytest.mark.slow
@pytest.mark.parametrize("links", [2, 3, 4, 5, 6])
def test_planar_chains_match_kane(links: int, rng: np.random.Generator) -> None:
    _compare(nlink(links), rng)


def spatial_chain() -> ChainModel:
    """Three joints about non-parallel axes, one prismatic, full inertia tensors, offsets and rpy."""
    params = [
        Parameter("m1", 1.3),
        Parameter("m2", 0.7),
        Parameter("m3", 0.4),
        Parameter("a", 0.25),
        Parameter("g", 9.81),
    ]
    I1 = ((0.05, 0.002, -0.001), (0.002, 0.04, 0.003), (-0.001, 0.003, 0.06))
    I2 = (("0.01*m2", 0.001, 0), (0.001, 0.012, -0.002), (0, -0.002, 0.015))
    I3 = ((0.004, 0, 0.0005), (0, 0.005, 0), (0.0005, 0, 0.006))
    joints = [
        Joint("q1", "revolute", Link("m1", (0.05, "a", 0.1), I1), axis=(0, 0, 1)),
        Joint(
            "q2",
            "revolute",
            Link("m2", ("a", 0.02, -0.03), I2),
            axis=(0, 1, 0),
            origin=Origin(xyz=(0.1, 0, 0.3), rpy=(0.2, -0.1, 0.4)),
        ),
        Joint(
            "q3",
            "prismatic",
            Link("m3", (0.01, 0.0, 0.05), I3),
            axis=(1, 1, 0),
            origin=Origin(xyz=("a", 0, 0), rpy=(0, "pi/2", 0)),
            friction=Friction(viscous=0.1),
        ),
    ]
    return ChainModel("spatial3", joints, ["q1", "q3"], params, gravity=(0, 0, "-g"))


@pytest.mark.slow
def test_spatial_three_joint_chain_matches_kane(rng: np.random.Generator) -> None:
    _compare(spatial_chain(), rng)


def test_furuta_rigid_matches_kane(rng: np.random.Generator) -> None:
    from underact.derive.models import furuta_rigid

    _compare(furuta_rigid(), rng)


@pytest.mark.slow
def test_skew_symmetry_exact_on_spatial_chain() -> None:
    """H' − 2C is skew for the Christoffel C (property P2), checked symbolically."""
    from underact.derive.trigpoly import trig_equal

    d = derive_model(spatial_chain())
    n = d.n
    Hdot = sp.Matrix(n, n, lambda i, j: sum(sp.diff(d.H[i, j], q) * qd for q, qd in zip(d.coordinates, d.velocities)))
    N = Hdot - 2 * d.C
    angles = [q for q, t in zip(d.coordinates, d.joint_types) if t.value == "revolute"]
    for i in range(n):
        for j in range(i, n):
            assert trig_equal(N[i, j] + N[j, i], 0, angles)
