"""One table per controller family: its keys, types, ranges, units and defaults, declared once (pydantic).

A scenario's ``[controller]`` / ``[swing_up]`` is one of these tables (its ``type`` picks the family),
checked before any work starts; the checked object is what builds the law (:meth:`ControllerTable.build`),
so no key is read twice or defaulted in two places. Each table's :meth:`build` is its family's builder:
the design function of :mod:`underact.derive.controllers` it calls, and the velocity estimate or state
observer it wraps the law in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from underact.derive.controllers.law import ControllerLaw, EnergyShaping
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel, Model
from underact.derive.schema import Finite, Name, NonNegative, Positive, Table

MAX_GAINS = 256
Weights = Annotated[list[NonNegative], Field(max_length=2 * 64)]
SampleTime = Annotated[float, Field(ge=1e-5, le=1.0, allow_inf_nan=False)]  # [s]
DelaySteps = Annotated[int, Field(ge=0, le=100)]
FilterHz = Annotated[float, Field(gt=0, le=1e5, allow_inf_nan=False)]
Pole = Annotated[float, Field(lt=0, ge=-1e6, allow_inf_nan=False)]  # a real sliding pole [1/s]
Fraction = Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)]


class ObserverTable(Table):
    """``observer``: the whole state estimated in the controller by a steady-state Kalman filter on the
    linearization at the set point (derive.controllers.estimator.with_state_observer), stepped every Ts.
    measurement_noise: the angles' standard deviation [rad or m] (an encoder of step Δ: Δ/√12); process_torque:
    the standard deviation of the unmodelled generalized force per joint and sample [N·m or N]; delay_steps:
    samples between a command and its application (default: the controller's own delay_steps, else 0)."""

    measurement_noise: Positive
    process_torque: Positive
    delay_steps: DelaySteps | None = None


class CornerPolesTable(Table):
    """``sliding_poles = { box = { m1 = 0.1, … }, spread_limit = 0.5 }``: the poles chosen so that the motion on
    the surface stays fastest at the worst corner of that parameter box (derive.controllers.asmc.corner_poles)."""

    box: Annotated[dict[Name, Fraction], Field(min_length=1)]
    spread_limit: Fraction = 0.5


class FamilyTable(Table):
    """What every family's table shares: the velocities estimated from the angles, or the state observed.

    needs_closed_form: the family's design reads the closed-form H, C, G (False: the recursive dynamics do)."""

    needs_closed_form: ClassVar[bool] = True

    def default_set_point(self, model: Model) -> str | None:
        """The named set point the law runs to when none is asked for: the model's first (None: it has none)."""
        return next(iter(model.set_points), None)

    def build(self, model: DerivedModel, set_point: list[float], where: str = "controller") -> ControllerLaw:
        """The law this table describes for ``model`` at ``set_point`` (n,) [rad or m]; ``where`` names the table
        in errors."""
        return self._estimated(self._law(model, set_point, where), where)

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        raise NotImplementedError  # every family defines its own

    def _estimated(self, law: ControllerLaw, where: str) -> ControllerLaw:
        from underact.derive.controllers.estimator import with_state_observer, with_velocity_estimate

        observer: ObserverTable | None = getattr(self, "observer", None)
        cutoff: float | None = getattr(self, "velocity_filter_hz", None)
        Ts = float(getattr(self, "Ts", 1e-3))
        if observer is not None:
            if cutoff is not None:
                raise ModelError(
                    "a controller estimates its velocities one way: velocity_filter_hz or observer, not both",
                    field=f"{where}.observer",
                    hint="remove velocity_filter_hz (the observer estimates the velocities) or the observer table",
                )
            delay = observer.delay_steps if observer.delay_steps is not None else getattr(self, "delay_steps", 0)
            return with_state_observer(law, Ts, int(delay), observer.measurement_noise, observer.process_torque)
        if cutoff is not None and law.velocity_estimate is None:
            return with_velocity_estimate(law, cutoff, Ts)
        return law


def _state_weights(model: DerivedModel, weights: list[float] | None, field: str) -> np.ndarray:
    n2 = 2 * model.n
    qw = weights if weights is not None else [1.0] * n2
    if len(qw) != n2:
        raise ModelError(f"q_weights needs {n2} entries", field=field, value=qw)
    return np.diag(np.asarray(qw, float))


class AVSCOptionsTable(Table):
    """``options``: the AVSC's choices (derive.controllers.avsc.AVSCOptions); absent keys keep the design's."""

    n_root: Annotated[int, Field(ge=1, le=99)] | None = None
    sigma_law: Literal["s2", "s1"] | None = None
    k5_term: Literal["sgn_s1_norm_s2", "s2"] | None = None
    switching: Literal["sign", "sat", "tanh"] | None = None
    epsilon: Positive | None = None
    u_max: Positive | None = None
    leakage: NonNegative | None = None
    projection_max: Positive | None = None

    def applied_to(self, options: Any) -> Any:
        """``options`` (an AVSCOptions) with this table's keys replacing its fields."""
        from underact.derive.controllers.avsc import K5Term, SigmaLaw
        from underact.derive.controllers.law import Switching

        kinds: dict[str, Any] = {"sigma_law": SigmaLaw, "k5_term": K5Term, "switching": Switching}
        given = {k: getattr(self, k) for k in self.model_fields_set}
        return replace(options, **{k: kinds[k](v) if k in kinds else v for k, v in given.items()})


class AVSCTable(FamilyTable):
    """``type = "avsc"``: the AVSC (2.11)–(2.16) with the model's AVSC design (for the Pendubot and the Furuta
    pendulum the paper's: its basis, gains and last term), else the general basis with unit gains; basis,
    options and gains (k1…k5, Gamma_a…, Gamma_b…) replace the design's; initial_state: the estimates' initial
    values."""

    type: Literal["avsc"]
    gains: dict[Name, NonNegative] = Field(default_factory=dict, max_length=MAX_GAINS)
    options: AVSCOptionsTable = AVSCOptionsTable()
    basis: Literal["general", "paper"] | None = None
    initial_state: dict[Name, Finite] = Field(default_factory=dict)

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.avsc import BoundingBasis, avsc
        from underact.derive.profile import AVSCDesign

        design = model.profile.avsc or AVSCDesign()
        basis = BoundingBasis(self.basis) if self.basis is not None else design.basis
        return avsc(model, basis, self.options.applied_to(design.options), {**design.gains, **self.gains})


class LQRTable(FamilyTable):
    """``type = "lqr"``: continuous LQR at the set point, Q = diag(q_weights) (default I), R = r_weight·I,
    |u| ≤ u_max [N·m or N]; velocity_filter_hz / observer with Ts [s]: the state estimated in the controller."""

    needs_closed_form: ClassVar[bool] = False

    type: Literal["lqr"]
    q_weights: Weights | None = None
    r_weight: Positive = 1.0
    u_max: Positive | None = None
    velocity_filter_hz: FilterHz | None = None
    Ts: SampleTime = 1e-3
    observer: ObserverTable | None = None

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.lqr import lqr

        Q = _state_weights(model, self.q_weights, f"{where}.q_weights")
        return lqr(model, set_point, Q, np.eye(model.m) * self.r_weight, self.u_max)


class DLQRTable(FamilyTable):
    """``type = "dlqr"``: discrete LQR for a loop of sample time Ts [s] with delay_steps samples of delay;
    catch: the largest |x̃| per state [rad, m, /s] caught within u_max (R raised for it)."""

    needs_closed_form: ClassVar[bool] = False

    type: Literal["dlqr"]
    q_weights: Weights | None = None
    r_weight: Positive = 1.0
    u_max: Positive | None = None
    Ts: SampleTime = 1e-3
    delay_steps: DelaySteps = 0
    catch: dict[Name, NonNegative] | None = None
    velocity_filter_hz: FilterHz | None = None
    observer: ObserverTable | None = None

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.lqr import dlqr
        from underact.derive.profile import state_box

        Q = _state_weights(model, self.q_weights, f"{where}.q_weights")
        catch = state_box(model, self.catch, f"{where}.catch")
        R = np.eye(model.m) * self.r_weight
        return dlqr(model, set_point, self.Ts, self.delay_steps, Q, R, self.u_max, catch)


class HybridTable(FamilyTable):
    """``type = "hybrid"``: swing-up, latched catch, DLQR balance, brake — the model profile's design with this
    table's keys replacing its fields (without a design for the model's parameter set, u_max is required).
    gains: the swing-up's (k_energy, kp, kd, k_brake, speed_limit, brake_energy, energy_target); energy: the
    energy it pumps; catch_factor, hysteresis: ρ_catch and ρ_release; integral: {coordinate: weight}."""

    type: Literal["hybrid"]
    q_weights: Weights | None = None
    r_weight: Positive | None = None
    u_max: Positive | None = None
    Ts: SampleTime | None = None
    delay_steps: DelaySteps | None = None
    catch: dict[Name, NonNegative] | None = None
    velocity_filter_hz: FilterHz | None = None
    gains: dict[Name, NonNegative] = Field(default_factory=dict, max_length=MAX_GAINS)
    catch_factor: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    hysteresis: Annotated[float, Field(ge=1, le=1e6, allow_inf_nan=False)] | None = None
    energy: Literal["total", "passive"] | None = None
    integral: dict[Name, Positive] | None = None
    tight_q_weights: Weights | None = None
    tight_r_weight: Positive | None = None

    def default_set_point(self, model: Model) -> str | None:
        """The profile's hybrid design's set point (the model's first without a design)."""
        design = model.profile.hybrid
        if design is not None and design.set_point in model.set_points:
            return design.set_point
        return super().default_set_point(model)

    def build(self, model: DerivedModel, set_point: list[float], where: str = "controller") -> ControllerLaw:
        # the hybrid design estimates its own velocities (its velocity_filter_hz)
        return self.design(model, where).law(model, set_point)

    def design(self, model: DerivedModel, where: str = "controller") -> Any:
        """The :class:`~underact.derive.profile.HybridDesign` this table gives on ``model``."""
        from underact.derive.controllers.law import SwingUpGains
        from underact.derive.profile import HybridDesign

        base = model.profile.hybrid
        if base is not None and base.parameter_set not in (None, model.parameter_set):
            base = None  # designed for another parameter set
        if base is None:
            if self.u_max is None:
                raise ModelError(
                    "a hybrid controller needs the actuator limit (this model's profile has no hybrid design)",
                    field=f"{where}.u_max",
                    hint="u_max = … [N·m or N]",
                )
            base = HybridDesign(u_max=self.u_max, q_weights=(1.0,) * (2 * model.n), velocity_filter_hz=None)
        known = set(SwingUpGains.__dataclass_fields__) - {"energy"}
        for key in self.gains:
            if key not in known:
                raise ModelError(
                    "unknown swing-up gain", field=f"{where}.gains.{key}", hint=f"gains: {', '.join(sorted(known))}"
                )
        numbers: dict[str, Any] = {k: float(v) for k, v in self.gains.items()}
        swing = replace(base.swing, **numbers)
        if self.energy is not None:
            swing = replace(swing, energy=EnergyShaping(self.energy))
        return replace(base, swing=swing, **self._design_changes())

    def _design_changes(self) -> dict[str, Any]:
        given = self.model_fields_set
        plain = ("u_max", "r_weight", "catch_factor", "hysteresis", "Ts", "delay_steps", "velocity_filter_hz")
        changes: dict[str, Any] = {k: getattr(self, k) for k in plain if k in given}
        for key in ("q_weights", "tight_q_weights"):
            if key in given and getattr(self, key) is not None:
                changes[key] = tuple(float(v) for v in getattr(self, key))
        for key in ("catch", "integral"):
            if key in given and getattr(self, key) is not None:
                changes[key] = {str(k): float(v) for k, v in getattr(self, key).items()}
        if "tight_r_weight" in given:
            changes["tight_r_weight"] = self.tight_r_weight
        return changes


# the gains of an ASMC table, by the names the law's C carries, and the design function's argument for each
ASMC_GAINS = {
    "k_s": "k",
    "epsilon": "epsilon",
    "Gamma_1": "gamma",
    "Gamma_2": "gamma",
    "gamma_xi": "gamma_xi",
    "leakage": "leakage",
    "sigma_star": "sigma_star",
}


class ASMCTable(FamilyTable):
    """``type = "asmc"``: the adaptive sliding-mode balance law; its surface from the LQR with
    Q = diag(q_weights), R = r_weight·I, poles scaled by pole_scale, or given (sliding_poles: 2n − 1 real poles
    [1/s], or chosen for a parameter box's corners). gains: k_s [1/s], epsilon, Gamma_1, Gamma_2, gamma_xi,
    leakage [1/s], sigma_star. parameter_box: the relative ± per parameter the design claims to hold for, over
    which ``underact verify`` certifies sigma_star (empty: ±the verify option on every parameter)."""

    type: Literal["asmc"]
    q_weights: Weights | None = None
    r_weight: Positive = 1.0
    u_max: Positive | None = None
    gains: dict[Name, NonNegative] = Field(default_factory=dict, max_length=MAX_GAINS)
    velocity_filter_hz: FilterHz | None = None
    Ts: SampleTime = 1e-3
    pole_scale: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 1.0
    sliding_poles: Annotated[list[Pole], Field(max_length=127)] | CornerPolesTable | None = None
    observer: ObserverTable | None = None
    parameter_box: dict[Name, Fraction] = Field(default_factory=dict, max_length=MAX_GAINS)

    @staticmethod
    def default_gains() -> dict[str, float]:
        """Every gain's default, by its table name: the design function's (``asmc``'s signature)."""
        import inspect

        from underact.derive.controllers.asmc import asmc

        defaults = inspect.signature(asmc).parameters
        gamma = defaults["gamma"].default
        pick = {"Gamma_1": gamma[0], "Gamma_2": gamma[1]}
        return {k: float(pick[k] if k in pick else defaults[v].default) for k, v in ASMC_GAINS.items()}

    def _gains(self) -> dict[str, Any]:
        """The given gains as the design function's arguments (the others keep its defaults: one place)."""
        import inspect

        from underact.derive.controllers.asmc import asmc

        kw: dict[str, Any] = {ASMC_GAINS[k]: float(v) for k, v in self.gains.items() if not k.startswith("Gamma")}
        if "Gamma_1" in self.gains or "Gamma_2" in self.gains:
            default = inspect.signature(asmc).parameters["gamma"].default
            kw["gamma"] = (float(self.gains.get("Gamma_1", default[0])), float(self.gains.get("Gamma_2", default[1])))
        return kw

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.asmc import asmc, corner_poles

        Q = _state_weights(model, self.q_weights, f"{where}.q_weights")
        for key in self.gains:
            if key not in ASMC_GAINS:
                raise ModelError("unknown gain", field=f"{where}.gains.{key}", hint=", ".join(sorted(ASMC_GAINS)))
        given, corners = self.sliding_poles, None
        poles: list[float] | None = None
        if isinstance(given, CornerPolesTable):
            corners = corner_poles(model, set_point, dict(given.box), given.spread_limit)
            poles = [float(v) for v in corners.poles]
        elif given is not None:
            poles = [float(v) for v in given]
        R = np.eye(model.m) * self.r_weight
        law = asmc(model, set_point, Q, R, u_max=self.u_max, pole_scale=self.pole_scale, poles=poles, **self._gains())
        if corners is None:
            return law
        box = dict(self.sliding_poles.box) if isinstance(self.sliding_poles, CornerPolesTable) else {}
        return replace(
            law,
            description=(
                f"{law.description}; poles chosen for the {corners.corners} corners of ±{box}: slowest corner pole "
                f"{corners.slowest:.3g} /s, input-gain spread {corners.input_gain_spread:.3g}"
            ),
        )


class BangBangTable(FamilyTable):
    """``type = "bangbang"``: the paper's swing-up (4.4); gains c1_swing, c2_swing [N·m] (default 0.05)."""

    type: Literal["bangbang"]
    gains: dict[Literal["c1_swing", "c2_swing"], NonNegative] = Field(default_factory=dict)

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.swingup import bang_bang

        return bang_bang(model, **{k.removesuffix("_swing"): v for k, v in self.gains.items()})


class EnergyTable(FamilyTable):
    """``type = "energy"``: energy-pumping swing-up of the passive link towards ``upright`` (default: the set
    point); gains k_energy; |u| ≤ u_max [N·m] (default 0.1)."""

    type: Literal["energy"]
    gains: dict[Literal["k_energy"], NonNegative] = Field(default_factory=dict)
    upright: dict[Name, Annotated[float, Field(ge=-1e3, le=1e3, allow_inf_nan=False)]] | None = None
    u_max: Positive = 0.1

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.swingup import energy_swingup

        up = self.upright or {str(q): v for q, v in zip(model.coordinates, set_point)}
        return energy_swingup(model, dict(up), self.gains.get("k_energy", 1.0), self.u_max)


class PFLTable(FamilyTable):
    """``type = "pfl"``: Spong's partial feedback linearization swing-up; gains target [rad], kp [1/s²],
    kd [1/s], alpha."""

    type: Literal["pfl"]
    gains: dict[Literal["target", "kp", "kd", "alpha"], Finite] = Field(default_factory=dict)

    def _law(self, model: DerivedModel, set_point: list[float], where: str) -> ControllerLaw:
        from underact.derive.controllers.swingup import spong_pfl

        if "target" not in self.gains:
            raise ModelError("Spong's PFL needs its target", field=f"{where}.gains.target", hint="target = … [rad]")
        return spong_pfl(model, **self.gains)


ControllerTable = Annotated[
    AVSCTable | LQRTable | DLQRTable | HybridTable | ASMCTable | BangBangTable | EnergyTable | PFLTable,
    Field(discriminator="type"),
]
"""A ``[controller]`` table: the family its ``type`` names."""

FAMILY_TABLES: dict[str, type[FamilyTable]] = {
    "avsc": AVSCTable,
    "lqr": LQRTable,
    "dlqr": DLQRTable,
    "hybrid": HybridTable,
    "asmc": ASMCTable,
    "bangbang": BangBangTable,
    "energy": EnergyTable,
    "pfl": PFLTable,
}


def controller_table(data: Mapping[str, Any], source: str, where: str = "controller") -> FamilyTable:
    """``data`` (a parsed ``[controller]`` table) checked against its family's table; ModelError naming
    ``source`` and ``where`` otherwise (an unknown ``type`` names the families)."""
    from underact.derive.schema import validate

    kind = data.get("type") if isinstance(data, Mapping) else None
    if kind not in FAMILY_TABLES:
        raise ModelError(
            "unknown controller type", field=f"{where}.type", value=kind, source=source, hint=", ".join(FAMILY_TABLES)
        )
    try:
        return validate(FAMILY_TABLES[str(kind)], data, source)
    except ModelError as err:
        raise err.under(where) from None
