"""The property checks of ``underact verify`` for a model without its closed form (a :class:`RecursiveModel`).

The closed-form checks (:mod:`underact.verify.properties.checks`) prove identities symbolically and
certify bounds over the whole configuration space. A 7-joint spatial arm has no closed form here
(it would take hours to expand), so these checks judge the functions ``underact generate`` emits for
it — CRBA, RNEA, the Christoffel C of the CRBA by algorithmic differentiation, the energy by forward
kinematics, the standard-parameter regressor — at seeded sample states within the joint limits, each
identity against an *independent* computation of the same quantity:

- skew symmetry: Ḣ (CasADi's derivative of the CRBA) − 2C is skew, and C q' equals the Newton–Euler
  velocity torque RNEA(q, q', 0) − G(q) (C comes from H alone, the RNEA never sees H);
- energy balance: dE/dt (the derivative of the forward-kinematics energy along q', q'') equals
  q'ᵀ(τ − F) with τ from the RNEA;
- the regressor: Y θ = τ, and the numerical rank of Y over the samples;
- positive definiteness, h22 and h12: sampled eigenvalues and singular values (WARN: sampled, not
  certified: an interval branch and bound over six or seven angles is out of reach);
- set points and controllability: as for any model, from the traced gravity and its derivative.

Checks that need the closed form (the AVSC's and the sliding-mode law's uncertainty bounds) are
reported as skipped (WARN), with the reason. Tolerances are relative to the size of the terms each
identity sums, a few hundred units of rounding: a failure is an error in the model or the kernels,
not rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from underact.derive.codegen.casadi_bridge import to_casadi_matrix
from underact.derive.codegen.functions import c_name, recursive_functions
from underact.derive.model import RecursiveModel
from underact.derive.resolve import exact
from underact.derive.spec import JointType
from underact.verify.properties.checks import FAIL, PASS, WARN, CheckResult, Context, input_rank

SAMPLED_STATES = 2_000  # states per sampled check (at most ctx.samples)
TOLERANCE = 1e-11  # relative to the size of the terms an identity sums (double rounding: ~1e-16 per operation)
PRISMATIC_SPAN = 1.0  # [m] ± a prismatic joint without limits is sampled over


@dataclass
class _Samples:
    q: np.ndarray  # (N, n)
    qd: np.ndarray
    qdd: np.ndarray


class _Kernels:
    """The model's generated functions (parameters folded), batched over N states, and derivatives of them."""

    def __init__(self, model: RecursiveModel, N: int) -> None:
        pre = c_name(model.name) + "_"
        self.f = {f.name().removeprefix(pre): f for f in recursive_functions(model).functions}
        n = model.n
        q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        H = self.f["mass_matrix"](q)
        C = self.f["coriolis"](q, qd)
        G = self.f["gravity"](q)
        E = self.f["energy"](q, qd)
        Hdot = ca.reshape(ca.jtimes(ca.vec(H), q, qd), n, n)
        dE = ca.jtimes(E, ca.vertcat(q, qd), ca.vertcat(qd, qdd))
        Y, theta = self.f["regressor"](q, qd, qdd)
        self.tau = self.f["inverse_dynamics"].map(N)
        values = {k: exact(v) for k, v in model.parameter_values().items()}
        friction = to_casadi_matrix(model.F.xreplace(values), dict(zip(model.velocities, ca.vertsplit(qd))))
        self.parts = ca.Function(
            "parts",
            [q, qd, qdd],
            [ca.vec(H), ca.vec(C), G, ca.vec(Hdot), dE, ca.mtimes(Y, theta), friction],
        ).map(N)
        self.Y = ca.Function("Y", [q, qd, qdd], [ca.vec(Y)]).map(N)
        self.n, self.N = n, N
        self.theta = np.array(ca.Function("theta", [q, qd, qdd], [theta])(0, 0, 0), float).ravel()


def _states(model: RecursiveModel, N: int, seed: int) -> _Samples:
    """N seeded states: q within each joint's limits (revolute without limits: [−π, π]), q' in ±2, q'' in ±5."""
    rng = np.random.default_rng(seed)
    lo, hi = [], []
    for t, lim in zip(model.joint_types, model.limits):
        if lim is not None:
            a, b = lim
        elif t is JointType.REVOLUTE:
            a, b = -math.pi, math.pi
        else:
            a, b = -PRISMATIC_SPAN, PRISMATIC_SPAN
        lo.append(a)
        hi.append(b)
    n = model.n
    q = rng.uniform(np.array(lo), np.array(hi), (N, n))
    return _Samples(q, rng.uniform(-2, 2, (N, n)), rng.uniform(-5, 5, (N, n)))


@dataclass
class _Evaluation:
    S: _Samples
    H: np.ndarray  # (N, n, n)
    C: np.ndarray
    G: np.ndarray  # (N, n)
    Hdot: np.ndarray
    dE: np.ndarray  # (N,)
    Ytheta: np.ndarray  # (N, n)
    tau: np.ndarray  # (N, n): the RNEA's, friction included
    friction: np.ndarray
    bias: np.ndarray  # RNEA(q, q', 0) + F
    Y: np.ndarray  # (N, n, p)
    theta: np.ndarray  # (p,) the regressor's parameter values
    mass_matrix: ca.Function  # the generated H(q) kernel


def _evaluate(ctx: Context, model: RecursiveModel) -> _Evaluation:
    if "recursive" in ctx.cache:
        return ctx.cache["recursive"]  # type: ignore[no-any-return]
    N = max(10, min(SAMPLED_STATES, ctx.samples))
    K = _Kernels(model, N)
    S = _states(model, N, ctx.seed)
    n = model.n
    qT, qdT, qddT = S.q.T, S.qd.T, S.qdd.T

    def arr(x: Any) -> np.ndarray:
        return np.array(x, float)

    H, C, G, Hdot, dE, Yt, F = (arr(v) for v in K.parts(qT, qdT, qddT))
    tau = arr(K.tau(qT, qdT, qddT)).T
    bias = arr(K.tau(qT, qdT, np.zeros_like(qddT))).T
    square = lambda M: M.T.reshape(N, n, n).transpose(0, 2, 1)  # noqa: E731  (column-major vec -> (N, i, j))
    Y = arr(K.Y(qT, qdT, qddT)).T.reshape(N, -1, n).transpose(0, 2, 1)
    out = _Evaluation(
        S, square(H), square(C), G.T, square(Hdot), dE.ravel(), Yt.T, tau, F.T, bias, Y, K.theta, K.f["mass_matrix"]
    )
    ctx.cache["recursive"] = out
    return out


def _worst(err: np.ndarray, scale: np.ndarray) -> tuple[float, int]:
    """(the largest err/scale over the samples, its sample's index)."""
    rel = err / np.maximum(scale, 1e-300)
    k = int(np.argmax(rel))
    return float(rel[k]), k


def _at(ev: _Evaluation, model: RecursiveModel, k: int) -> dict[str, list[float]]:
    """Sample k's state, for the data of a check (where its worst residual is)."""
    return {"q": ev.S.q[k].tolist(), "qd": ev.S.qd[k].tolist(), "qdd": ev.S.qdd[k].tolist()}


SAMPLED = "sampled at {N} seeded states within the joint limits (the generated kernels; no closed form)"


def check_symmetry(ctx: Context) -> CheckResult:
    model = _model(ctx)
    ev = _evaluate(ctx, model)
    err = np.max(np.abs(ev.H - ev.H.transpose(0, 2, 1)), axis=(1, 2))
    rel, k = _worst(err, np.max(np.abs(ev.H), axis=(1, 2)))
    status = PASS if rel <= TOLERANCE else FAIL
    return CheckResult(
        "symmetry",
        status,
        SAMPLED.format(N=len(err)),
        f"max |H − Hᵀ| / max |H| = {rel:.2g} (the CRBA writes H_ji as H_ij)",
        data={"max_relative_asymmetry": rel, "worst_at": _at(ev, model, k)},
    )


def check_positive_definite(ctx: Context) -> CheckResult:
    from underact.verify.properties.definiteness import STRUCTURAL, structural_bounds

    model = _model(ctx)
    ev = _evaluate(ctx, model)
    lam = np.linalg.eigvalsh(ev.H)
    k_min, k_max = int(np.argmin(lam[:, 0])), int(np.argmax(lam[:, -1]))
    lo, hi = float(lam[k_min, 0]), float(lam[k_max, -1])
    data: dict[str, Any] = {
        "lambda_min_sampled": lo,
        "lambda_max_sampled": hi,
        "q_at_lambda_min": {str(c): float(v) for c, v in zip(model.coordinates, ev.S.q[k_min])},
        "samples": len(lam),
    }
    sampled = SAMPLED.format(N=len(lam))
    if lo <= 0:
        return CheckResult("positive_definite", FAIL, sampled, f"H is not positive definite: λ = {lo:.4g}", data=data)
    H = ev.mass_matrix
    bounds = structural_bounds(model, lambda q: np.array(H(q), float))
    if bounds is not None and bounds[0] > 0:
        data.update({"Q1": bounds[0], "Q2": bounds[1], "Q1_method": STRUCTURAL})
        return CheckResult(
            "positive_definite",
            PASS,
            f"{STRUCTURAL}; {sampled}",
            f"certified {bounds[0]:.4g} ≤ λmin(H) and λmax(H) ≤ {bounds[1]:.4g} for every q (exact but "
            f"conservative); sampled λ(H) within [{lo:.4g}, {hi:.4g}]",
            data=data,
        )
    return CheckResult(
        "positive_definite",
        WARN,
        sampled,
        f"λ(H) within [{lo:.4g}, {hi:.4g}] at every sample: positive definite there, NOT certified over the "
        "configuration space (no structural bound: mimic joints, or a prismatic joint without limits; the "
        "closed form's interval branch and bound needs the closed form)",
        data=data,
    )


def check_skew_symmetry(ctx: Context) -> CheckResult:
    model = _model(ctx)
    ev = _evaluate(ctx, model)
    N = ev.Hdot - 2 * ev.C
    scale = np.max(np.abs(ev.Hdot), axis=(1, 2)) + 2 * np.max(np.abs(ev.C), axis=(1, 2))
    skew, k_skew = _worst(np.max(np.abs(N + N.transpose(0, 2, 1)), axis=(1, 2)), scale)
    # C q' against the Newton–Euler velocity torque: RNEA(q, q', 0) − G − F
    Cqd = np.einsum("nij,nj->ni", ev.C, ev.S.qd)
    velocity = ev.bias - ev.G - ev.friction
    terms = np.max(np.abs(ev.C), axis=(1, 2)) * np.max(np.abs(ev.S.qd), axis=1) + np.max(np.abs(velocity), axis=1)
    consistent, k_rnea = _worst(np.max(np.abs(Cqd - velocity), axis=1), terms)
    status = PASS if skew <= TOLERANCE and consistent <= TOLERANCE else FAIL
    return CheckResult(
        "skew_symmetry",
        status,
        SAMPLED.format(N=len(scale)) + "; Ḣ by algorithmic differentiation of the CRBA",
        f"H' − 2C skew-symmetric to {skew:.2g} (relative) for the derived C (Christoffel, of the CRBA's H); "
        f"C q' equals the Newton–Euler velocity torque RNEA(q, q', 0) − G to {consistent:.2g}",
        data={
            "skew_relative": skew,
            "C_qdot_vs_rnea_relative": consistent,
            "tolerance": TOLERANCE,
            "worst_at": {"skew": _at(ev, model, k_skew), "C_qdot": _at(ev, model, k_rnea)},
        },
    )


def check_energy_balance(ctx: Context) -> CheckResult:
    model = _model(ctx)
    ev = _evaluate(ctx, model)
    qd = ev.S.qd
    power = np.einsum("ni,ni->n", qd, ev.tau - ev.friction)
    terms = np.einsum("ni,ni->n", np.abs(qd), np.abs(ev.tau - ev.friction)) + np.abs(ev.dE)
    rel, k = _worst(np.abs(ev.dE - power), terms)
    status = PASS if rel <= TOLERANCE else FAIL
    return CheckResult(
        "energy_balance",
        status,
        SAMPLED.format(N=len(terms)) + "; dE/dt by algorithmic differentiation",
        f"dE/dt = q'ᵀ(τ − F) along the dynamics to {rel:.2g} (relative; E = ½ q'ᵀ H q' + V by forward kinematics, "
        "τ by the RNEA)",
        data={"relative_residual": rel, "tolerance": TOLERANCE, "worst_at": _at(ev, model, k)},
    )


def check_regressor(ctx: Context) -> CheckResult:
    model = _model(ctx)
    ev = _evaluate(ctx, model)
    Yt = ev.Ytheta
    scale = np.max(np.abs(ev.Y), axis=(1, 2)) * np.max(np.abs(ev.theta)) * ev.Y.shape[2]
    rel, k = _worst(np.max(np.abs(Yt - ev.tau), axis=1), np.maximum(scale, np.max(np.abs(ev.tau), axis=1)))
    stacked = ev.Y.reshape(-1, ev.Y.shape[2])
    rank = int(np.linalg.matrix_rank(stacked))
    status = PASS if rel <= TOLERANCE else FAIL
    return CheckResult(
        "regressor",
        status,
        SAMPLED.format(N=ev.Y.shape[0]),
        f"H q'' + C q' + G + F = Y θ to {rel:.2g} (relative); {ev.Y.shape[2]} standard parameters (10 per link, then "
        f"friction), numerical rank {rank} over the samples (the identifiable combinations; base parameters need "
        "the closed form)",
        data={"relative_residual": rel, "parameters": int(ev.Y.shape[2]), "rank": rank, "worst_at": _at(ev, model, k)},
    )


def check_underactuation(ctx: Context) -> CheckResult:
    model = _model(ctx)
    n = model.n
    rankB, full = input_rank(model)
    if full is not None:
        return full
    ev = _evaluate(ctx, model)
    a, p = model.actuated, model.passive
    h22 = ev.H[:, p][:, :, p]
    h12 = ev.H[:, a][:, :, p]
    lam22 = float(np.min(np.linalg.eigvalsh(h22)[:, 0]))
    sv = np.linalg.svd(h12, compute_uv=False)[:, -1]
    k = int(np.argmin(sv))
    scale = float(np.max(sv)) if sv.size else 1.0
    frac = float(np.mean(sv < 1e-6 * max(scale, 1e-300)))
    return CheckResult(
        "underactuation",
        WARN,
        SAMPLED.format(N=len(sv)),
        f"rank B = {rankB} < n = {n}; h22 invertible at every sample (λmin(h22) ≥ {lam22:.4g}; not certified); "
        f"h12: smallest σ over the samples {sv[k]:.4g}, singular in {100 * frac:.2f} % of them",
        data={
            "rank_B": rankB,
            "lambda_min_h22_sampled": lam22,
            "sigma_min_h12": float(sv[k]),
            "at": {str(c): float(v) for c, v in zip(model.coordinates, ev.S.q[k])},
        },
    )


def _skipped(name: str, what: str) -> Callable[[Context], CheckResult]:
    def check(ctx: Context) -> CheckResult:
        model = _model(ctx)
        return CheckResult(
            name,
            WARN,
            "skipped",
            f"not checked: {what} is certified on the closed form H, C, G, which this model does not have "
            f"({model.closed_form_cost}); --lock joints or raise --closed-form-limit to derive it",
        )

    return check


def _model(ctx: Context) -> RecursiveModel:
    assert isinstance(ctx.model, RecursiveModel)
    return ctx.model


def checks() -> list[tuple[str, Callable[[Context], CheckResult]]]:
    """The checks, under the closed-form checks' names and in their order: this module's where the closed form's
    proves an identity symbolically, the closed form's own where it works from numbers (set point,
    controllability), skipped where it needs the closed form."""
    from underact.verify.properties.checks import CHECKS

    own: dict[str, Callable[[Context], CheckResult]] = {
        "symmetry": check_symmetry,
        "positive_definite": check_positive_definite,
        "skew_symmetry": check_skew_symmetry,
        "energy_balance": check_energy_balance,
        "regressor": check_regressor,
        "underactuation": check_underactuation,
        "uncertainty_bounds": _skipped("uncertainty_bounds", "the AVSC's uncertainty bound (P4)"),
        "asmc_bounds": _skipped("asmc_bounds", "the sliding-mode law's δ*, σ*"),
    }
    return [(name, own.get(name, check)) for name, check in CHECKS]
