"""A working controller for any model from one command (``underact design MODEL --set-point NAME``).

1. **Can the set point be held?** Its linearization must be controllable and its holding torque inside the
   actuator limit; otherwise the answer is that, with the numbers (:class:`Feasibility`).
2. **Which family.** The discrete LQR at the loop's rate and delay is designed first. The rest state is where
   the passive joints hang (the minimum of the potential energy over them, the actuated joints at the set
   point). If the rest state lies inside the DLQR's saturation-free level set (x̃ᵀ S x̃ ≤ ρ_sat: the balance
   law reaches the set point from rest without saturating), the DLQR, with a Kalman observer of the encoder
   angles, is the design; otherwise the hybrid controller (energy swing-up from rest, latched catch, the same
   DLQR balance) — which needs one passive joint (any number of actuated ones).
   A hybrid whose passive joint has an unstable zero its bearing's friction can reach (no linear balance settles
   it: :mod:`underact.verify.bearing_limit`) starts with a balance dither sized for the rig's friction
   (:func:`with_dither`, :mod:`underact.verify.dither`), which the search then tunes with the rest.
3. **Tune on the rig** (``underact tune``'s search, on its tuning seeds): the rig is ``--rig RIG.toml`` (a
   ``[campaign]`` table) or the typical rig (:func:`typical_rig`).
4. **Accept on fresh seeds**: the winner's campaign of ``acceptance_samples`` on a seed neither tuning nor
   selection used (the figure to believe), and the same on a held-out condition (twice the actuated joints'
   Coulomb friction, the next seed; reported, not a gate); then the generated C, its validation, the firmware
   check on the emulated Cortex-M4F (when the toolchain is installed) and the campaign report are written to
   ``out``.

Tuning (the search's two stages), selection (tune's validation on the rig's seed) and acceptance (this
module's campaign) run on disjoint seeds; :class:`DesignReport` names each.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import ConfigDict, with_config
from typing_extensions import TypedDict

from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel, Model
from underact.derive.spec import JointType
from underact.verify.campaign.keep import keeping_local_cluster

ENCODER_COUNTS = 8192  # the typical rig's encoders [counts per turn]
LINEAR_ENCODER_STEP = 1e-5  # [m] the typical rig's linear encoders
COULOMB_FRACTION = 0.01  # the typical rig's Coulomb friction on the actuated joints, as a fraction of the torque limit
HELD_OUT_COULOMB = 0.02  # the acceptance's held-out condition: this fraction of u_max on the actuated joints
BEARING_FRACTION = 0.01  # … and on the passive joints (bearings): of the joint's peak gravity torque max_q |G_p(q)|
BEARING_FRACTION_OF_LIMIT = 0.001  # … or of the torque limit, for a passive joint gravity does not load
GRAVITY_SAMPLES = 512  # configurations the peak gravity torque is taken over (seeded)
ACCEPTANCE_SEED_OFFSET = 5000  # acceptance runs on the rig's seed + this (tune: + 1000, + 2000; selection: + 0)
RIG_SEED = 11
START_ANGLE = 0.05  # [rad or m] a rig without initial_state ranges starts within ± this of the start …
START_VELOCITY = 0.1  # [rad/s or m/s] … moving at up to this
KICK_FRACTION = 0.2  # the breakaway kick's acceleration: this fraction of u_max over the reduced inertia H̄_aa
KICK_ANGLE = 0.1  # [rad] the kick acts while the passive speed is under ω_p × this (a swing smaller than it)
RELATIVE_BY_UNIT = {"kg": 0.2, "kg*m^2": 0.2, "m": 0.1, "": 0.1}
"""The typical rig's relative ± per parameter unit: masses and inertias ±20 %, lengths (COM positions) ±10 %,
parameters the model gives without a unit ±10 %; every other unit (g, damping coefficients) exact."""


class Family(enum.Enum):
    """The designed family: the discrete LQR with a state observer, or the hybrid swing-up/catch/balance."""

    DLQR = "dlqr"
    HYBRID = "hybrid"


@dataclass(frozen=True)
class Feasibility:
    """Whether (q*, 0) can be held: controllability rank of the linearization (of 2n), holding torque u* (m,)
    against the limit u_max [N·m or N]; ``reason`` says why not (None: it can)."""

    rank: int
    states: int
    holding_torque: tuple[float, ...]
    u_max: float
    unstable_modes: int

    @property
    def reason(self) -> str | None:
        if self.rank < self.states:
            return (
                f"the linearization at the set point is not controllable (rank {self.rank} of {self.states}): no "
                "controller holds it from small deviations"
            )
        worst = max((abs(u) for u in self.holding_torque), default=0.0)
        if worst >= self.u_max:
            return f"holding the set point needs |u| = {worst:.4g}, at or above the torque limit {self.u_max:.4g}"
        return None


@with_config(ConfigDict(extra="forbid"))
class FeasibilityEntry(TypedDict):
    """design.json's ``feasibility``: :class:`Feasibility` and its reason (None: the set point can be held)."""

    controllability_rank: int
    states: int
    holding_torque: list[float]
    u_max: float
    unstable_modes: int
    reason: str | None


@with_config(ConfigDict(extra="forbid"))
class DesignFile(TypedDict):
    """design.json, what ``underact design`` writes: the model and set point [rad or m], feasibility, the family
    chosen and why, the rig (the campaign table the design was tuned and accepted on), the tuning, acceptance and
    held-out campaigns' figures with their seeds, the robustness margins (with ``--margins``), the passive bearings'
    limits, the verdict in words, the files written, notes, and the campaign samples run in all."""

    writer: Literal["underact design"]
    model: str
    set_point: dict[str, float]
    feasibility: FeasibilityEntry
    family: Literal["dlqr", "hybrid"] | None
    why: str
    rig: dict[str, Any]
    tuning: dict[str, Any] | None
    acceptance: dict[str, Any] | None
    held_out: dict[str, Any] | None
    margins: dict[str, Any] | None
    bearings: dict[str, Any] | None
    verdict: str
    files: list[str]
    notes: list[str]
    campaign_samples: int


@dataclass
class DesignReport:
    """What ``design`` did: feasibility, the family and why, the rig, tuning / selection / acceptance figures
    (each with its seeds), the files written and the campaign samples run."""

    model: str
    set_point: dict[str, float]
    feasibility: Feasibility
    family: Family | None = None
    why: str = ""
    rig: dict[str, Any] = field(default_factory=dict)
    tuning: dict[str, Any] | None = None
    acceptance: dict[str, Any] | None = None
    held_out: dict[str, Any] | None = None  # the accepted design under a condition no stage saw (not a gate)
    margins: dict[str, Any] | None = None  # the robustness margins on the acceptance rig (when asked for)
    bearings: dict[str, Any] | None = None  # the passive bearings' limits (underact.verify.bearing_limit)
    files: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    campaign_samples: int = 0  # the campaign samples run (all stages; the progress bar's count)

    @property
    def verdict(self) -> str:
        if self.feasibility.reason is not None:
            return f"cannot be held: {self.feasibility.reason}"
        if self.acceptance is None:
            return "not accepted (no acceptance campaign ran)"
        rate = self.acceptance["success_rate"]
        return f"{self.family.value if self.family else '?'}: {rate:.1%} on the acceptance campaign" + (
            "" if rate >= 0.99 else " — below 99 %"
        )

    def as_dict(self) -> DesignFile:
        """design.json (:class:`DesignFile`)."""
        f = self.feasibility
        return {
            "writer": "underact design",
            "model": self.model,
            "set_point": self.set_point,
            "feasibility": {
                "controllability_rank": f.rank,
                "states": f.states,
                "holding_torque": list(f.holding_torque),
                "u_max": f.u_max,
                "unstable_modes": f.unstable_modes,
                "reason": f.reason,
            },
            "family": self.family.value if self.family else None,
            "why": self.why,
            "rig": self.rig,
            "tuning": self.tuning,
            "acceptance": self.acceptance,
            "held_out": self.held_out,
            "margins": self.margins,
            "bearings": self.bearings,
            "verdict": self.verdict,
            "files": self.files,
            "notes": self.notes,
            "campaign_samples": self.campaign_samples,
        }


def feasibility(model: Model, point: list[float], u_max: float) -> Feasibility:
    """The controllability rank and holding torque at (``point``, 0) (module docstring, step 1)."""
    import control

    from underact.derive.controllers.lqr import _check_equilibrium
    from underact.derive.numeric import linearization

    _check_equilibrium(model, point)
    A, B, u_eq = linearization(model, point)
    rank = int(np.linalg.matrix_rank(control.ctrb(A, B)))
    unstable = int(np.sum(np.linalg.eigvals(A).real > 1e-9))
    return Feasibility(rank, A.shape[0], tuple(float(u) for u in np.atleast_1d(u_eq)), u_max, unstable)


def rest_state(model: DerivedModel, point: list[float]) -> list[float]:
    """Where the passive joints hang with the actuated ones at ``point``: the minimum of the potential energy
    over the passive coordinates (scipy, from the set point and from each passive angle turned by π)."""
    import sympy as sp
    from scipy.optimize import minimize

    V = sp.lambdify(model.coordinates, model.V.xreplace(dict(model.parameter_values())), "numpy")
    passive = list(model.passive)

    def energy(z: np.ndarray) -> float:
        q = list(point)
        for i, v in zip(passive, z):
            q[i] = float(v)
        return float(V(*q))

    starts = [np.array([point[i] for i in passive])]
    for k, i in enumerate(passive):
        if model.joint_types[i] is JointType.REVOLUTE:
            turned = starts[0].copy()
            turned[k] += math.pi
            starts.append(turned)
    best = min((minimize(energy, s, method="BFGS") for s in starts), key=lambda r: float(r.fun))
    q = list(point)
    for i, v in zip(passive, best.x):
        q[i] = float(v)
    return q


def choose_family(
    model: Model, point: list[float], u_max: float, Ts: float, delay: int
) -> tuple[Family, str, list[float]]:
    """(family, why, rest state) by the rule of the module docstring (step 2)."""
    from underact.derive.controllers.hybrid import saturation_level
    from underact.derive.controllers.law import DiscreteLQRSettings
    from underact.derive.controllers.lqr import dlqr

    law = dlqr(model, point, Ts, delay, None, None, u_max)
    settings = law.settings
    assert isinstance(settings, DiscreteLQRSettings)
    S = np.array(settings.cost_to_go, float)
    n2 = 2 * model.n
    K = np.array([[law.gains[f"K_{i + 1}_{j + 1}"] for j in range(n2)] for i in range(model.m)])
    rho_sat = saturation_level(K, S[:n2, :n2], u_max)
    if not model.passive or not isinstance(model, DerivedModel):
        return Family.DLQR, "the model has no passive joint or no closed form: the balance law alone", list(point)
    rest = rest_state(model, point)
    e = np.array([_wrapped(r - p, t) for r, p, t in zip(rest, point, model.joint_types)] + [0.0] * model.n)
    cost = float(e @ S[:n2, :n2] @ e)
    if cost <= rho_sat:
        why = f"the rest state lies inside the DLQR's saturation-free level (x̃ᵀSx̃ = {cost:.3g} ≤ ρ_sat {rho_sat:.3g})"
        return Family.DLQR, why, rest
    why = (
        f"the rest state {[round(v, 4) for v in rest]} lies outside the DLQR's saturation-free level "
        f"(x̃ᵀSx̃ = {cost:.3g} > ρ_sat {rho_sat:.3g}): a swing-up brings it there"
    )
    if len(model.passive) != 1:
        raise ModelError(
            f"{why}, but the swing-up is designed for one passive joint and this model has {len(model.passive)}",
            field="--set-point",
            value=[round(v, 4) for v in point],
            hint="a set point the balance law reaches from rest, or lock all passive joints but one",
        )
    return Family.HYBRID, why, rest


@dataclass(frozen=True)
class SwingScales:
    """The scales a swing-up's gains come from: the energy to pump ΔE [J] (V at the set point minus V at rest),
    the passive joint's small-swing frequency ω_p [rad/s] at rest, the coupling H_pa and the actuated joints'
    reduced inertia H̄_aa = H_aa − H_ap H_pa/H_pp there (several actuated joints: see :func:`swing_scales`), the
    passive inertia H_pp there [kg·m² or kg]."""

    energy_gap: float
    omega_p: float
    h_pa: float
    h_aa_reduced: float
    h_pp: float


def swing_scales(model: DerivedModel, point: list[float], rest: list[float]) -> SwingScales:
    """:class:`SwingScales` of ``model`` swinging from ``rest`` to ``point`` (one passive joint; with several
    actuated ones, H_pa is the norm of the coupling row and H̄_aa the reduced inertia along it)."""
    import sympy as sp

    values = dict(model.parameter_values())
    a, p = list(model.actuated), model.passive[0]
    at_rest = {**values, **dict(zip(model.coordinates, rest))}
    H = np.array(model.H.xreplace(at_rest).evalf(), float)
    V = model.V.xreplace(values)
    gap = abs(float(V.xreplace(dict(zip(model.coordinates, point)))) - float(V.xreplace(at_rest)))
    stiffness = abs(float(sp.diff(V, model.coordinates[p], 2).xreplace(at_rest)))
    h_pa = H[p, a]  # (m,)
    reduced_matrix = H[np.ix_(a, a)] - np.outer(H[a, p], h_pa) / H[p, p]
    if len(a) == 1:
        coupling, reduced = float(h_pa[0]), float(reduced_matrix[0, 0])
    else:  # along the coupling's direction, the one the energy term and the kick push in
        coupling = float(np.linalg.norm(h_pa))
        d = h_pa / coupling
        reduced = float(d @ reduced_matrix @ d)
    return SwingScales(gap, math.sqrt(stiffness / H[p, p]), coupling, reduced, float(H[p, p]))


def scaled_swing(scales: SwingScales, u_max: float, shaping: str) -> dict[str, Any]:
    """A hybrid table's swing-up gains and catch box from the model's scales, for energy shaping ``shaping``
    ("passive": pumping through the PFL's acceleration, "total": through −k_E Ẽ q_a').

    passive: k_E = 4 a₀ / (ΔE |H_pa| ω_p) with a₀ = u_max / H̄_aa (the energy term asks about the acceleration
    the limit gives at the start), a posture loop of ω_p / 4 (kp = ω², kd = ω); total: k_E = 10 u_max / (ΔE ω_p),
    a posture loop of 3 ω_p (kp = ω², kd = 0.7 ω). Energy target 1 % of ΔE; catch box 0.15 rad on the angles and
    0.2 ω_p on the velocities; a breakaway kick (0.2 u_max / H̄_aa: the PFL's torque for it is a fifth of the
    limit, many times a typical bearing's stiction) while the passive speed is under 0.1 ω_p; the brake above
    4 √(2 ΔE / min(H_pp, H̄_aa)) (four times the speed with all of ΔE in the lighter joint; a reaction wheel spins
    fast), k_brake saturating at half that speed, until half of ΔE is gone; once caught, a stiffer loop (Q 100
    on the actuated angles, 10 on the passive ones, 0.1 on the velocities, R = 30 (0.5 N·m / u_max)²) that joint
    friction does not hold off the band (the catch's R is raised for the box, which leaves the actuated joint
    soft). :func:`fitted_catch` shrinks the box for a weak actuator. (The factors were fitted by hand on
    the corpus's rotary pendulum and checked against the tuned built-in designs: Furuta k_E 3.0e6 against its
    tuned 6.1e6, acrobot 4.5 against 5, vertical Pendubot 79 against 472 — a starting point for the search, not
    a tuned design.)"""
    w = scales.omega_p
    speed_limit = 4 * math.sqrt(2 * scales.energy_gap / min(scales.h_pp, scales.h_aa_reduced))
    if shaping == "passive":
        k_energy = 4 * (u_max / scales.h_aa_reduced) / (scales.energy_gap * abs(scales.h_pa) * w)
        wa, kd = w / 4, w / 4
    else:
        k_energy = 10 * u_max / (scales.energy_gap * w)
        wa, kd = 3 * w, 0.7 * 3 * w
    return {
        "energy": shaping,
        "gains": {
            "k_energy": k_energy,
            "kp": wa**2,
            "kd": kd,
            "energy_target": 0.01 * scales.energy_gap,
            "kick": KICK_FRACTION * u_max / scales.h_aa_reduced,
            "speed_limit": speed_limit,
            "k_brake": 2 * u_max / speed_limit,
            "brake_energy": 0.5 * scales.energy_gap,
            "kick_speed": KICK_ANGLE * w,
        },
        "catch_box_angle": 0.15,
        "catch_box_velocity": 0.2 * w,
        "tight_r_weight": 30.0 * (0.5 / u_max) ** 2,
    }


CATCH_SHRINK = 0.5  # the catch box is halved until the discrete LQR can catch inside it without saturating …
CATCH_TRIES = 8  # … at most this many times (1/256 of the scaled box)


def fitted_catch(model: DerivedModel, data: dict[str, Any]) -> dict[str, Any]:
    """The scenario ``data`` with its hybrid controller's catch box halved until the law builds, i.e. some R keeps
    the DLQR's command over the box inside u_max (the scaled box, 0.15 rad and 0.2 ω_p, asks too much of a weak
    actuator); the law is built as the campaigns build it (the model profile's design under the table's keys).
    ModelError naming the box and the limit if none of :data:`CATCH_TRIES` halvings does."""
    import copy

    from underact.verify.closedloop.scenario import build_controller

    fitted = copy.deepcopy(data)
    controller = fitted["controller"]
    point = [float(fitted["set_point"][str(q)]) for q in model.coordinates]
    for _ in range(CATCH_TRIES):
        try:
            build_controller(model, controller, point)
            return fitted
        except ModelError as err:
            if not str(err.field or "").endswith("catch"):
                raise
        controller["catch"] = {k: v * CATCH_SHRINK for k, v in controller["catch"].items()}
    raise ModelError(
        f"no catch box down to {controller['catch']} keeps the balance law inside u_max = {controller['u_max']:g}",
        field="--u-max",
        value=controller["u_max"],
        hint="a larger actuator limit",
    )


def _labelled(say: Callable[[str], None], label: str, text: str) -> None:
    say(label + text)


def with_dither(model: DerivedModel, data: dict[str, Any], say: Callable[[str], None]) -> dict[str, Any]:
    """The hybrid scenario ``data`` with the balance dither its rig's bearing needs (:mod:`underact.verify.dither`)
    in its gains, when the passive joint has an unstable zero a bearing can reach and the rig has bearing friction;
    unchanged otherwise, or when the dither would need more than its share of u_max (``say`` hears why)."""
    from underact.verify.closedloop.scenario import build_controller
    from underact.verify.dither import balance_dither

    controller = data["controller"]
    coords = [str(q) for q in model.coordinates]
    point = [float(data["set_point"][c]) for c in coords]
    friction = data["campaign"].get("plant", {}).get("friction", {})
    coulomb = {i: float(friction[c].get("coulomb", 0.0)) for i, c in enumerate(coords) if c in friction}
    law = build_controller(model, controller, point)
    judged = data["campaign"].get("success", {}).get("band", {})
    band = {i: float(judged[c]) for i, c in enumerate(coords) if c in judged}
    choice = balance_dither(model, law, coulomb, float(controller["u_max"]), band)
    if choice is None:
        return data
    say(choice.sentence)
    if not choice.feasible:
        return data
    out = {**data, "controller": {**controller, "gains": {**controller.get("gains", {}), **choice.gains}}}
    return out


def _wrapped(d: float, joint: JointType) -> float:
    return math.atan2(math.sin(d), math.cos(d)) if joint is JointType.REVOLUTE else d


def cyclic_coordinates(model: Model) -> set[Any]:
    """The coordinates neither H(q) nor V(q) depends on (a reaction wheel's angle): where they come to rest does
    not matter, so the typical rig does not judge them (their velocities still settle with the others)."""
    if not isinstance(model, DerivedModel):  # a recursive model has no symbolic H, V to read
        return set()
    depends = model.H.free_symbols | model.V.free_symbols
    return {q for q in model.coordinates if q not in depends}


def joint_coulomb(model: Model, joint: int, u_max: float) -> float:
    """The typical rig's Coulomb friction on ``joint`` [N·m or N]: 1 % of u_max on an actuated joint (a motor and
    its gearbox); on a passive one (a bearing) 1 % of its peak gravity torque max_q |G_p(q)| (a dead band of about
    0.01 rad where gravity loads it most), or 0.1 % of u_max where gravity does not load it."""
    if joint in model.actuated:
        return COULOMB_FRACTION * u_max
    peak = peak_gravity_torque(model, joint)
    return float(f"{BEARING_FRACTION * peak if peak > 0 else BEARING_FRACTION_OF_LIMIT * u_max:.3g}")


def peak_gravity_torque(model: Model, joint: int) -> float:
    """max |G_joint(q)| over :data:`GRAVITY_SAMPLES` seeded configurations (angles over a turn, prismatic
    coordinates within ±1 m) at the nominal parameters [N·m or N]; 0 for a model without symbolic G."""
    if not isinstance(model, DerivedModel):
        return 0.0
    import sympy as sp

    values = dict(model.parameter_values())
    G = sp.lambdify(model.coordinates, model.G[joint].xreplace(values), "numpy")
    rng = np.random.default_rng(0)
    half = [math.pi if t is JointType.REVOLUTE else 1.0 for t in model.joint_types]
    q = rng.uniform(-1, 1, (GRAVITY_SAMPLES, model.n)) * np.array(half)
    torque = np.broadcast_to(np.asarray(G(*q.T), float), (GRAVITY_SAMPLES,))
    return float(np.max(np.abs(torque)))


SWING_PERIODS = 6  # a swing-up is judged from max(6 s, this many small-swing periods of the passive joint)


def swing_window(scales: SwingScales) -> float:
    """The time [s] from which the typical rig judges a swing-up: max(6 s, :data:`SWING_PERIODS` periods 2π/ω_p of
    the passive joint's small swing at rest) — 6 s for the Furuta pendulum (ω_p 7.4 rad/s), 16 s for Spong's
    acrobot (2.3 rad/s), whose energy takes more swings to pump."""
    return round(max(6.0, SWING_PERIODS * 2 * math.pi / scales.omega_p), 1)


def typical_rig(model: Model, u_max: float, success_band: float = 0.05, within: float = 6.0) -> dict[str, Any]:
    """The typical rig as a ``[campaign]`` table: parameters ± by unit (:data:`RELATIVE_BY_UNIT`), 8192-count
    encoders (10 µm on prismatic joints), 1 kHz, one sample of delay, Coulomb friction (:func:`joint_coulomb`) of
    1 % of the torque limit on the actuated joints and 1 % of their peak gravity torque on the passive ones;
    success: every coordinate but the cyclic ones (:func:`cyclic_coordinates`) within ``success_band`` [rad or m]
    from ``within`` [s] for 1 s (:func:`design` widens it to :func:`swing_window` for a swing-up)."""
    parameters = {}
    for p in model.parameter_symbols:
        unit = model.parameter_units.get(str(p), "")
        rel = RELATIVE_BY_UNIT.get(unit.replace(" ", ""))
        if rel is not None and float(model.parameter_values()[p]) != 0:
            parameters[str(p)] = rel
    coords = [str(q) for q in model.coordinates]
    judged = [c for c, q in zip(coords, model.coordinates) if q not in cyclic_coordinates(model)]
    steps = {
        c: (2 * math.pi / ENCODER_COUNTS if t is JointType.REVOLUTE else LINEAR_ENCODER_STEP)
        for c, t in zip(coords, model.joint_types)
    }
    return {
        "samples": 1000,
        "seed": RIG_SEED,
        "parameters": parameters,
        "sample_rate_hz": 1000.0,
        "delay_steps": 1,
        "sensor": {"quantization": steps},
        "plant": {"friction": {c: {"coulomb": joint_coulomb(model, i, u_max)} for i, c in enumerate(coords)}},
        "success": {"band": dict.fromkeys(judged, success_band), "within": within, "hold": 1.0},
    }


def scenario_data(
    model: Model,
    model_source: str,
    family: Family,
    point: list[float],
    rest: list[float],
    u_max: float,
    rig: Mapping[str, Any],
    swing: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The scenario ``underact tune`` and ``campaign`` run: the model, the set point, the start (the rest state
    for a swing-up, the set point otherwise, at rest; the rig's initial_state ranges apply), the family's table
    (a hybrid's swing-up gains, shaping and catch box from ``swing``, :func:`scaled_swing`) and the rig."""
    coords = [str(q) for q in model.coordinates]
    Ts = 1.0 / float(rig.get("sample_rate_hz", 1000.0))
    delay = int(rig.get("delay_steps", 0))
    start = rest if family is Family.HYBRID else point
    steps = rig.get("sensor", {}).get("quantization", {})
    if family is Family.HYBRID:
        controller: dict[str, Any] = {"type": "hybrid", "u_max": u_max, "Ts": Ts, "delay_steps": delay}
        if swing is not None:
            controller["energy"] = swing["energy"]
            controller["gains"] = dict(swing["gains"])
            controller["catch"] = {
                **dict.fromkeys(coords, swing["catch_box_angle"]),
                **{str(v): swing["catch_box_velocity"] for v in model.velocities},
            }
            actuated = set(model.actuated)
            tight = [100.0 if i in actuated else 10.0 for i in range(model.n)] + [0.1] * model.n
            controller["tight_q_weights"] = tight
            controller["tight_r_weight"] = swing["tight_r_weight"]
    else:
        noise = max((float(v) for v in steps.values()), default=1e-4) / math.sqrt(12) or 1e-5
        controller = {
            "type": "dlqr",
            "u_max": u_max,
            "Ts": Ts,
            "delay_steps": delay,
            "observer": {"measurement_noise": noise, "process_torque": COULOMB_FRACTION * u_max},
        }
    within = float(rig.get("success", {}).get("within", 6.0))
    velocities = [str(v) for v in model.velocities]
    campaign = dict(rig)
    if "initial_state" not in campaign:  # moving starts around the start (a swing-up cannot pump from exact rest)
        campaign["initial_state"] = {
            **{c: [v - START_ANGLE, v + START_ANGLE] for c, v in zip(coords, start)},
            **{v: [-START_VELOCITY, START_VELOCITY] for v in velocities},
        }
    named = {"parameter_set": model.parameter_set} if model.parameter_set else {}  # the set the design is for
    return {
        "name": f"design-{model.name}",
        "model": model_source,
        **named,
        "t_final": within + 2.0,
        "set_point": dict(zip(coords, point)),
        "initial_state": {**dict(zip(coords, start)), **dict.fromkeys(velocities, 0.0)},
        "controller": controller,
        "campaign": campaign,
    }


@keeping_local_cluster()
def design(
    model: Model,
    set_point: str | Mapping[str, float],
    out: Path,
    *,
    model_source: str,
    u_max: float | None = None,
    rig: Mapping[str, Any] | None = None,
    candidates: int = 12,
    samples: int = 100,
    acceptance_samples: int = 1000,
    rounds: int = 3,
    margin_samples: int = 0,
    say: Callable[[str], None] = lambda text: None,
) -> DesignReport:
    """Design, tune, accept and emit a controller for ``model`` at ``set_point`` (a name of the model's, or
    {coordinate: value}) (module docstring).

    Parameters
    ----------
    model : from :func:`underact.load`; model_source : the name or file a scenario names it by.
    out : the folder for scenario.toml, design.json, the tuning search, the C, the firmware check, the report.
    u_max : the actuator limit [N·m or N] (default: the rig's ``u_max``).
    rig : a ``[campaign]`` table (default :func:`typical_rig`).
    candidates, samples : the search's size (tune's stage 1); acceptance_samples : the acceptance campaign's.
    rounds : tuning rounds at most (each from the last winner, on fresh tuning seeds, until one reaches 99.5 %).
    margin_samples : > 0: the accepted design's robustness margins (each uncertain quantity's largest range at
        99 %), this many samples per bisection campaign, in the campaign report and design.json.
    say : hears each step's line (the CLI prints them).
    """
    limit = u_max if u_max is not None else (rig or {}).get("u_max")
    if limit is None or not (float(limit) > 0 and math.isfinite(float(limit))):
        raise ModelError(
            "a design needs the actuator's torque limit",
            field="--u-max",
            value=limit,
            hint="give --u-max N·m (or u_max in the rig's [campaign] table)",
        )
    limit = float(limit)
    point = [float(v) for v in model.point(set_point)]
    names = [str(q) for q in model.coordinates]
    label = set_point if isinstance(set_point, str) else ",".join(f"{k}={v:g}" for k, v in set_point.items())
    report = DesignReport(model.name, dict(zip(names, point)), feasibility(model, point, limit))
    if report.feasibility.reason is not None:
        say(f"{model.name} at {label}: {report.verdict}")
        return report
    table = dict(rig) if rig is not None else typical_rig(model, limit)
    Ts, delay = 1.0 / float(table.get("sample_rate_hz", 1000.0)), int(table.get("delay_steps", 0))
    family, why, rest = choose_family(model, point, limit, Ts, delay)
    scales = None
    if family is Family.HYBRID:  # choose_family gives a swing-up to closed-form models only
        assert isinstance(model, DerivedModel)
        scales = swing_scales(model, point, rest)
        if rig is None:  # the typical rig judges a swing-up over its own time scale
            table["success"] = {**table["success"], "within": swing_window(scales)}
    report.family, report.why, report.rig = family, why, table
    say(f"{model.name} at {label}: {family.value} — {why}")
    from underact.verify.design_run import DesignProgress

    sizes = SearchSizes(candidates, samples, rounds, acceptance_samples, margin_samples)
    # the margins' quantities at most: every parameter, the rig's two friction parameters per joint, and per
    # coordinate its Coulomb friction, noise and start velocity, and the delay
    quantities = len(model.parameter_symbols) + 5 * model.n + 1
    budget = design_budget(family, sizes, 3 if own_hybrid(model) else 2, quantities)
    if not table.get("parameters"):
        report.notes.append(
            "the rig spreads no parameter (the model's masses and inertias are numbers: a URDF without symbolic "
            "links, or a rig without [campaign.parameters]): the design is judged on the nominal plant"
        )
    with DesignProgress(f"design {model.name}", budget, say, report) as progress:
        _design_run(report, model, (family, point, rest, limit, table, scales), out, model_source, sizes, progress.say)
    return report


def own_hybrid(model: Model) -> bool:
    """Whether the model's profile carries a hybrid design for its parameter set (a built-in's): a third starting
    point beside the two model-scaled shapings."""
    own = model.profile.hybrid
    return own is not None and own.parameter_set in (None, model.parameter_set)


@dataclass(frozen=True)
class SearchSizes:
    """A design's search: tune's candidates and samples per candidate, its rounds at most, the acceptance's size,
    the margins' samples per campaign (0: no margins)."""

    candidates: int = 12
    samples: int = 100
    rounds: int = 3
    acceptance_samples: int = 1000
    margin_samples: int = 0  # > 0: the robustness margins' samples per bisection campaign


def design_budget(family: Family, sizes: SearchSizes, starts: int = 2, margin_quantities: int = 0) -> int:
    """The most campaign samples a design runs (the progress bar's length): the ``starts`` starting points of a
    hybrid (the two shapings, the profile's own design), tune's candidates and incumbent, its finalists (up to
    three, ×3 samples), its selection campaigns on the winner and the incumbent, in each of the rounds, the
    acceptance campaign and its held-out twin, the margins' bisections (``margin_quantities`` at most, each
    BISECTIONS + 1 campaigns). Fewer run when tune refuses a candidate, the incumbent wins or a round reaches its
    target."""
    from underact.verify.campaign.margins import BISECTIONS
    from underact.verify.campaign.tune import STAGE2_FACTOR
    from underact.verify.design_run import selection_samples

    n = sizes.samples
    shaping = starts * n if family is Family.HYBRID else 0
    margin_budget = margin_quantities * (BISECTIONS + 1) * sizes.margin_samples
    one_round = (sizes.candidates + 1) * n + min(3, sizes.candidates + 1) * STAGE2_FACTOR * n + 2 * selection_samples(n)
    return shaping + sizes.rounds * one_round + 2 * sizes.acceptance_samples + margin_budget


def _design_run(
    report: DesignReport,
    model: Model,
    where: tuple[Family, list[float], list[float], float, dict[str, Any], SwingScales | None],
    out: Path,
    model_source: str,
    sizes: SearchSizes,
    say: Callable[[str], None],
) -> None:
    """Starting points (hybrid), tuning, acceptance and the emitted files; where: (family, set point, rest state,
    u_max, the rig's table, the swing scales of a hybrid)."""
    from underact.verify.design_run import accept_and_emit, tune_on_rig

    family, point, rest, limit, table, scales = where
    if scales is not None:
        from underact.verify.design_run import choose_shaping

        assert isinstance(model, DerivedModel)
        shapings = {s: scaled_swing(scales, limit, s) for s in ("passive", "total")}
        variants: dict[str, dict[str, Any]] = {}
        for s, w in shapings.items():
            data = fitted_catch(model, scenario_data(model, model_source, family, point, rest, limit, table, w))
            variants[s] = with_dither(model, data, functools.partial(_labelled, say, f"{s} shaping: "))
        if own_hybrid(model):
            variants["profile"] = scenario_data(model, model_source, family, point, rest, limit, table)
        data = choose_shaping(report, variants, out, sizes.samples, say)
    else:
        data = scenario_data(model, model_source, family, point, rest, limit, table)
    tuned = tune_on_rig(report, data, out, (sizes.candidates, sizes.samples, sizes.rounds), say)
    accept_and_emit(report, tuned, out, sizes.acceptance_samples, say, sizes.margin_samples)
