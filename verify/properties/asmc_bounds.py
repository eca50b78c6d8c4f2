"""Certified uncertainty bounds δ*, σ* of the adaptive sliding-mode law (derive.controllers.asmc).

Along the law's surface s = c·x̃ the true plant gives ṡ = a_t + b_t u and the nominal model ṡ = a + b u,

    a = c_q q' − c_v H⁻¹ (C q' + G),   b = c_v H⁻¹ B,

so α = a_t − a = c_v (H⁻¹G − H_t⁻¹G_t) + q'ᵀ Γ(q) q' (the Coriolis part is a quadratic form in q') and
β = b_t / b − 1. Over a parameter box Θ (relative ± per parameter) and a state region (each angle error
|q_i − r_i| ≤ e_max, any velocity), interval arithmetic (outward-rounded, :mod:`.interval`) on cells of the
angle box, in the mean-value form (f at the cell's centre plus its derivatives, enclosed by interval automatic
differentiation, times half widths), bounds
c_v(H⁻¹G − H_t⁻¹G_t), each Γ_jk and β; hence for every parameter in Θ and state in the
region

    |α| ≤ δ*_1 + δ*_2 q'ᵀq',   δ*_1 = max |α_G|,  δ*_2 = max ‖Γ‖_F;    |β| ≤ σ*.

The law needs σ* < 1 and its own σ* ≥ the certified one; δ* it estimates online (δ̂), the certificate
shows the bound it estimates exists. Models with friction are not covered (refused).

Perturbation form. α_G, Γ and β vanish at the nominal parameters for every q. Enclosed as written (the
difference of two ratios), interval arithmetic loses that: each ratio's enclosure is wide, and so is their
difference, however small the parameter box. So each parameter p is written p₀ + δ_p and each term as one
fraction whose numerator is expanded in the deviations δ: its zero-order part cancels symbolically and what is
enclosed is O(δ). On the acrobot's sliding-mode law (κ = 0.3, ±5 % on the masses and inertias, 0.3 rad) this
takes σ* from 1.73 to the order of the sampled maximum (README, the sliding-mode section).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, TypeAlias

import numpy as np
import sympy as sp

from underact.derive.controllers.law import ASMCSettings, ControllerLaw
from underact.derive.errors import ModelError
from underact.derive.model import require_closed_form
from underact.derive.resolve import exact
from underact.verify.properties.interval import Interval, enclose, enclose_gradient


@dataclass(frozen=True)
class ASMCCertificate:
    """delta_star (δ*_1 [1/s²·surface], δ*_2 [surface]): |α| ≤ δ*_1 + δ*_2 q'ᵀq'; sigma_star: |β| ≤ σ*; box: the
    relative ± per parameter; angle_error: e_max [rad or m]; cells per coordinate; valid: σ* < 1 and the law's
    σ* covers it."""

    delta_star: tuple[float, float]
    sigma_star: float
    law_sigma_star: float
    box: dict[str, float]
    angle_error: float
    cells: int
    valid: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class _Cells:
    """The batch of cells, their centres, and the enclosures of subexpressions met on each (shared by every
    term: the same cos(q), the same determinant are enclosed once)."""

    cell: Mapping[sp.Symbol, Interval]
    centre: Mapping[sp.Symbol, Interval]
    on_cell_gradient: dict[sp.Basic, Any]  # subexpression -> (enclosure, gradient enclosures) on the cells
    on_centre: dict[sp.Basic, Interval]

    @staticmethod
    def of(cell: Mapping[sp.Symbol, Interval]) -> _Cells:
        centre = {z: Interval.point((iv.lo + iv.hi) / 2) for z, iv in cell.items()}
        return _Cells(cell, centre, {}, {})


def _mean_value_abs(f: sp.Expr, varying: list[sp.Symbol], cells: _Cells) -> Any:
    """max |f| over each cell of a batch by the mean-value form: |f(m)| + Σ_i max|∂f/∂z_i| · (half width of
    z_i), m the cell's centre (f(m) itself enclosed, so rounding is covered); tighter than enclosing f directly
    when the cell is small: the overestimation moves into the derivative, times the width. The derivatives'
    enclosures over the cell come from interval automatic differentiation of f's tree (:func:`enclose_gradient`),
    not from symbolic derivatives (which cost more than the rest of the certificate)."""
    total = enclose(f, cells.centre, cells.on_centre).abs_max()
    for z, df in zip(varying, enclose_gradient(f, cells.cell, varying, cells.on_cell_gradient)):
        if df is not None:
            iv = cells.cell[z]
            total += df.abs_max() * (iv.hi - iv.lo) / 2
    return total


ANGLE_ERROR = 0.3  # [rad or m]: the state region's default half width about the set point
MAX_CELLS = 20_000  # boxes enclosed at once (arrays of this length per subexpression)


Fraction: TypeAlias = tuple[sp.Expr, sp.Expr]
"""(numerator, denominator) of one term; the numerator expanded in the parameters' deviations."""


@dataclass
class _SurfaceTerms:
    """α's gravity part, the Coriolis coefficients Γ_jk and β of one law as fractions, symbolic in q and in the
    deviations δ_p = p − p₀ of the perturbed parameters from their nominal values (module docstring,
    "Perturbation form")."""

    law: ControllerLaw
    deviations: dict[sp.Symbol, sp.Symbol]  # perturbed parameter -> its deviation symbol δ_p
    alpha_G: Fraction
    gamma: list[Fraction]
    beta: Fraction


_TERMS: dict[tuple[int, frozenset[str]], _SurfaceTerms] = {}
"""By the law's id and the perturbed parameters (the law is kept in the entry, so the id stays its own)."""


def _in_deviations(expr: sp.Expr, deviations: list[sp.Symbol]) -> sp.Expr:
    """``expr`` expanded and collected as Σ_k coefficient_k(q) δ^k: the zero-order part in the deviations
    cancels symbolically, and each monomial's coefficient is enclosed as one (tighter than term by term)."""
    if not deviations:
        return sp.expand(expr)
    return sp.Poly(sp.expand(expr), *deviations).as_expr()


def _difference(nominal: Fraction, true: Fraction, deviations: list[sp.Symbol]) -> Fraction:
    """n₀/d₀ − n/d as one fraction whose numerator n₀d − n d₀ is collected in the deviations, so that its
    zero-order part, which is 0 for every q, cancels instead of being enclosed twice."""
    (n0, d0), (nt, dt) = nominal, true
    return _in_deviations(n0 * dt - nt * d0, deviations), d0 * dt


def _surface_terms(law: ControllerLaw, perturbed: frozenset[str]) -> _SurfaceTerms:
    """The law's surface terms for these perturbed parameters, derived once (a bisection over boxes certifies
    the same law often)."""
    cached = _TERMS.get((id(law), perturbed))
    if cached is not None and cached.law is law:
        return cached
    settings = law.settings
    assert isinstance(settings, ASMCSettings)
    model = require_closed_form(law.model, "the sliding-mode law's uncertainty bounds")
    n = model.n
    qd = list(model.velocities)
    nominal = {p: exact(v) for p, v in model.parameter_values().items()}
    deviations = {p: sp.Symbol(f"delta_{p}") for p in nominal if str(p) in perturbed}
    true = {p: nominal[p] + deviations[p] if p in deviations else nominal[p] for p in nominal}
    ds = list(deviations.values())
    c = [exact(v) for v in settings.surface]
    B = sp.Matrix([1 if i == model.actuated[0] else 0 for i in range(n)])
    Cqd = model.C * sp.Matrix(qd)

    def along_surface(v: sp.Matrix) -> sp.Expr:
        return sp.expand(sum((c[n + j] * v[j] for j in range(n)), sp.Integer(0)))

    H_t, H_n = model.H.xreplace(true), model.H.xreplace(nominal)
    adj_t, adj_n = H_t.adjugate(), H_n.adjugate()
    det_t, det_n = sp.expand(H_t.det()), sp.expand(H_n.det())
    # α_G = c_v (H₀⁻¹G₀ − H⁻¹G)
    alpha_G = _difference(
        (along_surface(adj_n * model.G.xreplace(nominal)), det_n),
        (along_surface(adj_t * model.G.xreplace(true)), det_t),
        ds,
    )
    coriolis = sp.expand(
        along_surface(adj_n * Cqd.xreplace(nominal)) * det_t - along_surface(adj_t * Cqd.xreplace(true)) * det_n
    )
    # Γ_jk: the coefficients of q_j' q_k' (functions of q and the deviations)
    gamma = [(_in_deviations(coef, ds), det_n * det_t) for coef in sp.Poly(coriolis, *qd).coeffs() if coef != 0]
    b_t, b_n = along_surface(adj_t * B), along_surface(adj_n * B)
    beta = (_in_deviations(b_t * det_n - b_n * det_t, ds), b_n * det_t)  # b_t/b − 1 = (b_t d₀ − b d)/(b d)
    terms = _SurfaceTerms(law, deviations, alpha_G, gamma, beta)
    if len(_TERMS) > 8:
        _TERMS.clear()
    _TERMS[(id(law), perturbed)] = terms
    return terms


def certify_asmc(
    law: ControllerLaw,
    box: Mapping[str, float],
    angle_error: float = ANGLE_ERROR,
    cells: int = 6,
    splits: int = 4,
    max_cells: int = MAX_CELLS,
) -> ASMCCertificate:
    """δ*, σ* of ``law`` for the parameters within ±box (relative; names of the model's parameters) and angle
    errors within ±angle_error of the law's set point, on cells^n angle cells times splits^p sub-boxes of the
    p perturbed parameters (subdividing shrinks interval arithmetic's overestimation); with many parameters,
    fewer splits so that at most max_cells boxes are enclosed (the certificate stays valid, only coarser)."""
    settings = law.settings
    if not isinstance(settings, ASMCSettings):
        raise ModelError("not an adaptive sliding-mode law", field="controller", value=law.name)
    model = law.model
    if any(f != 0 for f in model.F):
        raise ModelError("the ASMC certificate does not cover friction", field="model", value=model.name)
    names = {str(p): p for p in model.parameter_symbols}
    for name in box:
        if name not in names:
            raise ModelError("names no parameter", field=f"box.{name}", hint=", ".join(names))
    n = model.n
    q = list(model.coordinates)
    values = model.parameter_values()
    terms = _surface_terms(law, frozenset(str(p) for p in values if box.get(str(p), 0.0) > 0))
    alpha_G, gamma, beta = terms.alpha_G, terms.gamma, terms.beta
    # subdivide only the coordinates the expressions depend on (the Furuta's arm angle enters none)
    used = [i for i in range(n) if any(part.has(q[i]) for f in (alpha_G, beta, *gamma) for part in f)]
    perturbed = len(terms.deviations)
    budget = max_cells / cells ** len(used)
    while perturbed and splits > 1 and splits**perturbed > budget:
        splits -= 1
    pieces: list[list[tuple[sp.Symbol, Interval]]] = []
    for p in terms.deviations:  # deviations δ_p ∈ ±rel·|p₀|, split in `splits`
        rel = box[str(p)]
        grid = np.linspace(-abs(values[p]) * rel, abs(values[p]) * rel, splits + 1)
        pieces.append([(p, Interval(float(grid[i]), float(grid[i + 1]))) for i in range(splits)])
    edges = [
        np.linspace(r - angle_error, r + angle_error, (cells if i in used else 1) + 1)
        for i, r in enumerate(settings.q_eq)
    ]
    angle_cells = list(itertools.product(*[range(cells if i in used else 1) for i in range(n)]))
    varying = list(terms.deviations.values()) + q

    def with_gradient(f: Fraction) -> tuple[sp.Expr, list[sp.Symbol]]:
        return f[0] / f[1], [z for z in varying if f[0].has(z) or f[1].has(z)]

    # every (parameter sub-box, angle cell) pair at once: each symbol's interval is an array over them
    pairs = list(itertools.product(itertools.product(*pieces), angle_cells))
    cell: dict[sp.Symbol, Interval] = {}
    for i in range(n):
        lo = np.array([edges[i][index[i]] for _, index in pairs])
        hi = np.array([edges[i][index[i] + 1] for _, index in pairs])
        cell[q[i]] = Interval(lo, hi)
    for k, p in enumerate(terms.deviations):  # pieces[k] holds parameter p's deviation's sub-intervals
        cell[terms.deviations[p]] = Interval(
            np.array([sub[k][1].lo for sub, _ in pairs]), np.array([sub[k][1].hi for sub, _ in pairs])
        )
    try:
        cells_ = _Cells.of(cell)
        d1 = float(np.max(_mean_value_abs(*with_gradient(alpha_G), cells_)))
        coriolis = [_mean_value_abs(*with_gradient(g), cells_) for g in gamma]
        d2 = float(np.max(np.sqrt(sum((np.asarray(b) ** 2 for b in coriolis), np.zeros(len(pairs))))))
        sig = float(np.max(_mean_value_abs(*with_gradient(beta), cells_)))
    except ZeroDivisionError:  # det H or b reaches 0 in the enclosure of some cell: no certificate
        d1 = d2 = sig = math.inf
    box_used = {str(p): float(box.get(str(p), 0.0)) for p in values if box.get(str(p), 0.0) > 0}
    return ASMCCertificate(
        delta_star=(d1, d2),
        sigma_star=sig,
        law_sigma_star=settings.sigma_star,
        box=box_used,
        angle_error=angle_error,
        cells=cells,
        valid=bool(sig < 1 and settings.sigma_star >= sig),
    )
