"""Certified uncertainty bounds of the AVSC (the paper's (2.10)) and attempts to break them.

For a constant set point q_d (q_d' = q_d'' = 0) the paper's (2.9) reads

    Wφ = H(q) K q' + C(q, q') K e − G(q),     e = q − q_d,  K = diag(k1·I_m, k2·I_(n−m))

with rows of the actuated joints forming W1φ1 and those of the passive joints W2φ2. Each
row is a sum of state monomials μ(q', e) (degree ≤ 2) times bounded functions c_μ(q) of
the angles and the parameters. With c̄_μ ≥ |c_μ| (triangle inequality over the harmonics,
parameters at their nominal values or anywhere in a box) and the elementary inequalities

    1 ≤ Q/β,   |x| ≤ (x² + 1)/2,   |x y| ≤ (x² + y²)/2,   x² ≤ Q/α

for basis functions Q = Σ α_v v² + β, we get ‖w‖ ≤ Σ_rows |w_r| ≤ Σ δ*_i Q_i(q', e) for
all states: admissible constants δ* (and σ* for W2φ2). A monomial that no basis function
dominates (e.g. a needed e2² missing) makes the bound impossible; the report gives a state
where the ratio grows without limit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from underact.derive.controllers.avsc import error_symbols
from underact.derive.controllers.law import ControllerLaw
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel, require_closed_form
from underact.derive.resolve import exact
from underact.derive.spec import JointType
from underact.derive.trigpoly import TrigRing, find_atoms


def default_basis(model: DerivedModel) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """The bounding functions of the model's AVSC design (its profile): the paper's (3.9)/(4.5) for its models,
    {Σq'², Σe², 1} for both groups otherwise."""
    return model.profile.bounding_basis.functions(model)


def w_phi(model: DerivedModel, k1: float, k2: float, set_point: Mapping[str, float]) -> sp.Matrix:
    """Wφ of (2.9) for a constant set point, in (q, q', e) with prismatic q replaced by e + q_d."""
    e = error_symbols(model)
    K = sp.diag(*[exact(k1) if i in model.actuated else exact(k2) for i in range(model.n)])
    qd = sp.Matrix(model.velocities)
    W = model.H * K * qd + model.C * K * sp.Matrix(e) - model.G
    prismatic = {
        q: ei + exact(set_point[str(q)])
        for q, ei, t in zip(model.coordinates, e, model.joint_types)
        if t is JointType.PRISMATIC
    }
    return W.xreplace(prismatic) if prismatic else W


@dataclass
class Monomial:
    """A state monomial with the bound of its coefficient in one row group."""

    exponents: dict[sp.Symbol, int]
    coeff_bound: float

    @property
    def degree(self) -> int:
        return sum(self.exponents.values())

    def expr(self) -> sp.Expr:
        return sp.Mul(*[s**k for s, k in self.exponents.items()])


@dataclass
class BoundCertificate:
    """Admissible constants for one row group (W1φ1 or W2φ2)."""

    group: str
    basis: list[sp.Expr]
    constants: list[float] | None  # δ* (or σ*); None if the basis cannot bound the group
    monomials: list[Monomial]
    unbounded: list[Monomial] = field(default_factory=list)
    counterexample: dict[str, object] | None = None


def _basis_form(Q: sp.Expr, state: Sequence[sp.Symbol]) -> tuple[dict[sp.Symbol, float], float] | None:
    """Q = Σ α_v v² + β with α, β ≥ 0 -> ({v: α}, β); anything else -> None."""
    poly = sp.Poly(sp.expand(Q), *state)
    alpha: dict[sp.Symbol, float] = {}
    beta = 0.0
    for monom, c in poly.terms():
        if not c.is_number:
            return None
        c = float(c)
        if sum(monom) == 0:
            beta = c
        elif sum(monom) == 2 and max(monom) == 2:
            alpha[state[monom.index(2)]] = c
        else:
            return None
        if c < 0:
            return None
    return alpha, beta


def _decompose(
    rows: Sequence[sp.Expr],
    model: DerivedModel,
    state: Sequence[sp.Symbol],
    values: Mapping[sp.Symbol, float],
    box: float,
) -> list[Monomial]:
    """Group the rows' terms by state monomial; bound each coefficient (summed over rows)."""
    angles = model.revolute()
    params = list(model.parameters)
    gens = tuple(params) + tuple(state)
    atoms, consts = find_atoms(rows, angles, gens)
    R = TrigRing(tuple(angles), gens, tuple(atoms), tuple(consts))
    np_ = len(params)
    pmax = [abs(values[p]) * (1 + box) for p in params]
    acc: dict[tuple[int, ...], float] = {}
    for row in rows:
        per_row: dict[tuple[int, ...], float] = {}
        t = R.from_sympy(row)
        for _key, coeff in t.items():  # noqa: PERF102 (a TrigPoly has items(), not values())
            for monom, c in coeff.terms():
                smon = tuple(monom[np_ : np_ + len(state)])
                pm = monom[:np_]
                extra = monom[np_ + len(state) :]
                if any(extra):
                    raise ModelError(
                        "uncertainty bounds need coefficients polynomial in the parameters",
                        field="parameters",
                        value=str(coeff),
                        hint="the certificate bounds parameters in a box; use polynomial expressions",
                    )
                mag = abs(float(c)) * math.prod(pmax[i] ** e for i, e in enumerate(pm))
                per_row[smon] = per_row.get(smon, 0.0) + mag
        for smon, mag in per_row.items():
            acc[smon] = acc.get(smon, 0.0) + mag
    out = []
    for smon, mag in acc.items():
        exps = {sym: k for sym, k in zip(state, smon) if k}
        out.append(Monomial(exps, mag))
    return out


def certify_group(
    group: str,
    rows: Sequence[sp.Expr],
    basis: Sequence[sp.Expr],
    model: DerivedModel,
    values: Mapping[sp.Symbol, float],
    box: float = 0.0,
) -> BoundCertificate:
    """Admissible constants for ‖rows‖ ≤ Σ c_i basis_i (see the module docstring)."""
    state = list(model.velocities) + error_symbols(model)
    forms = [_basis_form(Q, state) for Q in basis]
    monos = _decompose(rows, model, state, values, box)
    if any(f is None for f in forms):
        return BoundCertificate(
            group, list(basis), None, monos, [], {"reason": "basis functions must be Σ α v² + β with α, β ≥ 0"}
        )
    consts = [0.0] * len(basis)
    unbounded: list[Monomial] = []

    def best_square(v: sp.Symbol) -> int | None:
        cands = [(f[0].get(v, 0.0), i) for i, f in enumerate(forms) if f and f[0].get(v, 0.0) > 0]  # type: ignore[union-attr]
        return max(cands)[1] if cands else None

    const_i = max(((f[1], i) for i, f in enumerate(forms) if f and f[1] > 0), default=(0.0, None))[1]  # type: ignore[index]
    for mo in monos:
        c = mo.coeff_bound
        if c == 0:
            continue
        vs = list(mo.exponents.items())
        if mo.degree == 0:
            if const_i is None:
                unbounded.append(mo)
                continue
            consts[const_i] += c / forms[const_i][1]  # type: ignore[index]
        elif mo.degree == 1:
            i = best_square(vs[0][0])
            if i is None or const_i is None:
                unbounded.append(mo)
                continue
            consts[i] += c / (2 * forms[i][0][vs[0][0]])  # type: ignore[index]
            consts[const_i] += c / (2 * forms[const_i][1])  # type: ignore[index]
        elif mo.degree == 2:
            if len(vs) == 1:
                i = best_square(vs[0][0])
                if i is None:
                    unbounded.append(mo)
                    continue
                consts[i] += c / forms[i][0][vs[0][0]]  # type: ignore[index]
            else:
                ia, ib = best_square(vs[0][0]), best_square(vs[1][0])
                if ia is None or ib is None:
                    unbounded.append(mo)
                    continue
                consts[ia] += c / (2 * forms[ia][0][vs[0][0]])  # type: ignore[index]
                consts[ib] += c / (2 * forms[ib][0][vs[1][0]])  # type: ignore[index]
        else:
            unbounded.append(mo)
    if unbounded:
        return BoundCertificate(
            group, list(basis), None, monos, unbounded, _counterexample(rows, basis, unbounded[0], model, values, state)
        )
    # outward rounding: the constants are sums of a few doubles
    return BoundCertificate(group, list(basis), [x * (1 + 1e-12) for x in consts], monos)


def _counterexample(
    rows: Sequence[sp.Expr],
    basis: Sequence[sp.Expr],
    mono: Monomial,
    model: DerivedModel,
    values: Mapping[sp.Symbol, float],
    state: Sequence[sp.Symbol],
) -> dict[str, Any]:
    """A state family along which ‖rows‖ / Σ basis grows without bound."""
    sub = {k: exact(v) for k, v in values.items()}
    angles = model.revolute()
    coeff_expr = sp.Integer(0)
    for row in rows:
        coeff_expr = sp.Poly(sp.expand(row), *state).coeff_monomial(mono.expr())
        if coeff_expr != 0:
            break
    coeff = sp.lambdify(angles, coeff_expr.xreplace(sub), "numpy")
    grid = np.linspace(-math.pi, math.pi, 73)
    best_q: dict[str, float] = {}
    if angles:
        mesh = (
            np.array(np.meshgrid(*[grid] * len(angles), indexing="ij")).reshape(len(angles), -1)
            if len(angles) <= 2
            else np.random.default_rng(0).uniform(-math.pi, math.pi, (len(angles), 4000))
        )
        vals = np.abs(np.broadcast_to(np.asarray(coeff(*mesh), float), mesh.shape[1:]))
        k = int(np.argmax(vals))
        best_q = {str(a): float(mesh[j, k]) for j, a in enumerate(angles)}
    f_rows = sp.lambdify(list(angles) + list(state), [r.xreplace(sub) for r in rows], "numpy")
    f_basis = sp.lambdify(list(state), list(basis), "numpy")
    report = []
    # a term of degree > 2 outgrows quadratic bases when all its variables grow together; one of
    # degree ≤ 2 escapes only through a variable the basis lacks: grow the errors, hold the velocities
    together = mono.degree > 2 or all(not s.name.startswith("e_") for s in mono.exponents)
    for scale in (1e1, 1e3, 1e5):
        x = dict.fromkeys(state, 0.0)
        for s in mono.exponents:
            x[s] = scale if (together or s.name.startswith("e_")) else 1.0
        args = [best_q.get(str(a), 0.0) for a in angles] + [x[s] for s in state]
        lhs = float(np.linalg.norm(np.asarray(f_rows(*args), float)))
        qs = [float(v) for v in f_basis(*[x[s] for s in state])]
        report.append(
            {
                "state": {**best_q, **{str(s): x[s] for s in state if x[s]}},
                "norm_w": lhs,
                "basis_values": qs,
                "ratio_to_sum_of_basis": lhs / max(sum(qs), 1e-300),
            }
        )
    return {"term": f"({sp.sstr(coeff_expr)})*{sp.sstr(mono.expr())}", "family": report}


@dataclass
class BreakAttempt:
    worst_ratio: float
    worst_state: dict[str, float]
    samples: int
    optimized_from: int


def try_to_break(
    rows: Sequence[sp.Expr],
    basis: Sequence[sp.Expr],
    constants: Sequence[float],
    model: DerivedModel,
    values: Mapping[sp.Symbol, float],
    set_point: Mapping[str, float],
    box: float = 0.0,
    samples: int = 100_000,
    seed: int = 0,
) -> BreakAttempt:
    """Search hard for a state where ‖rows‖ > Σ constants_i basis_i: seeded sampling, then local optimization."""
    rng = np.random.default_rng(seed)
    params = list(model.parameters)
    angles = model.revolute()
    state = list(model.velocities) + error_symbols(model)
    vars_ = list(angles) + list(state) + params
    f_rows = sp.lambdify(vars_, list(rows), "numpy", cse=True)  # common subexpressions: the rows share most terms
    rhs_expr = sum((exact(c) * Q for c, Q in zip(constants, basis)), sp.Integer(0))
    f_rhs = sp.lambdify(state, rhs_expr, "numpy")
    n = model.n
    qd = np.array([set_point[str(q)] for q in model.coordinates])
    pnom = np.array([values[p] for p in params])

    def draw(N: int) -> np.ndarray:
        q = rng.uniform(-2 * math.pi, 2 * math.pi, (N, n))
        mag = 10.0 ** rng.uniform(-3, 2, (N, n))
        vel = rng.uniform(-1, 1, (N, n)) * mag
        e = q - qd[None, :]
        emag = 10.0 ** rng.uniform(-3, 1, (N, 1))
        pick = rng.random((N, 1)) < 0.5  # half the samples near the set point
        e = np.where(pick, rng.uniform(-1, 1, (N, n)) * emag, e)
        q = e + qd[None, :]
        p = pnom[None, :] * (1 + box * rng.uniform(-1, 1, (N, len(params))))
        ang = q[:, [model.coordinates.index(a) for a in angles]]
        return np.hstack([ang, vel, e, p])

    def ratio(X: np.ndarray) -> np.ndarray:
        cols = [X[:, j] for j in range(X.shape[1])]
        W = np.stack([np.broadcast_to(np.asarray(r, float), (X.shape[0],)) for r in f_rows(*cols)], axis=1)
        s0 = len(angles)
        rhs = np.broadcast_to(np.asarray(f_rhs(*cols[s0 : s0 + len(state)]), float), (X.shape[0],))
        return np.linalg.norm(W, axis=1) / np.maximum(rhs, 1e-300)

    def ratio_at(x: np.ndarray) -> float:
        # one state: the same functions on Python floats (NumPy's per-call cost on length-1 arrays is 20× the work)
        cols = x.tolist()
        w = math.sqrt(sum(float(r) ** 2 for r in f_rows(*cols)))
        s0 = len(angles)
        return w / max(float(f_rhs(*cols[s0 : s0 + len(state)])), 1e-300)

    X = draw(samples)
    r = ratio(X)
    starts = np.argsort(r)[::-1][:4]
    worst, wx = float(r[starts[0]]), X[starts[0]].copy()
    npar = len(params)
    lo_p, hi_p = pnom * (1 - box), pnom * (1 + box)

    def embed(z: np.ndarray, base: np.ndarray) -> np.ndarray:
        x = base.copy()
        x[: x.size - npar] = z[: x.size - npar]
        if box > 0 and npar:
            x[x.size - npar :] = np.clip(z[x.size - npar :], lo_p, hi_p)
        return x

    for idx in starts:
        base = X[idx]
        z0 = base.copy()
        import scipy.optimize  # imported where used: 0.7 s every command would pay

        res = scipy.optimize.minimize(
            lambda z, base=base: -ratio_at(embed(z, base)),
            z0,
            method="Nelder-Mead",
            options={"maxiter": 600, "xatol": 1e-10, "fatol": 1e-12},
        )
        x = embed(res.x, base)
        val = ratio_at(x)
        if val > worst:
            worst, wx = val, x
    names = [str(v) for v in vars_]
    return BreakAttempt(worst, dict(zip(names, map(float, wx))), samples, len(starts))


def uncertainty_report(
    model: DerivedModel,
    k1: float,
    k2: float,
    set_point: Mapping[str, float],
    basis: tuple[Sequence[sp.Expr], Sequence[sp.Expr]] | None = None,
    box: float = 0.2,
    samples: int = 100_000,
    seed: int = 0,
) -> dict[str, Any]:
    """δ*, σ* for nominal parameters and for the ±box parameter box, and the break attempts."""
    t0 = time.perf_counter()
    values = model.parameter_values()
    W = w_phi(model, k1, k2, set_point)
    B1, B2 = basis or default_basis(model)
    groups = {"W1phi1": ([W[i] for i in model.actuated], B1), "W2phi2": ([W[i] for i in model.passive], B2)}
    out: dict[str, object] = {"k1": k1, "k2": k2, "set_point": dict(set_point), "box": box}
    for gname, (rows, Q) in groups.items():
        if not rows:
            continue
        entry: dict[str, object] = {"basis": [sp.sstr(q) for q in Q]}
        for label, b in (("nominal", 0.0), (f"box_{box:g}", box)):
            cert = certify_group(gname, rows, Q, model, values, b)
            sub: dict[str, object] = {"constants": cert.constants}
            if cert.constants is None:
                sub["unbounded_terms"] = [sp.sstr(m.expr()) for m in cert.unbounded]
                sub["counterexample"] = cert.counterexample
            else:
                att = try_to_break(rows, Q, cert.constants, model, values, set_point, b, samples, seed)
                sub["worst_ratio"] = att.worst_ratio
                sub["worst_state"] = att.worst_state
                sub["samples"] = att.samples
            entry[label] = sub
        out[gname] = entry
    out["seconds"] = time.perf_counter() - t0
    return out


def certify_avsc(law: ControllerLaw) -> None:
    """The bounding basis of an AVSC law must bound the model's uncertainty terms (nominal parameters) at the
    law's set point and sliding gains, as ``underact verify`` certifies it; NotCertified with verify's
    counterexample otherwise. A law of another family passes unchecked."""
    from underact.derive.controllers.law import AVSCSettings
    from underact.derive.errors import NotCertified

    if not isinstance(law.settings, AVSCSettings):
        return
    model = require_closed_form(law.model, "the AVSC's uncertainty bounds")
    point = {str(q): v for q, v in zip(model.coordinates, law.reference)}
    k1, k2 = float(law.gains.get("k1", 1.0)), float(law.gains.get("k2", 1.0))
    W = w_phi(model, k1, k2, point)
    B1, B2 = law.settings.basis.functions(model)
    values = model.parameter_values()
    for group, rows, Q in (
        ("W1phi1", [W[i] for i in model.actuated], B1),
        ("W2phi2", [W[i] for i in model.passive], B2),
    ):
        if not rows:
            continue
        cert = certify_group(group, rows, Q, model, values, 0.0)
        if cert.constants is None:
            terms = ", ".join(sp.sstr(m.expr()) for m in cert.unbounded[:4]) or "(see reason)"
            raise NotCertified(
                f"controller {law.name}: the {law.settings.basis.value} bounding basis "
                f"[{', '.join(sp.sstr(q) for q in Q)}] cannot bound {group} of model {model.name} at "
                f"{point}: unbounded terms {terms}; counterexample {cert.counterexample}. "
                "Use --controller lqr, or a model whose uncertainty terms the basis bounds "
                "(underact verify MODEL shows the certificate)"
            )
