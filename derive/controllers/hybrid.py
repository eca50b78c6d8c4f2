"""A hybrid controller for a rig: energy swing-up, a latched catch on the LQR's cost-to-go, balance, a brake.

One :class:`~underact.derive.controllers.law.ControllerLaw`, so that the simulation, the campaigns and the
generated firmware run the same thing; its mode is a controller state (``mode`` in the firmware's state
struct), advanced once per sample.

Modes (:class:`HybridMode`), decided every sample from the state x and the previous mode:

- BALANCE while V = x̃ᵀ S x̃ < ρ_catch, or (latched) while V < ρ_release after a catch; x̃ = (wrap(q − q_up), q'),
  S the discrete LQR's cost-to-go. u = the discrete LQR (with its delay line).
- BRAKE (the safe fallback) while some |q_i'| > ω_max, or (latched) until every |q_i'| < ω_max / 2:
  u = −k_brake · q_a' on the actuated joint, damping the chain until the swing-up can start again.
- SWING otherwise: Spong's energy pumping through collocated partial feedback linearization (PFL),

      u = τ_PFL(v) − k_E · Ẽ · q_a',   v = −k_p · wrap(q_a − q_a,up) − k_d · q_a',
      τ_PFL(v) = (h_aa − h_ap h_pa / h_pp) v + n_a − h_ap n_p / h_pp,  n = C(q, q') q' + G(q) + F(q'),
      Ẽ = ½ q'ᵀ H(q) q' + V(q) − V(q_up)   (0 at rest upright).

  Without friction the term −k_E Ẽ q_a' changes the energy at the rate −k_E Ẽ q_a'², so it pumps while
  Ẽ < 0 and takes energy out once Ẽ > 0: the energy stop (after a missed catch the swing-up does not keep
  accelerating the chain). The PFL part keeps the actuated joint near its upright posture.

  Pumping needs the passive joint to move: one held by stiction (q_p' = 0) gets no command. With kick > 0,
  while |q_p'| < kick_speed the acceleration gets the breakaway kick v += −kick · sgn(G_p(q) h_pa(q)) (+ at 0)
  · (1 − |q_p'| / kick_speed):
  through the passive row h_pp q_p'' = −G_p − h_pa v − … it pushes the link away from its rest, against
  gravity, until it moves fast enough to pump.

With several actuated joints (one passive) q_a, v and τ are vectors: τ_PFL(v) = (H_aa − H_ap H_pa / h_pp) v
+ n_a − H_ap n_p / h_pp, the posture loop, energy term, kick and brake act on every actuated joint, and the
delay line carries all m commands of each sample.

The catch level is ρ_catch = catch_factor · ρ_sat, ρ_sat = u_max² / (K_x S_xx⁻¹ K_xᵀ) the largest level set
of x̃ᵀ S_xx x̃ on which the LQR's command stays inside the torque limit: for the linearized loop that
ellipsoid is invariant and every trajectory in it converges. It is a region-of-attraction estimate of the
nominal linearization, not a certificate for the nonlinear, perturbed plant (the ellipsoid is long in
directions the gain hardly sees, where the linearization no longer holds); campaigns judge it.
ρ_release = hysteresis · ρ_catch.

A catch far from the top needs a soft loop (R raised until the catch stays inside u_max), which a little
joint friction holds off its target. With a tight design (``tight_Q``, ``tight_R``) a second, stiffer
discrete LQR on the same delay line and integrators takes over while balancing once V_t = x̃ᵀ S_t x̃ <
ρ_tight (its own saturation-free level, so that it starts inside the torque limit), latched until V_t >
hysteresis · ρ_tight: mode BALANCE_TIGHT. It is a sub-mode of balancing (it needs the soft loop's catch or
release condition too), so leaving its level returns to BALANCE, and leaving the soft level ends in BRAKE.

**Dither** (``dither`` > 0). A passive joint whose bearing sticks defeats every linear balance when the chain
has an unstable zero (verify.bearing_limit: with the joint stuck, any LTI law that holds the free chain
diverges, so the loop hunts in a stick–slip cycle). While balancing, a square wave ±dither · d_a of period
``dither_period`` samples is added to each actuated command (d_a = sgn((H⁻¹)_pa) at q_up: the waves add up on
the passive joint). It keeps the bearing sliding: with the passive joint's acceleration A_p = Σ_a |(H⁻¹)_pa|
(dither − f_a) (f_a the actuated joint's own Coulomb friction), its velocity swings by v_d = A_p P Ts / 4
(P the period), and the bearing's Coulomb friction f_p acts on the slow motion v, averaged over the wave, like
the viscous damping f_p / v_d (the mean of sgn(v + a triangle wave of amplitude v_d) is v / v_d for |v| < v_d),
which the balance holds when it is below the loop's damping tolerance. The position ripple is A P² Ts² / 32.
The law is then periodic, not time-invariant, so the bearing argument does not bind it; the phase state
``dither_phase`` counts samples in every mode.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from underact.derive.controllers.law import (
    ControllerFamily,
    ControllerLaw,
    DiscreteLQRSettings,
    EnergyShaping,
    HybridSettings,
    SwingUpGains,
)
from underact.derive.controllers.lqr import dlqr, state_error
from underact.derive.controllers.swingup import collocated_torques, single_passive
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.resolve import exact


class HybridMode(enum.IntEnum):
    """The value of the controller state ``mode``."""

    SWING = 0
    BALANCE = 1
    BRAKE = 2
    BALANCE_TIGHT = 3  # the stiffer balance loop, once the catch has settled (only with a tight design)


def saturation_level(K: np.ndarray, S: np.ndarray, u_max: float) -> float:
    """ρ_sat = min_i u_max² / (K_i S⁻¹ K_iᵀ): the largest ρ with |K x̃| ≤ u_max on all of {x̃ᵀ S x̃ ≤ ρ}.

    K: (m, 2n) [N·m per state unit]; S: (2n, 2n) positive definite; u_max [N·m or N].
    """
    Sinv = np.linalg.inv(S)
    return float(min(u_max**2 / float(row @ Sinv @ row) for row in np.atleast_2d(K)))


def hybrid(
    model: DerivedModel,
    q_up: Sequence[float],
    Ts: float,
    u_max: float,
    delay: int = 0,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    catch_box: Sequence[float] | None = None,
    swing: SwingUpGains = SwingUpGains(),
    catch_factor: float = 1.0,
    hysteresis: float = 2.0,
    integral: Mapping[int, float] | None = None,
    tight_Q: np.ndarray | None = None,
    tight_R: np.ndarray | None = None,
) -> ControllerLaw:
    """The hybrid law for ``model`` balancing at (q_up, 0), sampled every ``Ts`` [s] with ``delay`` samples of
    input delay and |u| ≤ ``u_max``; Q, R, catch_box, integral as :func:`~underact.derive.controllers.lqr.dlqr`
    (the integrators run in BALANCE only and are reset in the other modes).

    ρ_catch = catch_factor · ρ_sat, ρ_release = hysteresis · ρ_catch (module docstring).
    """
    actuated, p = single_passive(model, "the hybrid swing-up")
    m = len(actuated)
    _check_levels(u_max, catch_factor, hysteresis)
    balance = dlqr(model, q_up, Ts, delay, Q, R, u_max, catch_box, integral)
    settings = balance.settings
    assert isinstance(settings, DiscreteLQRSettings)
    n2 = 2 * model.n
    S = np.array(settings.cost_to_go, float)
    K = np.array([[balance.gains[f"K_{i + 1}_{j + 1}"] for j in range(n2)] for i in range(m)])
    rho_sat = saturation_level(K, S, u_max)
    rho_catch = catch_factor * rho_sat
    rho_release = hysteresis * rho_catch
    x_err = state_error(model, balance.r)
    tight = (
        _tight_balance(model, q_up, Ts, delay, (tight_Q, tight_R if tight_R is not None else R), u_max, integral, x_err)
        if tight_Q is not None
        else None
    )

    qd = list(model.velocities)
    mode = sp.Symbol("mode")
    kE, kp, kd, kb, w_max, rc, rr, e_drop, e_ref = sp.symbols(
        "k_energy kp kd k_brake speed_limit rho_catch rho_release brake_energy energy_target"
    )
    cost = _quadratic_form(x_err, S)
    kick = sp.symbols("kick kick_speed") if swing.kick > 0 else None
    energy, u_swing = _swing_up(model, q_up, swing, (actuated, p), (kE, kp, kd, e_ref), kick)
    rt, rtr = sp.symbols("rho_tight rho_tight_release")
    tight_law = (tight.cost, tight.u) if tight is not None else None
    levels = (w_max, rc, rr, e_drop, rt, rtr)
    u_brake = [-kb * qd[a] for a in actuated]
    u_balance = list(balance.u)
    dither = _dither(model, q_up, (actuated, p), swing) if swing.dither > 0 else None
    if dither is not None:
        u_balance = [ub + d for ub, d in zip(u_balance, dither.torques)]
        tight_law = (tight_law[0], [ub + d for ub, d in zip(tight_law[1], dither.torques)]) if tight_law else None
    balancing, mode_next, u = _modes(mode, (cost, energy), qd, levels, (u_balance, u_brake, u_swing), tight_law)
    dc = _rates(balance, mode, mode_next, balancing, u, Ts, u_max, delay)
    if dither is not None:
        dc.append((dither.phase_next - dither.phase) / exact(Ts))
    gains = {**balance.gains, **_swing_gains(swing), "rho_catch": rho_catch, "rho_release": rho_release}
    gains.update(tight.gains(hysteresis) if tight is not None else {})
    extra_k = [*tight.renamed.values(), rt, rtr] if tight is not None else []
    extra_k += list(kick) if kick is not None else []
    extra_k += list(dither.gains) if dither is not None else []
    extra_c = [dither.phase] if dither is not None else []
    upright, tight_settings = tuple(float(v) for v in q_up), tight.settings if tight is not None else None
    return ControllerLaw(
        name="hybrid",
        family=ControllerFamily.HYBRID,
        model=model,
        x=list(balance.x),
        r=list(balance.r),
        c=[mode, *balance.c, *extra_c],
        k=[*balance.k, kE, kp, kd, kb, w_max, rc, rr, e_drop, e_ref, *extra_k],
        u=sp.Matrix(u),
        dc=sp.Matrix(dc),
        gains=gains,
        c0={"mode": float(HybridMode.SWING), **balance.c0, **({"dither_phase": 0.0} if dither else {})},
        u_max=u_max,
        outputs={"mode": mode_next, "cost_to_go": cost, "energy": energy},
        state_ranges={"dither_phase": (0.0, swing.dither_period)} if dither is not None else {},
        description=(
            f"hybrid: energy/PFL swing-up, catch at x̃ᵀSx̃ < {rho_catch:.4g} (release > {rho_release:.4g}), "
            f"discrete LQR balance at q = {list(q_up)} (Ts = {Ts:g} s, delay {delay}), brake above "
            f"{swing.speed_limit:g} rad/s; |u| ≤ {u_max:g}"
        ),
        settings=HybridSettings(settings, upright, swing, rho_sat, rho_catch, rho_release, tight_settings),
        reference=upright,
    )


def _check_levels(u_max: float, catch_factor: float, hysteresis: float) -> None:
    if not (u_max > 0 and math.isfinite(u_max)):
        raise ModelError("the hybrid controller needs a torque limit u_max > 0", field="controller.u_max", value=u_max)
    if not (catch_factor > 0 and hysteresis >= 1):
        raise ModelError(
            "catch_factor must be > 0 and hysteresis ≥ 1",
            field="controller.hysteresis" if hysteresis < 1 else "controller.catch_factor",
            value=hysteresis if hysteresis < 1 else catch_factor,
        )


def _quadratic_form(x_err: Sequence[sp.Expr], S: np.ndarray) -> sp.Expr:
    """x̃ᵀ S x̃ with S's entries as exact rationals."""
    n2 = len(x_err)
    Sx = [[exact(float(S[i, j])) for j in range(n2)] for i in range(n2)]
    return sum((x_err[i] * Sx[i][j] * x_err[j] for i in range(n2) for j in range(n2)), sp.Integer(0))


@dataclass(frozen=True)
class _Tight:
    """A stiffer DLQR (same delay line and integrators) that takes over inside its own saturation level:
    its law, its gains renamed tight_*, its command and cost-to-go in those names, and ρ_sat."""

    law: ControllerLaw
    renamed: dict[sp.Symbol, sp.Symbol]
    u: list[sp.Expr]
    cost: sp.Expr
    settings: DiscreteLQRSettings
    rho: float

    def gains(self, hysteresis: float) -> dict[str, float]:
        """Its gains as the hybrid law carries them (tight_*, ρ_tight and its release level)."""
        return {
            **{f"tight_{g}": v for g, v in self.law.gains.items()},
            "rho_tight": self.rho,
            "rho_tight_release": hysteresis * self.rho,
        }


def _tight_balance(
    model: DerivedModel,
    q_up: Sequence[float],
    Ts: float,
    delay: int,
    weights: tuple[np.ndarray, np.ndarray | None],
    u_max: float,
    integral: Mapping[int, float] | None,
    x_err: Sequence[sp.Expr],
) -> _Tight:
    tight = dlqr(model, q_up, Ts, delay, weights[0], weights[1], u_max, None, integral)
    renamed = {g: sp.Symbol(f"tight_{g}") for g in tight.k}
    assert isinstance(tight.settings, DiscreteLQRSettings)
    S_t = np.array(tight.settings.cost_to_go, float)
    m = len(model.actuated)
    K_t = np.array([[tight.gains[f"K_{i + 1}_{j + 1}"] for j in range(2 * model.n)] for i in range(m)])
    return _Tight(
        tight, renamed, [ui.xreplace(renamed) for ui in tight.u], _quadratic_form(x_err, S_t), tight.settings,
        saturation_level(K_t, S_t, u_max),
    )  # fmt: skip


def _rates(
    balance: ControllerLaw,
    mode: sp.Symbol,
    mode_next: sp.Expr,
    balancing: sp.Expr,
    u: list[sp.Expr],
    Ts: float,
    u_max: float,
    delay: int,
) -> list[sp.Expr]:
    """The controller states' rates: the mode, the delay line (m commands per sample), the balance loop's
    integrators."""
    T = exact(Ts)
    limit = exact(u_max)
    applied = [sp.Piecewise((limit, ui > limit), (-limit, ui < -limit), (ui, True)) for ui in u]
    # the LQR's delay line records the command applied in every mode, so that a catch starts from the truth
    m = len(u)
    line = balance.c[: m * delay]  # the delay line, newest command first, then the integrators of the balance loop
    shifted = applied + list(line[: max(m * (delay - 1), 0)])
    dc = [(mode_next - mode) / T] + [(new - old) / T for new, old in zip(shifted, line)]
    # the integrators run while balancing and are reset otherwise (no wind-up during the swing-up)
    integrators = zip(balance.c[m * delay :], balance.dc[m * delay :])
    dc += [sp.Piecewise((rate, balancing), (-z / T, True)) for z, rate in integrators]
    return dc


def _modes(
    mode: sp.Symbol,
    measures: tuple[sp.Expr, sp.Expr],
    qd: list[sp.Symbol],
    levels: tuple[sp.Symbol, ...],
    torques: tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]],
    tight: tuple[sp.Expr, list[sp.Expr]] | None,
) -> tuple[sp.Expr, sp.Expr, list[sp.Expr]]:
    """The supervisor: balance while the cost-to-go x̃ᵀSx̃ is under ρ_catch (or, once balancing, under
    ρ_release), brake above the speed limit or after a release until slow and Ẽ < −brake_energy, else swing;
    with a tight balance law, it takes over inside its own level. measures: (cost-to-go, Ẽ); levels:
    (ω_max, ρ_catch, ρ_release, brake_energy, ρ_tight, ρ_tight_release); torques: (balance, brake, swing), each
    (m,); tight: (its cost-to-go, its torques). Returns (balancing, the next mode, the torques (m,))."""
    cost, energy = measures
    w_max, rc, rr, e_drop, rt, rtr = levels
    u_balance, u_brake, u_swing = torques
    was_balancing = sp.Or(sp.And(mode > sp.Rational(1, 2), mode < sp.Rational(3, 2)), mode > sp.Rational(5, 2))
    was_braking = sp.And(mode > sp.Rational(3, 2), mode < sp.Rational(5, 2))
    balancing = sp.Or(cost < rc, sp.And(was_balancing, cost < rr))
    released = sp.And(was_balancing, sp.Not(balancing))
    # max_i |q_i'| > ω as a disjunction (sympy's Max simplifies for seconds, and xreplace rebuilds it)
    too_fast = sp.Or(*[sp.Abs(v) > w_max for v in qd])
    still_fast = sp.Or(*[sp.Abs(v) > w_max / 2 for v in qd])
    braking = sp.Or(too_fast, released, sp.And(was_braking, sp.Or(still_fast, energy > -e_drop)))
    tight_cases: list[list[tuple[sp.Expr, sp.Expr]]] = [[] for _ in u_balance]
    tight_modes: list[tuple[sp.Expr, sp.Expr]] = []
    if tight is not None:
        cost_t, tight_u = tight
        was_tight = mode > sp.Rational(5, 2)
        tight_on = sp.And(balancing, sp.Or(cost_t < rt, sp.And(was_tight, cost_t < rtr)))
        tight_cases = [[(ti, tight_on)] for ti in tight_u]
        tight_modes = [(int(HybridMode.BALANCE_TIGHT), tight_on)]
    mode_next = sp.Piecewise(
        *tight_modes,
        (int(HybridMode.BALANCE), balancing),
        (int(HybridMode.BRAKE), braking),
        (int(HybridMode.SWING), True),
    )
    u = [
        sp.Piecewise(*cases, (ub, balancing), (ubr, braking), (us, True))
        for cases, ub, ubr, us in zip(tight_cases, u_balance, u_brake, u_swing)
    ]
    return balancing, mode_next, u


def _swing_gains(swing: SwingUpGains) -> dict[str, float]:
    """The swing-up's, the brake's and the dither's gains by the names the law's C carries."""
    names: tuple[str, ...] = ("k_energy", "kp", "kd", "k_brake", "speed_limit", "brake_energy", "energy_target")
    names += ("kick", "kick_speed") if swing.kick > 0 else ()
    names += ("dither", "dither_period") if swing.dither > 0 else ()
    return {name: getattr(swing, name) for name in names}


@dataclass(frozen=True)
class _Dither:
    """The balance's dither: its phase state (samples since the period began), the phase after this sample,
    its gains (amplitude, period) and the torques (m,) it adds."""

    phase: sp.Symbol
    phase_next: sp.Expr
    gains: tuple[sp.Symbol, sp.Symbol]
    torques: list[sp.Expr]


def dither_directions(model: DerivedModel, q_up: Sequence[float], actuated: Sequence[int], p: int) -> list[int]:
    """sgn((H⁻¹)_pa) at q_up for each actuated joint a (+1 at 0): the directions whose square waves all push the
    passive joint p the same way (its acceleration from torques τ_a is Σ_a (H⁻¹)_pa τ_a)."""
    from underact.derive.numeric import mass_matrix_at

    H_inv = np.linalg.inv(mass_matrix_at(model, q_up))
    return [1 if H_inv[p, a] >= 0 else -1 for a in actuated]


def _dither(model: DerivedModel, q_up: Sequence[float], joints: tuple[list[int], int], swing: SwingUpGains) -> _Dither:
    """The square wave ±dither · d_a on each actuated command while balancing, d = :func:`dither_directions`:
    + in the first half of each period of ``dither_period`` samples, − in the second; the phase counts samples
    0, 1, …, period − 1 (exact in float too)."""
    period = swing.dither_period
    if not (period >= 4 and period % 2 == 0):
        raise ModelError(
            "the dither's period must be an even number of samples, at least 4",
            field="controller.gains.dither_period", value=period, hint="dither_period = 20 (50 Hz at 1 kHz)",
        )  # fmt: skip
    phase = sp.Symbol("dither_phase")
    a_d, n_d = sp.symbols("dither dither_period")
    square = sp.Piecewise((1, phase < n_d / 2 - sp.Rational(1, 2)), (-1, True))
    phase_next = sp.Piecewise((0, phase > n_d - sp.Rational(3, 2)), (phase + 1, True))
    signs = dither_directions(model, q_up, *joints)
    return _Dither(phase, phase_next, (a_d, n_d), [s * a_d * square for s in signs])


def _swing_up(
    model: DerivedModel,
    q_up: Sequence[float],
    swing: SwingUpGains,
    joints: tuple[list[int], int],
    gains: tuple[sp.Symbol, sp.Symbol, sp.Symbol, sp.Symbol],
    kick: tuple[sp.Symbol, sp.Symbol] | None = None,
) -> tuple[sp.Expr, list[sp.Expr]]:
    """The energy Ẽ the swing-up pumps (relative to the upright at rest, less energy_target) and its torques (m,):
    the collocated PFL of the actuated joints towards their upright posture, with the energy term (total energy:
    −k_E Ẽ q_a'; the passive link's: inside the PFL's accelerations, +k_E Ẽ h_pa q_p' on each), and the breakaway
    kick (kick, kick_speed) when given: on each actuated joint, −kick sgn(G_p h_pa) while the passive is slow."""
    actuated, p = joints
    kE, kp, kd, e_ref = gains
    q, qd = list(model.coordinates), list(model.velocities)
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    H = model.H.xreplace(values)
    nvec = (model.C * sp.Matrix(qd) + model.G + model.F).xreplace(values)
    V = model.V.xreplace(values)
    up = dict(zip(q, (exact(float(v)) for v in q_up)))
    posture = state_error(model, [exact(float(q_up[i])) if i in actuated else q[i] for i in range(model.n)])
    v = [-kp * posture[a] - kd * qd[a] for a in actuated]
    if swing.energy is EnergyShaping.TOTAL:
        energy = (sp.Matrix(qd).T * H * sp.Matrix(qd))[0, 0] / 2 + V - V.xreplace(up) - e_ref
    else:
        energy = H[p, p] * qd[p] ** 2 / 2 + V - V.xreplace(up) - e_ref
        v = [vi + kE * energy * H[p, a] * qd[p] for vi, a in zip(v, actuated)]
    if kick is not None:
        a_kick, kick_speed = kick
        G_p = model.G[p].xreplace(values)
        fade = sp.Piecewise((1 - sp.Abs(qd[p]) / kick_speed, sp.Abs(qd[p]) < kick_speed), (0, True))
        # each actuated joint's direction that pushes the link against gravity is −sgn(G_p h_pa); fading out with
        # the passive speed (continuous in q_p': no chattering on a threshold)
        v = [vi + sp.Piecewise((-a_kick, G_p * H[p, a] >= 0), (a_kick, True)) * fade for vi, a in zip(v, actuated)]
    tau = collocated_torques(H, nvec, actuated, p, v)
    if swing.energy is EnergyShaping.TOTAL:
        tau = [ti - kE * energy * qd[a] for ti, a in zip(tau, actuated)]
    return energy, tau
