"""The adaptive variable structure controller of the paper: general form (2.11)–(2.16) and its instances.

With e = q − q_d (constant set point), s1 = e1' + k1 e1 (actuated), s2 = e2' + k2 e2 (passive):

    τ  = −k3 s1 − sgn(s1) Σ δ^i Qi − sgn(s1) ‖s2‖ |ξ| − k5 · (sgn(s1) ‖s2‖  |  s2)      (2.11), (3.11) | (4.6)
    z' = −(2n/(2n+1)) (k4 ‖s2‖² + ‖s2‖ Σ σ^j Qj),   ξ = z^((2n+1)/(2n)),  z ≥ 0        (2.12) exactly
                                                              (README, paper errata: numerical facts)
    δ^i' = Γai ‖s1‖ Qi,    σ^j' = Γbj ‖s2‖ Qj  (or ‖s1‖ as printed in (2.16))           (2.15)–(2.16)

z = ξ^(2n/(2n+1)) is ξ's exact substitute: ξ' as printed is not Lipschitz at ξ = 0, z' is.
Options a practitioner needs: a boundary layer (sat or tanh of s/ε) instead of sgn,
actuator saturation, leakage (−λ·estimate) or projection of the estimates onto [0, max].
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass

import sympy as sp

from underact.derive.controllers.law import (
    AVSCSettings,
    Clamp,
    ControllerFamily,
    ControllerLaw,
    Switching,
    norm,
    reference_symbols,
    switch,
)
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel


class SigmaLaw(str, enum.Enum):
    """Which sliding variable drives σ^' (README, paper erratum 2)."""

    S2 = "s2"  # ‖s2‖, as the proof and (3.15)–(3.17) use (default)
    S1 = "s1"  # ‖s1‖, as printed in (2.16)


class K5Term(str, enum.Enum):
    """The last term of the control law."""

    SGN_S1_NORM_S2 = "sgn_s1_norm_s2"  # −k5 sgn(s1) ‖s2‖, (2.11)/(3.11)
    S2 = "s2"  # −k5 s2, (4.6)


class BoundingBasis(str, enum.Enum):
    """The bounding functions Q of (2.10), in the velocities and the errors e = q − q_d.

    PAPER: the forms of (3.9)/(4.5), generalized: W1 {Σq'², Σe², 1}, W2 {Σq'², Σe_act², 1}
    (sufficient where c22 = 0, as for the Pendubot and the Furuta pendulum).
    GENERAL: {Σq'², Σe², 1} for both rows (the passive row may need e_passive²).
    """

    PAPER = "paper"
    GENERAL = "general"

    def functions(self, model: DerivedModel) -> tuple[list[sp.Expr], list[sp.Expr]]:
        """(Q for W1φ1, Q for W2φ2) as expressions in ``<q>_dot`` and ``e_<q>``."""
        v2 = sum((v**2 for v in model.velocities), sp.Integer(0))
        e = error_symbols(model)
        e2 = sum((x**2 for x in e), sp.Integer(0))
        if self is BoundingBasis.PAPER:
            e_act = sum((e[i] ** 2 for i in model.actuated), sp.Integer(0))
            return [v2, e2, sp.Integer(1)], [v2, e_act, sp.Integer(1)]
        return [v2, e2, sp.Integer(1)], [v2, e2, sp.Integer(1)]


def error_symbols(model: DerivedModel) -> list[sp.Symbol]:
    """e_<coordinate> = coordinate − set point, one per coordinate."""
    return [sp.Symbol(f"e_{q}") for q in model.coordinates]


@dataclass(frozen=True)
class AVSCOptions:
    """Choices of the AVSC; the defaults follow the paper with the errata's corrections.

    n_root: the positive integer n of (2.12).
    switching / epsilon: sgn or a boundary layer of width ε [same unit as s].
    u_max: actuator limit [N·m]; None for none.
    leakage: λ ≥ 0 of the σ-modification −λ·estimate added to every adaptation law.
    projection_max: estimates kept in [0, projection_max] (None: only ≥ 0 is not enforced).
    """

    n_root: int = 1
    sigma_law: SigmaLaw = SigmaLaw.S2
    k5_term: K5Term = K5Term.SGN_S1_NORM_S2
    switching: Switching = Switching.SIGN
    epsilon: float = 0.05
    u_max: float | None = None
    leakage: float = 0.0
    projection_max: float | None = None


def _check_options(model: DerivedModel, options: AVSCOptions) -> None:
    if model.fully_actuated:
        raise ModelError("the AVSC needs at least one passive joint", field="model", value=model.name)
    if not isinstance(options.n_root, int) or options.n_root < 1:
        raise ModelError("n must be a positive integer", field="options.n_root", value=options.n_root)
    if options.switching is not Switching.SIGN and not options.epsilon > 0:
        raise ModelError("boundary-layer width must be positive", field="options.epsilon", value=options.epsilon)
    if options.k5_term is K5Term.S2 and len(model.actuated) != len(model.passive):
        raise ModelError(
            "the −k5 s2 term needs as many actuated as passive joints",
            field="options.k5_term",
            value=options.k5_term.value,
        )


def avsc(
    model: DerivedModel,
    basis: BoundingBasis = BoundingBasis.GENERAL,
    options: AVSCOptions = AVSCOptions(),
    gains: Mapping[str, float] | None = None,
    name: str = "avsc",
) -> ControllerLaw:
    """The general AVSC (2.11)–(2.16) for ``model`` with the bounding functions of ``basis``.

    basis: Qi and Qj (see :class:`BoundingBasis`; e = q − q_d).
    gains: defaults for k1…k5, Gamma_a1…, Gamma_b1… (missing ones default to 1).
    """
    basis_w1, basis_w2 = basis.functions(model)
    _check_options(model, options)
    a, p = list(model.actuated), model.passive
    q, qd = model.coordinates, model.velocities
    ref = reference_symbols(model)
    e = [qi - ri for qi, ri in zip(q, ref)]
    e_names = {sp.Symbol(f"e_{qi}"): ei for qi, ei in zip(q, e)}
    Q1 = [sp.sympify(Qi).xreplace(e_names) for Qi in basis_w1]
    Q2 = [sp.sympify(Qj).xreplace(e_names) for Qj in basis_w2]
    k1, k2, k3, k4, k5 = sp.symbols("k1 k2 k3 k4 k5")
    Ga = [sp.Symbol(f"Gamma_a{i + 1}") for i in range(len(Q1))]
    Gb = [sp.Symbol(f"Gamma_b{j + 1}") for j in range(len(Q2))]
    delta = [sp.Symbol(f"delta{i + 1}_hat") for i in range(len(Q1))]
    sigma = [sp.Symbol(f"sigma{j + 1}_hat") for j in range(len(Q2))]
    z = sp.Symbol("z")  # ξ^(2n/(2n+1))
    n = options.n_root
    s1 = [qd[i] + k1 * e[i] for i in a]
    s2 = [qd[i] + k2 * e[i] for i in p]
    n_s1, n_s2 = norm(s1), norm(s2)
    eps = sp.Float(options.epsilon) if options.switching is not Switching.SIGN else sp.Integer(1)
    sg = [switch(s, options.switching, eps) for s in s1]
    xi = sp.Max(z, 0) ** sp.Rational(2 * n + 1, 2 * n)  # z ≥ 0 is kept by a clamp; Max guards round-off
    dQ = sum((d * Qi for d, Qi in zip(delta, Q1)), sp.Integer(0))
    u = []
    for k, s in enumerate(s1):
        last = k5 * sg[k] * n_s2 if options.k5_term is K5Term.SGN_S1_NORM_S2 else k5 * s2[k]
        u.append(-k3 * s - sg[k] * dQ - sg[k] * n_s2 * xi - last)
    sQ = sum((sj * Qj for sj, Qj in zip(sigma, Q2)), sp.Integer(0))
    dz = -sp.Rational(2 * n, 2 * n + 1) * (k4 * n_s2**2 + n_s2 * sQ)
    drive_sigma = n_s2 if options.sigma_law is SigmaLaw.S2 else n_s1
    lam = sp.Float(options.leakage) if options.leakage else sp.Integer(0)
    d_delta = [G * n_s1 * Qi - lam * d for G, Qi, d in zip(Ga, Q1, delta)]
    d_sigma = [G * drive_sigma * Qj - lam * s for G, Qj, s in zip(Gb, Q2, sigma)]
    c = delta + sigma + [z]
    clamps = [Clamp(len(c) - 1, 0.0, None, saturating_use=True)]
    if options.projection_max is not None:
        clamps += [Clamp(i, 0.0, options.projection_max) for i in range(len(delta) + len(sigma))]
    g = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "k4": 1.0, "k5": 1.0}
    g.update({str(s): 1.0 for s in Ga + Gb})
    for key, v in (gains or {}).items():
        if key not in g:
            raise ModelError("unknown gain", field=f"gains.{key}", value=v, hint=f"gains: {', '.join(g)}")
        g[key] = float(v)
    outputs = {f"s1_{k + 1}": s for k, s in enumerate(s1)}
    outputs.update({f"s2_{k + 1}": s for k, s in enumerate(s2)})
    outputs["xi"] = xi
    return ControllerLaw(
        name=name,
        family=ControllerFamily.AVSC,
        model=model,
        x=list(q) + list(qd),
        r=ref,
        c=c,
        k=[k1, k2, k3, k4, k5] + Ga + Gb,
        u=sp.Matrix(u),
        dc=sp.Matrix(d_delta + d_sigma + [dz]),
        gains=g,
        c0={str(s): 0.0 for s in c},
        clamps=clamps,
        u_max=options.u_max,
        outputs=outputs,
        settings=AVSCSettings(options, basis, len(delta), len(sigma)),
        adaptive_states=tuple(str(v) for v in delta + sigma),
        exercised_c0={str(z): 1.0},  # ξ = 1: off the root's kink at z = 0
        description=f"AVSC (2.11)–(2.16), n = {n}, σ-law ‖{options.sigma_law.value}‖, last term "
        f"{options.k5_term.value}, "
        f"switching {options.switching.value}"
        + (f" ε = {options.epsilon:g}" if options.switching is not Switching.SIGN else ""),
    )


def designed_avsc(
    model: DerivedModel,
    options: AVSCOptions | None = None,
    gains: Mapping[str, float] | None = None,
    name: str = "avsc",
) -> ControllerLaw:
    """The model's own AVSC: its profile's design (basis, gains, options: for the Pendubot and the Furuta
    pendulum the paper's, (3.9)–(3.17) and (4.5)–(4.7)), else the general basis with unit gains.

    options: replace the design's options whole (None: the design's); gains: applied over the design's.
    """
    design = model.profile.avsc
    basis = design.basis if design is not None else BoundingBasis.GENERAL
    chosen = options if options is not None else (design.options if design is not None else AVSCOptions())
    designed = dict(design.gains) if design is not None else {}
    return avsc(model, basis, chosen, {**designed, **(gains or {})}, name=name)
