"""Certified eigenvalue bounds of the mass matrix over the whole configuration space (P1).

Branch and bound over boxes of the coordinates H depends on (revolute: one period
[−π, π]; prismatic: the declared limits). On a box with centre c and half-widths r,
Weyl's inequality and a second-order Taylor bound give, for every q in the box,

    |λ(H(q)) − λ(H(c))| ≤ ‖H(q) − H(c)‖₂ ≤ Σ_j ‖∂_j H(c)‖₂ r_j + ½ Σ_jk M_jk r_j r_k

with M_jk ≥ sup ‖∂_j ∂_k H‖₂ enclosed once over the whole domain by interval arithmetic
(:mod:`underact.verify.properties.interval`). Boxes whose bound cannot beat the best value seen are dropped;
the others are halved along their widest direction. The result is a certified lower
bound Q1 ≤ λmin and upper bound Q2 ≥ λmax (up to double-precision evaluation of the
centres, far below the reported gaps), plus the configurations where the extremes are
attained, refined by local optimization.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from underact.derive.model import DerivedModel, Model
from underact.derive.spec import JointType
from underact.verify.properties.interval import Interval, enclose


class UnboundedDomain(ValueError):
    """H depends on a prismatic coordinate without declared limits."""


@dataclass
class EigenBounds:
    """Certified bounds Q1 ≤ λmin(H(q)) and λmax(H(q)) ≤ Q2 over ``domain``.

    lam_min / lam_max: the extremes found (attained at q_min / q_max, by local optimization).
    boxes: number of boxes evaluated; coordinates: the coordinates H depends on.
    """

    Q1: float
    Q2: float
    lam_min: float
    lam_max: float
    q_min: dict[str, float]
    q_max: dict[str, float]
    boxes: int
    coordinates: list[str]
    domain: dict[str, tuple[float, float]]
    seconds: float


def _batched(exprs: Sequence[sp.Expr], variables: Sequence[sp.Symbol]) -> Callable[[np.ndarray], np.ndarray]:
    """f(X) with X of shape (N, d) -> array (N, len(exprs)); constants broadcast."""
    f = sp.lambdify(list(variables), list(exprs), "numpy")

    def call(X: np.ndarray) -> np.ndarray:
        cols = f(*[X[:, j] for j in range(X.shape[1])]) if X.shape[1] else f()
        return np.stack([np.broadcast_to(np.asarray(c, dtype=float), (X.shape[0],)) for c in cols], axis=1)

    return call


def numeric_matrix(M: sp.Matrix, values: Mapping[sp.Symbol, float]) -> sp.Matrix:
    """M with parameters replaced by the exact decimals of their values."""
    from underact.derive.resolve import exact

    return M.xreplace({k: exact(v) for k, v in values.items()})


def domain_of(model: DerivedModel, symbols: Sequence[sp.Symbol]) -> dict[sp.Symbol, tuple[float, float]]:
    dom = {}
    for s in symbols:
        i = model.coordinates.index(s)
        if model.joint_types[i] is JointType.REVOLUTE:
            dom[s] = (-math.pi, math.pi)
        elif model.limits[i] is not None:
            dom[s] = model.limits[i]  # type: ignore[assignment]
        else:
            raise UnboundedDomain(
                f"H depends on the prismatic coordinate {s}, which has no limits: declare limits to certify P1"
            )
    return dom


def _branch_and_bound(
    lam: Callable[[np.ndarray], np.ndarray],
    grad_norms: Callable[[np.ndarray], np.ndarray],
    M: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    rel_tol: float,
    budget: int,
) -> tuple[float, float, np.ndarray, int]:
    """min over the box [lo, hi] of lam: (certified lower bound, best value, argmin, boxes)."""
    d = lo.size
    splits = 8 if d <= 2 else (6 if d == 3 else 3)
    grids = [np.linspace(lo[j], hi[j], splits + 1) for j in range(d)]
    mids = np.array(np.meshgrid(*[(g[:-1] + g[1:]) / 2 for g in grids], indexing="ij")).reshape(d, -1).T
    C = mids
    R = np.tile((hi - lo) / (2 * splits), (C.shape[0], 1))
    best, arg = math.inf, C[0]
    lower_done = math.inf
    evaluated = 0
    while C.shape[0]:
        v = lam(C)
        g = grad_norms(C)  # (N, d)
        slack = np.sum(g * R, axis=1) + 0.5 * np.einsum("nj,jk,nk->n", R, M, R)
        bound = v - slack
        i = int(np.argmin(v))
        if v[i] < best:
            best, arg = float(v[i]), C[i].copy()
        evaluated += C.shape[0]
        tol = rel_tol * max(abs(best), 1e-300)
        keep = bound < best - tol
        if (~keep).any():
            lower_done = min(lower_done, float(bound[~keep].min()))
        if not keep.any():
            break
        if evaluated >= budget:
            lower_done = min(lower_done, float(bound[keep].min()))
            break
        C, R, g = C[keep], R[keep], g[keep]
        # split along the direction that contributes most to the slack
        axis = np.argmax(g * R + 0.5 * R * (R @ M), axis=1)
        R2 = R.copy()
        R2[np.arange(R.shape[0]), axis] /= 2
        shift = np.zeros_like(R)
        shift[np.arange(R.shape[0]), axis] = R2[np.arange(R.shape[0]), axis]
        C = np.vstack([C - shift, C + shift])
        R = np.vstack([R2, R2])
    return min(lower_done, best), best, arg, evaluated


def eigen_bounds(
    model: DerivedModel,
    parameter_set: str | None = None,
    rel_tol: float = 1e-3,
    budget: int = 400_000,
) -> EigenBounds:
    """Certified Q1 ≤ λmin(H), λmax(H) ≤ Q2 over the configuration space, nominal parameters."""
    t0 = time.perf_counter()
    Hn = numeric_matrix(model.H, model.parameter_values(parameter_set))
    coords = [q for q in model.coordinates if q in Hn.free_symbols]
    dom = domain_of(model, coords)
    n = model.n
    entries = [Hn[i, j] for i in range(n) for j in range(n)]
    Hf = _batched(entries, coords)
    d = len(coords)
    if d == 0:
        lam = np.linalg.eigvalsh(np.array(Hn.tolist(), dtype=float))
        return EigenBounds(
            float(lam[0]), float(lam[-1]), float(lam[0]), float(lam[-1]), {}, {}, 1, [], {}, time.perf_counter() - t0
        )
    dH = [[sp.diff(e, q) for e in entries] for q in coords]
    dHf = [_batched(row, coords) for row in dH]
    box = {q: Interval(*dom[q]) for q in coords}
    M = np.zeros((d, d))
    for j in range(d):
        for k in range(j, d):
            absmax = np.array([enclose(sp.diff(e, coords[k]), box).abs_max() for e in dH[j]]).reshape(n, n)
            M[j, k] = M[k, j] = np.linalg.norm(absmax, 2)

    def mats(X: np.ndarray) -> np.ndarray:
        return Hf(X).reshape(-1, n, n)

    def grad_norms(X: np.ndarray) -> np.ndarray:
        return np.stack([np.linalg.norm(f(X).reshape(-1, n, n), ord=2, axis=(1, 2)) for f in dHf], axis=1)

    lo = np.array([dom[q][0] for q in coords])
    hi = np.array([dom[q][1] for q in coords])
    lam_min = lambda X: np.linalg.eigvalsh(mats(X))[:, 0]  # noqa: E731
    neg_lam_max = lambda X: -np.linalg.eigvalsh(mats(X))[:, -1]  # noqa: E731
    L1, best1, arg1, n1 = _branch_and_bound(lam_min, grad_norms, M, lo, hi, rel_tol, budget)
    L2, best2, arg2, n2 = _branch_and_bound(neg_lam_max, grad_norms, M, lo, hi, rel_tol, budget)
    q1, v1 = _refine(lam_min, arg1, lo, hi, best1)
    q2, v2 = _refine(neg_lam_max, arg2, lo, hi, best2)
    names = [str(q) for q in coords]
    return EigenBounds(
        Q1=L1,
        Q2=-L2,
        lam_min=v1,
        lam_max=-v2,
        q_min=dict(zip(names, map(float, q1))),
        q_max=dict(zip(names, map(float, q2))),
        boxes=n1 + n2,
        coordinates=names,
        domain={str(q): dom[q] for q in coords},
        seconds=time.perf_counter() - t0,
    )


def _refine(
    f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, best: float
) -> tuple[np.ndarray, float]:
    import scipy.optimize  # imported where used: 0.7 s every command would pay

    res = scipy.optimize.minimize(lambda x: float(f(x[None, :])[0]), x0, method="L-BFGS-B", bounds=list(zip(lo, hi)))
    if res.fun <= best:
        return res.x, float(res.fun)
    return x0, best


STRUCTURAL = "structural bound for chains and trees (block-triangular link Jacobians, back-substitution)"


def chain_lower_bound(model: DerivedModel, checks: int = 50, seed: int = 0) -> tuple[float, str] | None:
    """A q-independent certified lower bound on λmin(H) for chains and trees, from their structure
    (:func:`structural_bounds`); None unless the model's closed-form H equals the spec's composite-rigid-body
    H at ``checks`` random configurations, so that a modified H is never certified."""
    import sympy as sp

    from underact.derive.resolve import Resolved

    res = model.source
    if not isinstance(res, Resolved) or res.kind != "chain":
        return None
    values = model.parameter_values()
    f = sp.lambdify(model.coordinates, numeric_matrix(model.H, values), "numpy")
    bounds = structural_bounds(model, lambda q: np.array(f(*q), dtype=float), checks, seed)
    return None if bounds is None else (bounds[0], STRUCTURAL)


def structural_bounds(
    model: Model, mass_matrix: Callable[[np.ndarray], np.ndarray], checks: int = 50, seed: int = 0
) -> tuple[float, float] | None:
    """(Q1, Q2) with Q1 ≤ λmin(H(q)) and λmax(H(q)) ≤ Q2 for every q, from the chain's structure alone.

    2T = Σ_k ‖M_k^½ J_k q'‖² with J_k the body-frame Jacobian of link k (angular; COM linear)
    and M_k = diag(I_k, m_k·1). Column k of J_k, d_k = (a_k, a_k × c_k) (revolute) or (0, a_k)
    (prismatic), does not depend on q; the columns of the joints j on its path to the base have
    ‖N_kj‖ ≤ √(1 + D_kj²) with D_kj the distance bound from joint j's origin to link k's COM along the
    path, the others are zero. Back-substitution (parents before children) gives
    |q'_k| ≤ (|y_k| + Σ_j β_kj |q'_j|)/σ_k, β_kj = √λmax(M_k)·√(1 + D_kj²), σ_k = ‖M_k^½ d_k‖, so
    ‖q'‖ ≤ ‖G‖₂ ‖y‖ and λmin(H) ≥ 1/‖G‖₂² everywhere; and 2T ≤ Σ_k λmax(M_k) ‖J_k‖_F² ‖q'‖² gives
    λmax(H) ≤ Σ_k λmax(M_k) Σ_j (1 + D_kj²). Conservative but exact. ``mass_matrix(q)`` (n, n) is the H
    judged: None unless it equals the spec's composite-rigid-body H at ``checks`` random configurations
    (so that a modified H is never certified), or for mimic joints (coordinates are not joints) and
    prismatic joints without limits between a joint and a link (no distance bound).
    """
    from underact.derive.resolve import Resolved
    from underact.verify.reference.dynamics import ChainReference

    res = model.source
    if not isinstance(res, Resolved) or res.kind != "chain" or res.has_mimic:
        return None
    ref = ChainReference.from_resolved(res, model.parameter_values())
    rng = np.random.default_rng(seed)
    for _ in range(checks):
        q = rng.uniform(-math.pi, math.pi, model.n)
        Hm, Hr = mass_matrix(q), ref.mass_matrix(q)
        if np.max(np.abs(Hm - Hr)) > 1e-10 * max(1.0, float(np.max(np.abs(Hr)))):
            return None
    n = model.n
    parent = ref.parent
    sigma = np.zeros(n)
    beta = np.zeros((n, n))
    upper = 0.0
    for k in range(n):
        I = ref.inertia[k]
        Mk = np.block([[I, np.zeros((3, 3))], [np.zeros((3, 3)), ref.mass[k] * np.eye(3)]])
        w, V = np.linalg.eigh(Mk)
        half = V @ np.diag(np.sqrt(np.maximum(w, 0))) @ V.T
        a = ref.axes[k]
        d = (
            np.concatenate([a, np.cross(a, ref.com[k])])
            if ref.types[k] is JointType.REVOLUTE
            else np.concatenate([np.zeros(3), a])
        )
        sigma[k] = float(np.linalg.norm(half @ d))
        if sigma[k] <= 0:
            return None
        top = max(float(w.max()), 0.0)
        upper += top * float(np.dot(d, d))
        path = [k]  # k, λ(k), λ(λ(k)), …: the joints link k's velocity depends on
        while parent[path[-1]] >= 0:
            path.append(parent[path[-1]])
        for pos, j in enumerate(path[1:], start=1):
            between = path[:pos]  # the joints after j on the way to link k
            if any(ref.types[i] is JointType.PRISMATIC and model.limits[i] is None for i in between):
                return None  # an unbounded prismatic joint between them: no distance bound
            reach = sum(float(np.linalg.norm(ref.xyz[i])) for i in between) + float(np.linalg.norm(ref.com[k]))
            reach += sum(
                abs(v) for i in between if ref.types[i] is JointType.PRISMATIC for v in (model.limits[i] or (0.0, 0.0))
            )
            beta[k, j] = math.sqrt(top) * math.sqrt(1.0 + reach**2)
            upper += top * (1.0 + reach**2)
    G = np.zeros((n, n))
    for k in range(n):
        G[k, k] = 1.0 / sigma[k]
        for i in range(k):
            G[k, i] = sum(beta[k, j] * G[j, i] for j in range(i, k)) / sigma[k]
    lower = 1.0 / float(np.linalg.norm(G, 2)) ** 2
    return lower * (1 - 1e-9), upper * (1 + 1e-9)
