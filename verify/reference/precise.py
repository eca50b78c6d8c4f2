"""A 40-digit reference for the forward dynamics: how far a compiled kernel is from the truth.

The model's exact symbolic H, C, G, F are evaluated in mpmath at 40 significant digits (a model
without its closed form: the numpy reference's Newton–Euler, run on mpmath numbers) and the
system H q'' = B u − C q' − G − F solved there (LU with partial pivoting at 40 digits), so the
reference's own rounding (~1e-38 relative) is far below what is judged. States are drawn at
random, and every second one has its links nearly folded or stretched (relative angles near 0
or π), where H is ill-conditioned: a check restricted to well-conditioned states misses the
error of an unstable solve.

Every state is judged, however ill-conditioned, by the normwise backward error of the kernel's
answer x̂ (Rigal and Gaches; Higham, *Accuracy and Stability of Numerical Algorithms*, §7.1):

    η(x̂) = ‖H x̂ − r‖∞ / (‖H‖∞ ‖x̂‖∞ + ‖B u‖∞ + ‖C q' + G + F‖∞),   r = B u − C q' − G − F,

with H and r exact: the smallest relative perturbation of the data for which x̂ is the exact
answer. A backward-stable evaluation (H and r formed with O(n) roundings per entry, an LDLᵀ solve)
keeps η within a small multiple of n·u whatever cond(H) is; an unstable one (an unpivoted
Gram–Schmidt QR) does not. The forward error, η·cond(H) at worst, is reported beside it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mpmath as mp
import numpy as np
import sympy as sp

from underact.derive.model import Model, RecursiveModel
from underact.derive.resolve import exact

ForwardDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]  # (q, q', u) -> q'', shapes (n,)
DIGITS = 40
BACKWARD_STABLE = 10.0  # η ≤ this × n × u: the kernel's forward dynamics is backward stable at the state


@dataclass(frozen=True)
class PreciseJudgement:
    """A forward-dynamics kernel against 40 digits on ``samples`` seeded states (half nearly singular).

    max_rel_error: max over states of ‖x̂ − x‖∞ / ‖x‖∞; max_backward_error: max η (module docstring);
    bound: BACKWARD_STABLE · n · u; worst_condition: cond₂(H) at the state of the largest η.
    """

    samples: int
    max_rel_error: float
    max_backward_error: float
    bound: float
    worst_condition: float

    @property
    def passed(self) -> bool:
        return self.max_backward_error <= self.bound

    def as_dict(self) -> dict[str, object]:
        return {**self.__dict__, "passed": self.passed}


def precise_states(model: Model, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q', u) of shapes (samples, n), (samples, n), (samples, m): q uniform in [−π, π] (odd samples:
    joints 2…n within 1e-3 rad of 0 or π), q' in [−2, 2], u in [−1, 1] (model units)."""
    rng = np.random.default_rng(seed)
    n, m = model.n, model.m
    q = np.empty((samples, n))
    qd = np.empty((samples, n))
    u = np.empty((samples, m))
    for s in range(samples):
        q[s], qd[s], u[s] = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, m)
        if s % 2:
            q[s, 1:] = rng.normal(0, 1e-3, n - 1) + np.pi * rng.integers(0, 2, n - 1)
    return q, qd, u


def _exact_dynamics(model: Model) -> tuple[Callable[[np.ndarray], mp.matrix], Callable[[np.ndarray], mp.matrix]]:
    """(H(q), C q' + G + F at (q, q')) at DIGITS digits: the closed form lambdified in mpmath, or (a model without it)
    the numpy reference's Newton–Euler run on mpmath numbers (verify.reference.dynamics, independent of derive)."""
    vals = {k: exact(v) for k, v in model.parameter_values().items()}
    if isinstance(model, RecursiveModel):
        from underact.verify.reference.dynamics import ChainReference

        ref = ChainReference.from_resolved(model.source, model.parameter_values(), mp.mpf)
        mpf = np.frompyfunc(mp.mpf, 1, 1)

        def H_ref(q: np.ndarray) -> mp.matrix:
            return mp.matrix(ref.mass_matrix(mpf(q)).tolist())

        def bias_ref(x: np.ndarray) -> mp.matrix:
            q, qd = mpf(x[: model.n]), mpf(x[model.n :])
            b = ref.rnea(q, qd, np.zeros(model.n, object) + mp.mpf(0)) + ref.friction(qd)
            return mp.matrix(list(b))

        return H_ref, bias_ref
    H = sp.lambdify(model.coordinates, model.H.xreplace(vals), "mpmath")
    bias = sp.lambdify(
        list(model.coordinates) + list(model.velocities),
        (model.C * sp.Matrix(model.velocities) + model.G + model.F).xreplace(vals),
        "mpmath",
    )
    return (lambda q: mp.matrix(H(*map(mp.mpf, q)))), (lambda x: mp.matrix(bias(*map(mp.mpf, x))))


def judge_forward_dynamics(
    model: Model,
    fd: ForwardDynamics,
    samples: int = 40,
    seed: int = 0,
    unit_roundoff: float = 2.0**-53,
    single_precision_inputs: bool = False,
) -> PreciseJudgement:
    """``fd`` (the kernel, any precision) against 40 digits on :func:`precise_states`.

    single_precision_inputs: round the states to float first (a float kernel sees those), so
    that the judgement measures its arithmetic, not the rounding of its inputs.
    """
    q, qd, u = precise_states(model, samples, seed)
    if single_precision_inputs:
        q, qd, u = (a.astype(np.float32).astype(np.float64) for a in (q, qd, u))
    B = np.array(model.B.tolist(), float)
    worst_rel = worst_eta = 0.0
    worst_cond = 1.0
    with mp.workdps(DIGITS):
        H, bias = _exact_dynamics(model)
        for s in range(samples):
            Hm = H(q[s])
            Bu = mp.matrix([mp.mpf(float(v)) for v in B @ u[s]])
            b = bias(np.concatenate([q[s], qd[s]]))
            rhs = Bu - b
            truth = mp.lu_solve(Hm, rhs)
            got = np.asarray(fd(q[s], qd[s], u[s]), float).ravel()
            x = mp.matrix([mp.mpf(float(v)) for v in got])
            residual = mp.norm(Hm * x - rhs, mp.inf)
            scale = mp.mnorm(Hm, mp.inf) * mp.norm(x, mp.inf) + mp.norm(Bu, mp.inf) + mp.norm(b, mp.inf)
            eta = float(residual / scale) if scale else 0.0
            t = np.array([float(a) for a in truth])
            rel = float(np.max(np.abs(got - t)) / np.max(np.abs(t))) if np.any(t) else float(np.max(np.abs(got)))
            worst_rel = max(worst_rel, rel)
            if eta >= worst_eta:
                worst_eta = eta
                worst_cond = float(np.linalg.cond(np.array(Hm.tolist(), dtype=float)))
    return PreciseJudgement(samples, worst_rel, worst_eta, BACKWARD_STABLE * model.n * unit_roundoff, worst_cond)


def forward_dynamics_error(model: Model, fd: ForwardDynamics, samples: int = 40, seed: int = 0) -> float:
    """Largest relative error max|q''_fd − q''_ref| / max|q''_ref| of ``fd`` over ``samples`` seeded states."""
    return judge_forward_dynamics(model, fd, samples, seed).max_rel_error
