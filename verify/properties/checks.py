"""The property checks of ``underact verify``: written once, run on every model.

Each check takes a :class:`Context` (the model and the options) and returns a
:class:`CheckResult`. ``status`` is a :class:`~underact.verify.status.Status`; a FAIL of any check makes
``underact verify`` exit non-zero. ``method`` says how the verdict was reached (exact
symbolic, certified numeric, sampled), ``detail`` what was found, ``data`` the figures.
"""

from __future__ import annotations

import difflib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import sympy as sp

from underact.derive.controllers.law import ASMCSettings, ControllerLaw
from underact.derive.errors import ModelError, UnderactError
from underact.derive.model import DerivedModel, Model, RecursiveModel, require_closed_form
from underact.derive.resolve import exact
from underact.derive.spec import JointType
from underact.verify.properties.identity import EXACT, time_derivative, zero_tests
from underact.verify.status import Status

PASS, FAIL, WARN = Status.PASS, Status.FAIL, Status.WARN


@dataclass
class CheckResult:
    name: str
    status: Status
    method: str
    detail: str
    seconds: float = 0.0
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "status": self.status,
            "method": self.method,
            "detail": self.detail,
            "seconds": round(self.seconds, 4),
            "data": self.data,
        }


@dataclass
class Context:
    """What the checks need: the model and the user's options.

    set_points: name -> point; default: the model's named set points.
    coriolis: a user-supplied C to check instead of the derived one.
    basis: (W1 basis, W2 basis) for the uncertainty bounds; default: the model's profile's bounding basis.
    """

    model: Model
    set_points: dict[str, dict[str, float]] = field(default_factory=dict)
    explicit_set_point: bool = False
    k1: float | None = None
    k2: float | None = None
    coriolis: sp.Matrix | None = None
    basis: tuple[Sequence[sp.Expr], Sequence[sp.Expr]] | None = None
    parameter_box: float = 0.2
    samples: int = 100_000
    seed: int = 0
    cache: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.set_points:
            self.set_points = dict(self.model.set_points)
            if not self.set_points:
                self.set_points = {"zero": {str(q): 0.0 for q in self.model.coordinates}}

    @property
    def gains(self) -> tuple[float, float]:
        """(k1, k2): the user's, else the sliding gains of the model's AVSC design (its profile), else 1."""
        d = self.model.profile.sliding_gains
        return (self.k1 if self.k1 is not None else d[0], self.k2 if self.k2 is not None else d[1])

    @property
    def angles(self) -> list[sp.Symbol]:
        return self.model.revolute()


def _closed(ctx: Context) -> DerivedModel:
    """The model of a check that proves its identity on the closed form (a RecursiveModel has its own checks)."""
    return require_closed_form(ctx.model, "this check")


def _entry(i: int, j: int) -> str:
    return f"({i + 1},{j + 1})"


def check_symmetry(ctx: Context) -> CheckResult:
    H = _closed(ctx).H
    n = ctx.model.n
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    tests = zero_tests([H[i, j] - H[j, i] for i, j in pairs], ctx.angles)
    bad = [(p, t) for p, t in zip(pairs, tests) if not t.is_zero]
    method = tests[0].method if tests else EXACT
    if bad:
        (i, j), t = bad[0]
        return CheckResult(
            "symmetry",
            FAIL,
            method,
            f"H{_entry(i, j)} − H{_entry(j, i)} = {sp.sstr(t.remainder) if t.remainder is not None else 'non-zero'}",
            data={"entries": [_entry(*p) for p, _ in bad]},
        )
    return CheckResult("symmetry", PASS, method, f"H = Hᵀ identically ({len(pairs)} pairs)")


def check_positive_definite(ctx: Context) -> CheckResult:
    from underact.verify.properties.definiteness import UnboundedDomain, eigen_bounds

    model = _closed(ctx)
    try:
        coords = [q for q in model.coordinates if q in model.H.free_symbols]
        d = len(coords)
        budget = 400_000 if d <= 2 else 60_000
        b = eigen_bounds(model, rel_tol=1e-3 if d <= 2 else 0.5, budget=budget)
    except UnboundedDomain as err:
        return CheckResult("positive_definite", WARN, "not attempted", str(err))
    except (ValueError, ZeroDivisionError, KeyError) as err:
        return CheckResult("positive_definite", WARN, "not attempted", f"no interval enclosure for H: {err}")
    ctx.cache["eigen"] = b
    data = {
        "Q1": b.Q1,
        "Q2": b.Q2,
        "lambda_min": b.lam_min,
        "lambda_max": b.lam_max,
        "q_at_lambda_min": b.q_min,
        "q_at_lambda_max": b.q_max,
        "boxes": b.boxes,
        "domain": b.domain,
    }
    where = ", ".join(f"{k} = {v:.4g}" for k, v in b.q_min.items()) or "every q (H constant)"
    method = (
        "branch and bound (Weyl + second-order Taylor, interval-enclosed second derivatives)"
        if b.coordinates
        else "exact (H constant)"
    )
    if b.lam_min <= 0:
        return CheckResult(
            "positive_definite",
            FAIL,
            method,
            f"H is not positive definite: λmin = {b.lam_min:.6g} at {where}",
            data=data,
        )
    if b.Q1 <= 0:
        from underact.verify.properties.definiteness import chain_lower_bound

        structural = chain_lower_bound(model)
        if structural is not None and structural[0] > 0:
            b.Q1 = structural[0]
            data["Q1"] = b.Q1
            data["Q1_method"] = structural[1]
            return CheckResult(
                "positive_definite",
                PASS,
                structural[1] + "; λmax by " + method,
                f"certified {b.Q1:.4g} ≤ λmin(H) for every q (exact but conservative; branch and bound did not "
                "converge within "
                f"{b.boxes} boxes in {len(b.coordinates)} dimensions); λmin found = {b.lam_min:.6g} at {where}; "
                f"λmax(H) ≤ {b.Q2:.6g} certified",
                data=data,
            )
    if b.Q1 > 0:
        data.setdefault("Q1_method", method)
        return CheckResult(
            "positive_definite",
            PASS,
            method,
            f"certified {b.Q1:.6g} ≤ λmin(H) and λmax(H) ≤ {b.Q2:.6g} over {sorted(b.domain) or 'all q'}; "
            f"λmin = {b.lam_min:.6g} at {where}, λmax = {b.lam_max:.6g}",
            data=data,
        )
    return CheckResult(
        "positive_definite",
        WARN,
        method + ", not converged within its budget",
        f"no positive certified lower bound within {b.boxes} boxes (best {b.Q1:.3g}); λmin found = {b.lam_min:.6g} > 0 "
        f"at {where}, "
        f"λmax ≤ {b.Q2:.6g} certified",
        data=data,
    )


def _coriolis_products_equal(ctx: Context, C_user: sp.Matrix) -> list[tuple[int, Any]]:
    model = _closed(ctx)
    qd = sp.Matrix(model.velocities)
    tests = zero_tests(list(C_user * qd - model.C * qd), ctx.angles)
    return [(i, t) for i, t in enumerate(tests) if not t.is_zero]


def check_skew_symmetry(ctx: Context) -> CheckResult:
    model = _closed(ctx)
    n = model.n
    C = ctx.coriolis if ctx.coriolis is not None else model.C
    which = "user-supplied C" if ctx.coriolis is not None else "derived C (Christoffel)"
    prefix = ""
    data: dict[str, Any] = {"C": which}
    if ctx.coriolis is not None:
        diff = _coriolis_products_equal(ctx, C)
        data["same_C_qdot"] = not diff
        if diff:
            i, t = diff[0]
            term = sp.sstr(t.remainder) if t.remainder is not None else "a non-zero term"
            prefix = f"C q' differs from the model's in row {i + 1} by {term}; "
        else:
            prefix = "C q' equals the model's; "
    Hdot = sp.Matrix(n, n, lambda i, j: time_derivative(model.H[i, j], model.coordinates, model.velocities))
    N = Hdot - 2 * C
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    # skew: every diagonal entry vanishes and every pair (i, j), (j, i) cancels
    tests = zero_tests([N[i, i] if i == j else N[i, j] + N[j, i] for i, j in pairs], ctx.angles)
    method = tests[0].method if tests else EXACT
    bad = [(p, t) for p, t in zip(pairs, tests) if not t.is_zero]
    if bad:
        (i, j), t = bad[0]
        term = sp.sstr(t.remainder) if t.remainder is not None else f"non-zero at {t.witness}"
        what = f"(H' − 2C){_entry(i, i)}" if i == j else f"(H' − 2C){_entry(i, j)} + (H' − 2C){_entry(j, i)}"
        data["entries"] = [_entry(*p) for p, _ in bad]
        data["offending_term"] = term
        return CheckResult(
            "skew_symmetry",
            FAIL,
            method,
            f"{prefix}H' − 2C is not skew-symmetric for the {which}: entry {_entry(i, j)}: {what} = {term} ≠ 0",
            data=data,
        )
    return CheckResult("skew_symmetry", PASS, method, f"{prefix}H' − 2C is skew-symmetric for the {which}", data=data)


def check_energy_balance(ctx: Context) -> CheckResult:
    model = _closed(ctx)
    q, qd, qdd = model.coordinates, model.velocities, model.accelerations
    E = model.T + model.V
    dE = time_derivative(E, q, qd, qdd)
    v = sp.Matrix(qd)
    # along the dynamics B u − F = H q'' + C q' + G, so dE/dt − q'ᵀ(B u − F) is:
    residual = dE - (v.T * (model.H * sp.Matrix(qdd) + model.C * v + model.G))[0, 0]
    t_consistency = model.T - (v.T * model.H * v)[0, 0] / 2
    tests = zero_tests([residual, t_consistency], ctx.angles)
    method = tests[0].method
    if not tests[1].is_zero:
        return CheckResult("energy_balance", FAIL, method, f"T ≠ ½ q'ᵀ H q': remainder {sp.sstr(tests[1].remainder)}")
    if not tests[0].is_zero:
        return CheckResult(
            "energy_balance",
            FAIL,
            method,
            f"dE/dt − q'ᵀ(B u − F) = {sp.sstr(tests[0].remainder) if tests[0].remainder is not None else 'non-zero'} "
            "along the dynamics (expected 0)",
        )
    return CheckResult(
        "energy_balance", PASS, method, "dE/dt = q'ᵀ(B u − F) identically along the dynamics (E = T + V)"
    )


def check_regressor(ctx: Context) -> CheckResult:
    model = _closed(ctx)
    reg = model.regressor
    qd, qdd = sp.Matrix(model.velocities), sp.Matrix(model.accelerations)
    tau = model.H * qdd + model.C * qd + model.G + model.F
    signs = {sp.sign(v): sp.Symbol(f"_s_{v}") for v in model.velocities}  # Coulomb sign as a formal symbol
    full = [(tau[i] - (reg.Y * sp.Matrix(reg.theta))[i]).xreplace(signs) for i in range(model.n)]
    base = [(tau[i] - (reg.Y_base * sp.Matrix(reg.theta_base))[i]).xreplace(signs) for i in range(model.n)]
    tests = zero_tests(full + base, ctx.angles)
    method = tests[0].method
    bad = [i for i, t in enumerate(tests) if not t.is_zero]
    # numeric rank of the base regressor over seeded random states
    rng = np.random.default_rng(ctx.seed)
    x = list(model.coordinates) + list(model.velocities) + list(model.accelerations)
    f = sp.lambdify(x, reg.Y_base, "numpy")
    samples = np.vstack(
        [
            np.asarray(f(*rng.uniform(-2, 2, len(x))), float).reshape(model.n, -1)
            for _ in range(max(20, 3 * len(reg.theta_base)))
        ]
    )
    rank = int(np.linalg.matrix_rank(samples)) if samples.size else 0
    data = {
        "parameters": len(reg.theta),
        "base_parameters": len(reg.theta_base),
        "rank": rank,
        "theta_base": [sp.sstr(t) for t in reg.theta_base],
        "base_method": reg.method,
    }
    if bad:
        i = bad[0] % model.n
        kind = "Y θ" if bad[0] < model.n else "Y_b θ_b"
        return CheckResult("regressor", FAIL, method, f"H q'' + C q' + G + F − {kind} ≠ 0 in row {i + 1}", data=data)
    if rank != len(reg.theta_base):
        return CheckResult(
            "regressor",
            FAIL,
            method,
            f"base regressor has rank {rank} but {len(reg.theta_base)} base parameters",
            data=data,
        )
    return CheckResult(
        "regressor",
        PASS,
        method,
        f"H q'' + C q' + G + F = Y θ identically; {len(reg.theta)} parameter monomials, {len(reg.theta_base)} base "
        f"parameters (rank {rank})",
        data=data,
    )


def input_rank(model: Model) -> tuple[int, CheckResult | None]:
    """(rank B, the underactuation check's WARN for a fully actuated model, else None)."""
    rankB = int(np.linalg.matrix_rank(np.array(model.B.tolist(), dtype=float)))
    if rankB < model.n:
        return rankB, None
    return rankB, CheckResult(
        "underactuation",
        WARN,
        "exact",
        f"rank B = {rankB} = n: the model is fully actuated; the underactuated scheme does not apply",
        data={"rank_B": rankB},
    )


def check_underactuation(ctx: Context) -> CheckResult:
    model = _closed(ctx)
    n = model.n
    rankB, full = input_rank(model)
    if full is not None:
        return full
    eig = ctx.cache.get("eigen")
    parts = [f"rank B = {rankB} < n = {n}"]
    data: dict[str, Any] = {"rank_B": rankB}
    status = PASS
    if eig is not None and eig.Q1 > 0:
        parts.append(f"h22 invertible everywhere: λmin(h22) ≥ λmin(H) ≥ {eig.Q1:.4g} (Cauchy interlacing)")
        method = "exact + certified bound (interlacing)"
    else:
        method = "sampled"
        status = WARN
        parts.append("h22 invertibility not certified (P1 not certified)")
    # coupling h12: where is it singular?
    blocks = model.partition()
    h12 = blocks["h12"]
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    # the coordinates h12 depends on: angles over a turn, displacements over their limits (±1 m without)
    angles = [a for a in model.coordinates if a in h12.free_symbols]
    span = []
    for a in angles:
        i = model.coordinates.index(a)
        if model.joint_types[i] is JointType.REVOLUTE:
            span.append((-math.pi, math.pi))
        else:
            span.append(model.limits[i] or (-1.0, 1.0))
    lo, hi = np.array([s[0] for s in span]), np.array([s[1] for s in span])
    f = sp.lambdify(angles, h12.xreplace(values), "numpy")
    if angles:
        if len(angles) == 1:
            pts = np.linspace(lo[0], hi[0], 3601)[None, :]
        else:
            pts = np.random.default_rng(ctx.seed).uniform(lo[:, None], hi[:, None], (len(angles), 20000))
        vals = []
        for k in range(pts.shape[1]):
            M = np.array(f(*pts[:, k]), dtype=float).reshape(h12.shape)
            vals.append(np.linalg.svd(M, compute_uv=False)[-1])
        sv = np.array(vals)
        scale = float(sv.max()) if sv.size else 1.0
        singular = sv < 1e-6 * max(scale, 1e-300)
        k = int(np.argmin(sv))
        data.update({"sigma_min_h12": float(sv[k]), "at": {str(a): float(pts[j, k]) for j, a in enumerate(angles)}})
        if len(angles) == 1:
            # sign changes of a scalar coupling locate its zeros
            if h12.shape == (1, 1):
                s = np.array([float(np.asarray(f(x)).reshape(-1)[0]) for x in pts[0]])
                idx = np.nonzero(np.sign(s[:-1]) != np.sign(s[1:]))[0]
                g = lambda x: float(np.asarray(f(x)).reshape(-1)[0])  # noqa: E731
                import scipy.optimize  # imported where used: 0.7 s every command would pay

                zeros = np.array([scipy.optimize.brentq(g, pts[0][i], pts[0][i + 1], xtol=1e-12) for i in idx])
                data["h12_zeros"] = [float(z) for z in zeros]
                if zeros.size:
                    parts.append(
                        f"h12 vanishes at {angles[0]} ≈ "
                        + ", ".join(f"{z:.4f}" for z in zeros)
                        + " rad: non-collocated PFL is singular there"
                    )
                else:
                    parts.append(f"h12 non-singular everywhere (min σ = {sv[k]:.4g} at {angles[0]} = {pts[0, k]:.4f})")
        else:
            frac = float(np.mean(singular))
            parts.append(
                f"h12: smallest σ over {pts.shape[1]} sampled configurations {sv[k]:.4g}; singular in {100 * frac:.2f} "
                "% of them"
            )
    else:
        M = np.array(h12.xreplace(values).tolist(), dtype=float)
        s = np.linalg.svd(M, compute_uv=False) if M.size else np.array([0.0])
        parts.append(f"h12 constant, smallest σ = {s[-1]:.4g}")
    return CheckResult("underactuation", status, method, "; ".join(parts), data=data)


def _point_label(name: str, point: Mapping[str, float]) -> str:
    # full precision (repr): a point printed here can be pasted back into --set-point or a model file
    return f"{name} (" + ", ".join(f"{k} = {float(v)!r}" for k, v in point.items()) + ")"


def check_set_point(ctx: Context) -> CheckResult:
    from underact.derive.setpoint import admissible_hint
    from underact.verify.properties.equilibria import admissible_set
    from underact.verify.properties.equilibria import check_set_point as one

    results = [one(ctx.model, p, n) for n, p in ctx.set_points.items()]
    desc = admissible_set(ctx.model)
    parts = [f"admissible set points: {desc}"]
    for r in results:
        parts.append(
            f"{_point_label(r.name, r.point)}: "
            + (
                "admissible, holding torque u = " + ", ".join(f"{u:.4g}" for u in r.torque)
                if r.admissible
                else "NOT admissible, g2(q_d) = "
                + ", ".join(f"{g:.4g}" for g in r.g2)
                + " ≠ 0; "
                + admissible_hint(ctx.model, [r.point[str(q)] for q in ctx.model.coordinates])
            )
        )
    data = {"admissible_set": desc, "points": [r.__dict__ for r in results]}
    ctx.cache["set_points"] = results
    if all(r.admissible for r in results):
        status = PASS
    else:
        status = FAIL if ctx.explicit_set_point else WARN
    how = "evaluated at 30 digits" if isinstance(ctx.model, DerivedModel) else "the traced RNEA, in double"
    return CheckResult("set_point", status, f"exact condition g2(q_d) = 0, {how}", "; ".join(parts), data=data)


def check_controllability(ctx: Context) -> CheckResult:
    from underact.verify.properties.equilibria import check_set_point as one
    from underact.verify.properties.equilibria import linearize

    results = ctx.cache.get("set_points") or [one(ctx.model, p, n) for n, p in ctx.set_points.items()]
    parts, points = [], []
    status = PASS
    for r in results:
        if not r.admissible:
            parts.append(f"{r.name}: not an equilibrium, no linearization")
            continue
        L = linearize(ctx.model, r.point)
        entry = {
            "name": r.name,
            "point": r.point,
            "rank": L.rank,
            "n_states": L.A.shape[0],
            "sigma_min_over_max": L.sigma_min,
            "pbh_margin": L.pbh_margin,
            "controllable": L.controllable,
            "uncontrollable_eigenvalues": [str(z) for z in L.uncontrollable_eigenvalues],
            "A_eigenvalues": [str(z) for z in np.linalg.eigvals(L.A)],
        }
        points.append(entry)
        if L.controllable:
            parts.append(
                f"{_point_label(r.name, r.point)}: controllable (PBH margin {L.pbh_margin:.3g}; ctrb(A, B) σmin/σmax "
                f"{L.sigma_min:.3g}, numerical rank {L.rank}/{L.A.shape[0]})"
            )
        else:
            status = WARN
            eigs = ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in L.uncontrollable_eigenvalues)
            parts.append(
                f"{_point_label(r.name, r.point)}: UNCONTROLLABLE linearization (ctrb(A, B) rank "
                f"{L.rank}/{L.A.shape[0]}, PBH: uncontrollable modes at λ = {eigs}): "
                "no linear feedback can make this point asymptotically stable"
            )
    if not points:
        status = WARN
    return CheckResult(
        "controllability",
        status,
        "python-control ctrb + PBH test at each admissible set point",
        "; ".join(parts) or "no admissible set point",
        data={"points": points},
    )


def check_uncertainty_bounds(ctx: Context) -> CheckResult:
    from underact.verify.properties.bounds import uncertainty_report

    k1, k2 = ctx.gains
    results = ctx.cache.get("set_points")
    point = next((r.point for r in (results or []) if r.admissible), None) or next(iter(ctx.set_points.values()))
    rep = uncertainty_report(_closed(ctx), k1, k2, point, ctx.basis, ctx.parameter_box, ctx.samples, ctx.seed)
    parts, status = [], PASS
    for g, letter in (("W1phi1", "δ"), ("W2phi2", "σ")):
        if g not in rep:
            continue
        entry: dict[str, Any] = rep[g]
        for label in ("nominal", f"box_{ctx.parameter_box:g}"):
            sub = entry[label]
            if sub["constants"] is None:
                status = FAIL
                ce = sub.get("counterexample") or {}
                fam = ce.get("family", [])
                growth = ", ".join(f"‖W‖/ΣQ = {f['ratio_to_sum_of_basis']:.3g}" for f in fam)
                st = fam[-1]["state"] if fam else {}
                parts.append(
                    f"{g} ({label}): basis {entry['basis']} cannot bound term "
                    f"{ce.get('term', sub.get('unbounded_terms'))}; counterexample family at {st}: {growth}"
                )
                continue
            consts = ", ".join(f"{letter}{i + 1}* = {c:.4g}" for i, c in enumerate(sub["constants"]))
            broke = sub["worst_ratio"] > 1 + 1e-9
            if broke:
                status = FAIL
            parts.append(
                f"{g} ({label}): {consts}; worst ratio found {sub['worst_ratio']:.4f} in {sub['samples']} samples + "
                "local optimization" + (" — CERTIFICATE BROKEN" if broke else "")
            )
    method = (
        f"certified term-wise bounds (k1 = {k1:g}, k2 = {k2:g}, set point {point}), "
        "then adversarial sampling + Nelder–Mead"
    )
    return CheckResult("uncertainty_bounds", status, method, "; ".join(parts), data=rep)


BISECTIONS = 5
BISECTION_CELLS = 4000


def check_asmc_bounds(ctx: Context) -> CheckResult:
    """The adaptive sliding-mode balance law's δ*, σ* certified over its design's parameter box (or ±the
    option on every parameter): PASS when its σ* covers the certified one and σ* < 1, WARN when not (with the
    largest fraction of the box that certifies) or when the model has no such law."""
    from underact.verify.properties.asmc_bounds import ANGLE_ERROR, certify_asmc

    model = _closed(ctx)
    method = (
        f"interval arithmetic (outward-rounded, mean-value form) on cells of angle errors ≤ {ANGLE_ERROR} and "
        "sub-boxes of the parameters"
    )
    design = model.profile.sliding_mode
    if ctx.explicit_set_point and ctx.set_points:  # `verify --set-point S`: the law balancing at S
        given = next(iter(ctx.set_points.values()))
        design = replace(design, set_point=None, point=tuple(float(given[str(q)]) for q in model.coordinates))
    box = dict(design.table.parameter_box) or {str(p): ctx.parameter_box for p in model.parameter_symbols}
    try:  # no one-input law at a set point, joint friction, a box naming no parameter: nothing certified
        law = design.build(model, model.profile)[0]
        cert = certify_asmc(law, box)
    except UnderactError as err:
        return CheckResult("asmc_bounds", WARN, method, f"not certified: {err}")
    label = ", ".join(f"{k} ±{v:g}" for k, v in cert.box.items())
    detail = (
        f"{law.name} at {dict(zip(map(str, model.coordinates), _asmc_point(law)))}: over {label}, "
        f"δ* = ({cert.delta_star[0]:.3g}, {cert.delta_star[1]:.3g}), σ* = {cert.sigma_star:.3g} "
        f"(the law's σ* = {cert.law_sigma_star:g})"
    )
    data: dict[str, Any] = {"certificate": cert.as_dict()}
    if cert.valid:
        return CheckResult("asmc_bounds", PASS, method, detail + ": valid", data=data)
    lo, hi = 0.0, 1.0  # a fraction of the box that certifies, by bisection on coarser cells
    for _ in range(BISECTIONS):
        mid = (lo + hi) / 2
        if certify_asmc(law, {k: v * mid for k, v in box.items()}, max_cells=BISECTION_CELLS).valid:
            lo = mid
        else:
            hi = mid
    data["valid_fraction"] = lo
    return CheckResult(
        "asmc_bounds",
        WARN,
        method,
        detail + f": NOT valid (σ* ≥ 1 or above the law's); it certifies on {lo:.0%} of that box "
        f"(bisection on ≤ {BISECTION_CELLS} cells; finer cells may certify more)",
        data=data,
    )


def _asmc_point(law: ControllerLaw) -> list[float]:
    """The sliding-mode law's set point q_eq."""
    settings = law.settings
    assert isinstance(settings, ASMCSettings)
    return [float(v) for v in settings.q_eq]


CHECKS: list[tuple[str, Callable[[Context], CheckResult]]] = [
    ("symmetry", check_symmetry),
    ("positive_definite", check_positive_definite),
    ("skew_symmetry", check_skew_symmetry),
    ("energy_balance", check_energy_balance),
    ("regressor", check_regressor),
    ("underactuation", check_underactuation),
    ("set_point", check_set_point),
    ("controllability", check_controllability),
    ("uncertainty_bounds", check_uncertainty_bounds),
    ("asmc_bounds", check_asmc_bounds),
]


def select_checks(text: str | None) -> list[str] | None:
    """``--only a,b`` -> ["a", "b"], each a check's name (None: every check); else a ModelError with the nearest."""
    if text is None:
        return None
    known = [n for n, _ in CHECKS]
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ModelError("names no check", field="--only", value=text, hint=f"checks: {', '.join(known)}")
    for name in names:
        if name not in known:
            near = difflib.get_close_matches(name, known, n=1)
            raise ModelError(
                "unknown check",
                field="--only",
                value=name,
                hint=(f"did you mean {near[0]!r}? " if near else "") + f"checks: {', '.join(known)}",
            )
    return names


def run_checks(
    ctx: Context, only: Sequence[str] | None = None, progress: Callable[[str, int, int], None] | None = None
) -> list[CheckResult]:
    """Run every check (or those named in ``only``) on ``ctx``; each result carries its time."""
    out = []
    if isinstance(ctx.model, RecursiveModel):  # no closed form: the sampled checks of the generated kernels
        from underact.verify.properties import recursive_checks

        catalogue = recursive_checks.checks()
    else:
        catalogue = CHECKS
    todo = [(n, f) for n, f in catalogue if not only or n in only]
    for k, (name, fn) in enumerate(todo):
        if progress:
            progress(name, k, len(todo))
        t0 = time.perf_counter()
        r = fn(ctx)
        r.seconds = time.perf_counter() - t0
        out.append(r)
    return out
