"""An adaptive sliding-mode balance controller whose sliding surface comes from the linearization.

The paper's AVSC slides on s1 = e1' + k1 e1, s2 = e2' + k2 e2: for these non-minimum-phase systems the
motion on that surface is unstable (README, "Controllers and the paper's claims"). Here one surface
s = c·x̃, x̃ = (wrap(q − r), q') (2n), is chosen so that the motion on it is stable, and the paper's
structure is kept: adaptive estimates δ̂ of the uncertainty bound and an adaptive switching gain ξ.

Surface (Ackermann and Utkin's formula): for the linearization x̃' = A x̃ + B u at the set point and 2n − 1
chosen stable poles p_i, c = e_{2n}ᵀ [B, AB, …, A^{2n−1}B]⁻¹ Π(A − p_i I), scaled so that cB = 1. With the
equivalent control the motion on s = 0 then has exactly the eigenvalues p_i (tested); p_i are the
closed-loop poles of the LQR at the set point without its fastest real one.

Control (m = 1): along the nominal model ṡ = a(x) + b(x) u, a = c_q q' − c_v H⁻¹ n, b = c_v H⁻¹ B,
n = C q' + G + F, and

    u = (−a − k s − ρ sat(s/ε)) / b,   ρ = (δ̂ᵀQ(x) + σ*|a + k s|) / (1 − σ*) + ξ,   Q(x) = (1, q'ᵀq'),
    δ̂_i' = Γ_i |s| Q_i − λ δ̂_i,   ξ' = γ |s| − λ ξ   (δ̂, ξ ≥ 0).

Stability argument. On the true plant ṡ = a_t + b_t u. Write a_t = a + α, b_t = b (1 + β). If, over the
parameter box and the state region, |α| ≤ δ*ᵀQ(x) and |β| ≤ σ* < 1 (``verify`` certifies δ*, σ*), then
ṡ = −k s − ρ sgn s + w with |w| ≤ δ*ᵀQ + σ*(|a + k s| + ρ) outside the boundary layer (|s| ≥ ε).
With V = ½ s² + Σ (δ̂_i − δ*_i)² / (2Γ_i) and λ = 0,

    V' ≤ −k s² − |s|[(1 − σ*) ρ − δ*ᵀQ − σ*|a + k s|] + (δ̂ − δ*)ᵀ |s| Q = −k s² − (1 − σ*) ξ |s| ≤ −k s²,

so s is bounded and square integrable, δ̂ bounded, and s → 0 (Barbalat: ṡ is bounded in the region);
in the boundary layer s stays O(ε). On s = 0 the linearized motion has the stable eigenvalues p_i,
so the equilibrium is locally asymptotically stable (practically, to O(ε), with the boundary layer and
with leakage λ > 0, which keeps the estimates bounded under noise at the price of an O(λ) residual).
The region of validity is the certified state region; nothing is claimed outside it.

Choosing the poles. With cB = 1 fixed, the sliding polynomial's coefficients are linear in c (for n = 2,
c_vᵀg = 1 and −c_vᵀ adj(K₂₁) g = the coefficient of s, g = H⁻¹B, K₂₁ = −H⁻¹∂G/∂q at the set point): fast
sliding poles make c_v long and nearly orthogonal to g, so b = c_v H⁻¹B is a small difference of large
terms and its relative error β under parameter errors grows. ``pole_scale`` κ multiplies the LQR's poles:
on the acrobot (±20 % masses and inertias, angle errors ≤ 0.3 rad, sampled) max |β| is 0.83 at κ = 1 and
0.24 at κ = 0.3, the floor set by H's own uncertainty. The price: a slower motion on the surface,
whose static line c_q·e = 0 turns towards the curve where gravity on the passive joint vanishes (README,
the acrobot's sliding-mode results: certified at κ = 0.3, and failing there). The motion on s = 0 is the true
plant's: fixed c, perturbed A. Nominally fast LQR poles can slow at a corner of the parameter box (the acrobot's
tuned surface: −2.03 → −0.66 /s at light first and heavy second links), so ``poles`` may also be given directly,
chosen for the slowest corner (the acrobot's profile: (−3, −3, −3), every corner of ±10 % at −1.31 /s or faster,
σ* still certified).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp

from underact.derive.controllers.law import ASMCSettings, Clamp, ControllerFamily, ControllerLaw, reference_symbols
from underact.derive.controllers.lqr import _check_equilibrium, lqr_gain, state_error
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.numeric import linearization
from underact.derive.resolve import exact


def sliding_poles(closed_loop: np.ndarray) -> np.ndarray:
    """2n − 1 poles from the 2n of a stable closed loop: all but the fastest real one (a fastest complex pair
    is replaced by its real part, twice, before that one is dropped)."""
    poles = sorted(closed_loop, key=lambda p: -abs(p))
    real = [p for p in poles if abs(p.imag) < 1e-9]
    if real:
        poles.remove(real[0])
        return np.array(poles)
    fastest = poles[0]
    rest = [p for p in poles if abs(p - fastest) > 1e-12 and abs(p - np.conj(fastest)) > 1e-12]
    return np.array([complex(fastest.real), *rest])


def ackermann_surface(A: np.ndarray, B: np.ndarray, poles: Sequence[complex] | np.ndarray) -> np.ndarray:
    """c (2n,) with cB = 1 whose sliding motion has the eigenvalues ``poles`` (2n − 1)."""
    n2 = A.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n2)])
    if np.linalg.matrix_rank(ctrb) < n2:
        raise ModelError("the linearization is not controllable: no sliding surface places its poles", field="q_eq")
    coeffs = np.real(np.poly(poles))  # Π(λ − p_i), degree 2n − 1
    P = sum(c * np.linalg.matrix_power(A, len(coeffs) - 1 - i) for i, c in enumerate(coeffs))
    e_last = np.linalg.solve(ctrb.T, np.eye(n2)[:, -1])
    c = e_last @ P
    cB = float(c @ B[:, 0])
    if abs(cB) < 1e-12:
        raise ModelError("the sliding surface is parallel to the input (cB = 0)", field="q_eq")
    return c / cB


@dataclass(frozen=True)
class CornerPoles:
    """Real sliding poles chosen for the corners of a parameter box (:func:`corner_poles`).

    poles [1/s] (2n − 1); slowest: the largest real part of the motion on s = 0 over the corners [1/s];
    input_gain_spread: max |c·B_t − 1| over the corners at the set point (cB = 1 nominally); corners: how many.
    """

    poles: tuple[float, ...]
    slowest: float
    input_gain_spread: float
    corners: int


CORNER_POLE_FACTORS = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)  # × the fastest open-loop pole's rate
MAX_BOX_CORNERS = 1024  # 10 perturbed parameters


def _sliding_motion(A: np.ndarray, B: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The 2n − 1 eigenvalues of the motion on c·x̃ = 0 with the equivalent control: the roots of
    det(λI − (I − B c/(cB)) A) / λ (the factor λ is the direction across the surface)."""
    motion = (np.eye(A.shape[0]) - np.outer(B[:, 0], c) / float(c @ B[:, 0])) @ A
    return np.roots(np.poly(motion)[:-1])


def corner_poles(
    model: DerivedModel,
    q_eq: Sequence[float],
    box: Mapping[str, float],
    spread_limit: float = 0.5,
    factors: Sequence[float] = CORNER_POLE_FACTORS,
) -> CornerPoles:
    """Real sliding poles for which the motion on the surface stays fastest at the worst corner of ``box``.

    The motion on s = c·x̃ = 0 is the true plant's (c fixed, A and B perturbed), so nominal poles can slow at a
    corner (module docstring). Over every non-increasing (2n − 1)-tuple of −f·ω, f in ``factors``, ω the fastest
    unstable open-loop rate at (q_eq, 0) [1/s], the surface c of those poles (nominal model) is judged at the
    2^k corners of box {parameter: relative ±}: the slowest corner pole (the largest real part), and the spread of
    the input gain c·B_t (the σ* a certificate will need is at least this); the tuple with the fastest slowest
    pole among those whose spread is ≤ spread_limit wins (ties: the smaller spread).
    """
    _check_equilibrium(model, q_eq)
    nominal = {str(k): float(v) for k, v in model.parameter_values().items()}
    for name, rel in box.items():
        if name not in nominal or not (math.isfinite(rel) and 0 < rel < 1):
            raise ModelError(
                "a corner box names the model's parameters with a relative ± in (0, 1)",
                field=f"controller.sliding_poles.box.{name}",
                value=rel,
                hint=", ".join(nominal),
            )
    if not box or 2 ** len(box) > MAX_BOX_CORNERS:
        raise ModelError(
            f"a corner box perturbs 1 to {int(math.log2(MAX_BOX_CORNERS))} parameters",
            field="controller.sliding_poles.box",
            value=sorted(box),
        )
    A0, B0, _ = linearization(model, q_eq)
    corners = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(box)):
        values = dict(nominal)
        for s, (name, rel) in zip(signs, box.items()):
            values[name] = nominal[name] * (1 + s * rel)
        corner = replace(model, parameter_sets={**model.parameter_sets, "corner": values}, active_set="corner")
        A, B, _ = linearization(corner, q_eq)
        corners.append((A, B))
    rate = max(float(np.max(np.linalg.eigvals(A0).real)), 1e-3)
    best: CornerPoles | None = None
    for combo in itertools.combinations_with_replacement(sorted(factors), 2 * model.n - 1):
        poles = tuple(-float(f) * rate for f in combo)
        try:
            c = ackermann_surface(A0, B0, poles)
        except ModelError:
            continue
        spread = max(abs(float(c @ B[:, 0]) - 1) for _, B in corners)
        slowest = max(float(np.max(_sliding_motion(A, B, c).real)) for A, B in corners)
        if spread > spread_limit:
            continue
        if best is None or (slowest, spread) < (best.slowest, best.input_gain_spread):
            best = CornerPoles(poles, slowest, spread, len(corners))
    if best is None:
        raise ModelError(
            f"no sliding poles keep the input gain's spread over the box's corners within {spread_limit:g}",
            field="controller.sliding_poles.spread_limit",
            value=spread_limit,
            hint="a smaller box, or a larger spread_limit (below 1: the certificate needs σ* < 1)",
        )
    return best


def asmc(
    model: DerivedModel,
    q_eq: Sequence[float],
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    k: float = 5.0,
    epsilon: float = 0.05,
    gamma: tuple[float, float] = (1.0, 0.1),
    gamma_xi: float = 0.1,
    leakage: float = 0.01,
    sigma_star: float = 0.3,
    u_max: float | None = None,
    pole_scale: float = 1.0,
    poles: Sequence[float] | None = None,
) -> ControllerLaw:
    """The adaptive sliding-mode balance law at (q_eq, 0) (module docstring); Q, R: the LQR whose closed-loop
    poles give the sliding poles; k [1/s], epsilon [surface units], gamma (Γ_1, Γ_2), gamma_xi, leakage λ [1/s],
    sigma_star σ* ∈ [0, 1): the certified bound of the relative input-gain error; pole_scale κ ∈ (0, 1]: the
    sliding poles are κ times the LQR's (module docstring, "Choosing the poles"); poles: the 2n − 1 sliding poles
    [1/s] given directly (real, < 0; Q, R and pole_scale are then not used), e.g. chosen so that the motion on the
    surface stays fast at every corner of a parameter box (README, the acrobot's sliding-mode results)."""
    _check_settings(model, sigma_star, pole_scale)
    c_num, chosen = _surface(model, q_eq, Q, R, poles, pole_scale)
    n2 = 2 * model.n
    point = tuple(float(v) for v in q_eq)
    x = list(model.coordinates) + list(model.velocities)
    r = reference_symbols(model)
    cs = [sp.Symbol(f"c_{j + 1}") for j in range(n2)]
    ks, eps, g1, g2, gx, lam, sig = sp.symbols("k_s epsilon Gamma_1 Gamma_2 gamma_xi leakage sigma_star")
    d1, d2, xi = sp.symbols("delta1_hat delta2_hat xi")
    s, a, b = _surface_terms(model, cs, r)
    basis = [sp.Integer(1), sum((v**2 for v in model.velocities), sp.Integer(0))]
    rho = (d1 * basis[0] + d2 * basis[1] + sig * sp.Abs(a + ks * s)) / (1 - sig) + xi
    sat = sp.Piecewise((1, s > eps), (-1, s < -eps), (s / eps, True))
    u = (-a - ks * s - rho * sat) / b
    dc = sp.Matrix(
        [g1 * sp.Abs(s) * basis[0] - lam * d1, g2 * sp.Abs(s) * basis[1] - lam * d2, gx * sp.Abs(s) - lam * xi]
    )
    gains = {str(cs[j]): float(c_num[j]) for j in range(n2)}
    named = (k, epsilon, gamma[0], gamma[1], gamma_xi, leakage, sigma_star)
    gains.update(dict(zip(("k_s", "epsilon", "Gamma_1", "Gamma_2", "gamma_xi", "leakage", "sigma_star"), named)))
    for name, v in gains.items():
        if not math.isfinite(v) or (name in ("k_s", "epsilon") and v <= 0):
            raise ModelError("gain must be finite (k_s, epsilon > 0)", field=f"controller.gains.{name}", value=v)
    return ControllerLaw(
        name="asmc",
        family=ControllerFamily.ASMC,
        model=model,
        x=x,
        r=r,
        c=[d1, d2, xi],
        k=[*cs, ks, eps, g1, g2, gx, lam, sig],
        u=sp.Matrix([u]),
        dc=dc,
        gains=gains,
        c0={"delta1_hat": 0.0, "delta2_hat": 0.0, "xi": 0.0},
        adaptive_states=("delta1_hat", "delta2_hat"),
        clamps=[Clamp(0, 0.0, None), Clamp(1, 0.0, None), Clamp(2, 0.0, None)],
        u_max=u_max,
        outputs={"s": s, "rho": rho},
        description=(
            f"adaptive sliding mode at q = {list(q_eq)}: s = c·x̃ with sliding poles "
            f"{', '.join(f'{p.real:.3g}{p.imag:+.3g}j' for p in chosen)}, σ* = {sigma_star:g}"
        ),
        settings=ASMCSettings(
            point, tuple(float(v) for v in c_num), tuple(complex(p) for p in chosen), sigma_star, pole_scale
        ),
        reference=point,
    )


def _check_settings(model: DerivedModel, sigma_star: float, pole_scale: float) -> None:
    if model.m != 1:
        raise ModelError("the adaptive sliding-mode law is written for one input", field="model", value=model.name)
    if not 0 <= sigma_star < 1:
        raise ModelError("sigma_star must be in [0, 1)", field="controller.gains.sigma_star", value=sigma_star)
    if not (math.isfinite(pole_scale) and 0 < pole_scale <= 1):
        raise ModelError(
            "pole_scale must be in (0, 1]",
            field="controller.pole_scale",
            value=pole_scale,
            hint="1 keeps the LQR's poles; smaller values slow the sliding motion and make the input gain robust",
        )


def _surface(
    model: DerivedModel,
    q_eq: Sequence[float],
    Q: np.ndarray | None,
    R: np.ndarray | None,
    poles: Sequence[float] | None,
    pole_scale: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(c (2n,), the 2n − 1 sliding poles): given, or κ times the LQR's closed-loop poles'; cB = 1."""
    _check_equilibrium(model, q_eq)
    A, B, _ = linearization(model, q_eq)
    K, _ = lqr_gain(model, q_eq, Q, R)
    if poles is not None:
        if len(poles) != 2 * model.n - 1 or not all(math.isfinite(p) and p < 0 for p in poles):
            raise ModelError(
                f"sliding poles must be {2 * model.n - 1} real numbers < 0 [1/s]",
                field="controller.sliding_poles",
                value=list(poles),
            )
        chosen = np.array([complex(p) for p in poles])
    else:
        chosen = pole_scale * sliding_poles(np.linalg.eigvals(A - B @ K))
    return ackermann_surface(A, B, chosen), chosen


def _surface_terms(
    model: DerivedModel, cs: Sequence[sp.Symbol], r: Sequence[sp.Symbol]
) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(s, a, b) with s = c·x̃ and s' = a + b u on the model at its parameter values: a = c_q q' − c_v H⁻¹ n,
    b = c_v H⁻¹ B."""
    n, n2 = model.n, 2 * model.n
    values = {p: exact(v) for p, v in model.parameter_values().items()}
    H = model.H.xreplace(values)
    nvec = (model.C * sp.Matrix(model.velocities) + model.G + model.F).xreplace(values)
    Bvec = sp.Matrix([1 if i == model.actuated[0] else 0 for i in range(n)])
    Hinv = H.inv() if n == 2 else H.adjugate() / H.det()
    drift = -(Hinv * nvec)
    gain = Hinv * Bvec
    e = state_error(model, r)
    s = sum((cs[j] * e[j] for j in range(n2)), sp.Integer(0))
    a = sum((cs[j] * model.velocities[j] for j in range(n)), sp.Integer(0)) + sum(
        (cs[n + j] * drift[j] for j in range(n)), sp.Integer(0)
    )
    b = sum((cs[n + j] * gain[j] for j in range(n)), sp.Integer(0))
    return s, a, b
