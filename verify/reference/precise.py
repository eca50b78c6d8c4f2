"""A 40-digit reference for the forward dynamics: how far a double-precision kernel is from the truth.

The model's exact symbolic H, C, G, F are evaluated in mpmath at 40 significant digits and the
system H q'' = B u − C q' − G − F solved there (LU with partial pivoting at 40 digits), so the
reference's own rounding (~1e-38 relative) is far below what is judged. States are drawn at
random, and every second one has its links nearly folded or stretched (relative angles near 0
or π), where H is ill-conditioned: a check restricted to well-conditioned states misses the
error of an unstable solve.
"""

from __future__ import annotations

from collections.abc import Callable

import mpmath as mp
import numpy as np
import sympy as sp

from underact.derive.model import DerivedModel
from underact.derive.resolve import exact

ForwardDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]  # (q, q', u) -> q'', shapes (n,)


def forward_dynamics_error(model: DerivedModel, fd: ForwardDynamics, samples: int = 40, seed: int = 0) -> float:
    """Largest relative error max|q''_fd − q''_ref| / max|q''_ref| of ``fd`` over ``samples`` seeded states.

    q uniform in [−π, π] (odd samples: joints 2…n within 1e-3 rad of 0 or π), q' in [−2, 2],
    u in [−1, 1] (model units).
    """
    vals = {k: exact(v) for k, v in model.parameter_values().items()}
    with mp.workdps(40):
        H = sp.lambdify(model.coordinates, model.H.xreplace(vals), "mpmath")
        bias = sp.lambdify(
            list(model.coordinates) + list(model.velocities),
            (model.C * sp.Matrix(model.velocities) + model.G + model.F).xreplace(vals),
            "mpmath",
        )
        B = np.array(model.B.tolist(), float)
        rng = np.random.default_rng(seed)
        n = model.n
        worst = 0.0
        for s in range(samples):
            q, qd, u = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, model.m)
            if s % 2:
                q[1:] = rng.normal(0, 1e-3, n - 1) + np.pi * rng.integers(0, 2, n - 1)
            Hm = mp.matrix(H(*map(mp.mpf, q)))
            rhs = mp.matrix([mp.mpf(float(v)) for v in B @ u]) - mp.matrix(bias(*map(mp.mpf, np.concatenate([q, qd]))))
            truth = np.array([float(a) for a in mp.lu_solve(Hm, rhs)])
            got = np.asarray(fd(q, qd, u), float).ravel()
            worst = max(worst, float(np.max(np.abs(got - truth)) / np.max(np.abs(truth))))
    return worst
