"""What the project knows about one model besides its mechanics, in one place: its profile.

A built-in model's module builds its spec with a :class:`ModelProfile` (the paper's AVSC
design for it, the controllers its generated C carries, the independent reference that
judges that C); a model file or a Python spec without one gets :func:`profile_for` of
its own contents. Every consumer asks ``model.profile``, never the model's name.
"""

from __future__ import annotations

import enum
import inspect
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, TypeAlias

from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis, avsc
from underact.derive.controllers.law import ControllerLaw, SwingUpGains, Switching
from underact.derive.controllers.swingup import bang_bang
from underact.derive.errors import ModelError

if TYPE_CHECKING:
    import numpy as np

    from underact.derive.model import DerivedModel, Model


class DynamicsReference(enum.Enum):
    """The independent numpy reference that judges a model's generated dynamics (``verify`` maps it to code).

    RNEA: recursive Newton–Euler on the chain's spec (axes, origins, masses, inertias).
    FURUTA_PAPER: the paper's closed form (4.2) with one pendulum mass (README, paper errata 6, 7).
    PENDUBOT_PAPER: the paper's (3.6)/(3.8), with gravity g along −y when the model has a
    parameter ``g``: scalar and fast, for long closed loops.
    NONE: no independent reference is known (an energy model from a file).
    """

    RNEA = "rnea"
    FURUTA_PAPER = "furuta-paper"
    PENDUBOT_PAPER = "pendubot-paper"
    NONE = "none"


@dataclass(frozen=True)
class AVSCDesign:
    """The AVSC a model is designed with: bounding basis, default gains and options.

    gains: k1…k5, Gamma_a…, Gamma_b… (missing ones are 1); k1, k2 are also the sliding
    gains ``underact verify`` certifies the uncertainty bounds with.
    """

    basis: BoundingBasis = BoundingBasis.GENERAL
    gains: Mapping[str, float] = field(default_factory=dict)
    options: AVSCOptions = field(default_factory=AVSCOptions)

    def law(self, model: DerivedModel, name: str = "avsc", **changes: object) -> ControllerLaw:
        """The AVSC for ``model`` with this design; ``changes`` replace fields of the options."""
        return avsc(model, self.basis, replace(self.options, **changes), dict(self.gains), name=name)  # type: ignore[arg-type]

    @property
    def sliding_gains(self) -> tuple[float, float]:
        """(k1, k2) of s1 = e1' + k1 e1 and s2 = e2' + k2 e2."""
        return float(self.gains.get("k1", 1.0)), float(self.gains.get("k2", 1.0))


def state_box(model: Model, box: Mapping[str, float] | None, field: str) -> list[float] | None:
    """A per-state table (names of q and q') as a vector in the state order, missing entries 0 (None: no table);
    ModelError naming ``field``.NAME for a name that is no state."""
    if not box:
        return None
    names = [str(s) for s in model.coordinates + model.velocities]
    for name in box:
        if name not in names:
            raise ModelError("catch names no state", field=f"{field}.{name}", hint=f"states: {', '.join(names)}")
    return [float(box.get(s, 0.0)) for s in names]


def c_identifier(label: str) -> str:
    """A set point's name as part of a C identifier: letters, digits and _ kept, anything else _."""
    return re.sub(r"\W", "_", label, flags=re.ASCII) or "_"


def state_weights(model: Model, weights: Sequence[float] | None, where: str) -> np.ndarray | None:
    """Q = diag(weights), (2n, 2n), for the state (q, q'); None for None; a ModelError at ``where`` otherwise."""
    import numpy as np

    if weights is None:
        return None
    if len(weights) != 2 * model.n:
        raise ModelError(f"q_weights needs {2 * model.n} entries (q then q')", field=where, value=list(weights))
    return np.diag(np.asarray(weights, float))


def _named_point(model: Model, name: str, what: str) -> list[float]:
    if name not in model.set_points:
        raise ModelError(
            "unknown set point",
            field=f"{what}.set_point",
            value=name,
            hint=f"the model's named set points: {', '.join(model.set_points) or 'none (add [set_points.NAME])'}",
        )
    return [model.set_points[name][str(q)] for q in model.coordinates]


@dataclass(frozen=True)
class EmitAVSC:
    """Emit an AVSC as controller ``name``: the profile's design (or ``design``), optionally with a boundary
    layer (switching sat/tanh, width ε), running to the named ``set_point`` (default: the model's first)."""

    name: str = "avsc"
    switching: Switching = Switching.SIGN
    epsilon: float = 0.05
    design: AVSCDesign | None = None
    set_point: str | None = None
    point: tuple[float, ...] | None = None  # explicit coordinates (q), overriding set_point

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        design = self.design or profile.avsc
        if design is None:
            raise ModelError(
                "the profile emits an AVSC but has no AVSC design",
                field=f"controllers.{self.name}",
                value=None,
                hint="give the controller gains and a basis, or the profile an AVSCDesign",
            )
        law = (
            design.law(model, self.name)
            if self.switching is Switching.SIGN
            else design.law(model, self.name, switching=self.switching, epsilon=self.epsilon)
        )
        if self.point is not None:
            law.reference = tuple(float(v) for v in self.point)
        elif self.set_point is not None:
            law.reference = tuple(_named_point(model, self.set_point, f"controllers.{self.name}"))
        return [law]


@dataclass(frozen=True)
class EmitLQR:
    """Emit an LQR at the named ``set_point`` (or at the coordinates ``point``), or (both None) one at every
    named set point that is a stabilizable equilibrium: the first is ``name``, the others
    ``name_<set point>`` (none if none is). Q = diag(q_weights) (None: I), R = r_weight·I, |u| ≤ u_max."""

    name: str = "lqr"
    set_point: str | None = None
    q_weights: tuple[float, ...] | None = None
    r_weight: float = 1.0
    u_max: float | None = None
    point: tuple[float, ...] | None = None

    def build(self, model: Model, profile: ModelProfile) -> list[ControllerLaw]:
        import numpy as np

        from underact.derive.controllers.lqr import lqr

        Q = state_weights(model, self.q_weights, f"controllers.{self.name}.q_weights")
        R = None if self.r_weight == 1.0 else np.eye(model.m) * self.r_weight

        def design(point: list[float], name: str) -> ControllerLaw:
            law = lqr(model, point, Q, R, self.u_max)
            return law if name == "lqr" else replace(law, name=name)

        if self.point is not None or self.set_point is not None:
            try:
                point = (
                    [float(v) for v in self.point]
                    if self.point is not None
                    else _named_point(model, str(self.set_point), f"controllers.{self.name}")
                )
                return [design(point, self.name)]
            except ModelError as err:
                raise err.under(f"controllers.{self.name}") from None
        laws: list[ControllerLaw] = []
        for label, named in model.set_points.items():
            try:
                name = self.name if not laws else f"{self.name}_{c_identifier(label)}"
                laws.append(design([named[str(q)] for q in model.coordinates], name))
            except ModelError:
                continue  # not an equilibrium, or not stabilizable there
        return laws


def _default(function: Any, argument: str) -> Any:
    """A design function's default for ``argument``: a recipe's defaults are its builder's, written once."""
    return inspect.signature(function).parameters[argument].default


@dataclass(frozen=True)
class EmitTable:
    """Emit the law a controller table describes (:mod:`underact.derive.controllers.tables`: a model file's
    ``[controllers.NAME]`` of a family without its own recipe, a built-in model's sliding-mode design) as
    controller ``name``, at the coordinates ``point`` [rad or m], else the named ``set_point``, else the
    table's default (the model's first)."""

    name: str
    table: Any  # a FamilyTable
    set_point: str | None = None
    point: tuple[float, ...] | None = None

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        where = f"controllers.{self.name}"
        if self.point is not None:
            return [replace(self.table.build(model, [float(v) for v in self.point], where), name=self.name)]
        label = self.set_point or self.table.default_set_point(model)
        if label is None:
            raise ModelError(
                "the controller needs a set point", field=where, hint="add [set_points.NAME], or --set-point q1=…"
            )
        law = self.table.build(model, _named_point(model, label, where), where)
        return [replace(law, name=self.name)]


@dataclass(frozen=True)
class EmitBangBang:
    """Emit the paper's bang-bang swing-up (4.4) with levels c1, c2 [N·m]."""

    c1: float = _default(bang_bang, "c1")
    c2: float = _default(bang_bang, "c2")

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        from underact.derive.controllers.swingup import bang_bang

        return [bang_bang(model, self.c1, self.c2)]


@dataclass(frozen=True)
class HybridDesign:
    """A model's hybrid controller (derive.controllers.hybrid): swing-up, latched catch, DLQR balance, brake.

    set_point: the named set point it balances at; Ts [s] and delay_steps [samples]: the loop it is designed for;
    u_max [N·m or N]; q_weights: (2n) DLQR state weights (q then q'), r_weight: R = r_weight·I;
    catch: the largest |x̃| per state name [rad, m, rad/s, m/s] caught inside u_max (R is raised for it,
    and the catch ellipsoid is kept inside it); catch_factor, hysteresis: ρ_catch and ρ_release;
    (The names are the hybrid controller table's, derive.controllers.tables.HybridTable.)
    velocity_filter_hz: the controller estimates velocities from the angles (None: it reads x's);
    integral: {coordinate: weight} integral action on those errors while balancing (reset in the other modes).
    """

    u_max: float
    q_weights: tuple[float, ...]
    r_weight: float = 1.0
    catch: Mapping[str, float] | None = None
    swing: SwingUpGains = field(default_factory=SwingUpGains)
    catch_factor: float = 1.0
    hysteresis: float = 2.0
    Ts: float = 1e-3
    delay_steps: int = 1
    velocity_filter_hz: float | None = 50.0
    set_point: str = "upright"
    integral: Mapping[str, float] | None = None  # {coordinate: weight}: integral action while balancing
    tight_q_weights: tuple[float, ...] | None = None  # a stiffer DLQR once the catch has settled
    tight_r_weight: float | None = None
    parameter_set: str | None = None  # the model's parameter set the design is for (None: any)

    def law(self, model: DerivedModel, point: list[float] | None = None) -> ControllerLaw:
        """The hybrid law for ``model`` at ``point`` (default: the named set point), velocity estimate included."""
        import numpy as np

        from underact.derive.controllers.estimator import with_velocity_estimate
        from underact.derive.controllers.hybrid import hybrid

        Q = state_weights(model, self.q_weights, "controller.q_weights")
        box = state_box(model, self.catch, "controller.catch")
        q_up = point if point is not None else _named_point(model, self.set_point, "controller")
        coords = [str(q) for q in model.coordinates]
        for name in self.integral or {}:
            if name not in coords:
                raise ModelError(
                    "integral names no coordinate", field=f"controller.integral.{name}", hint=", ".join(coords)
                )
        integral = {coords.index(k): float(v) for k, v in (self.integral or {}).items()}
        law = hybrid(
            model, q_up, self.Ts, self.u_max, self.delay_steps, Q, np.eye(model.m) * self.r_weight,
            box, self.swing, self.catch_factor, self.hysteresis, integral,
            state_weights(model, self.tight_q_weights, "controller.tight_q_weights") if self.tight_q_weights else None,
            np.eye(model.m) * self.tight_r_weight if self.tight_r_weight is not None else None,
        )  # fmt: skip
        if self.velocity_filter_hz is not None:
            law = with_velocity_estimate(law, self.velocity_filter_hz, self.Ts)
        return law


@dataclass(frozen=True)
class EmitHybrid:
    """Emit the profile's hybrid controller (its :class:`HybridDesign`) as controller ``name``."""

    name: str = "hybrid"

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        if profile.hybrid is None:
            raise ModelError(
                "this model's profile has no hybrid design",
                field="--controller",
                value=self.name,
                hint='a scenario can give one: [controller] type = "hybrid" with u_max (docs/campaigns.md)',
            )
        design = profile.hybrid
        if design.parameter_set is not None and model.parameter_set != design.parameter_set:
            return []  # designed for another parameter set: not emitted here (requested_laws says why if asked)
        return [replace(design.law(model), name=self.name)]


Emit: TypeAlias = EmitAVSC | EmitLQR | EmitBangBang | EmitHybrid | EmitTable


@dataclass(frozen=True)
class BenchTargets:
    """What ``underact bench dynamics`` holds the model's generated forward dynamics to (None: no target).

    forward_dynamics_ns: [ns per call], set on a machine where Pinocchio's ABA took ``aba_ns_where_set`` [ns]
    (the bench also reports it scaled by this run's ABA); fd_vs_aba: at least this many times faster than
    Pinocchio's ABA; fd_error: its relative error against 40 digits at most this. codegen: the model is one of
    ``underact bench codegen``'s default models.
    """

    forward_dynamics_ns: float | None = None
    aba_ns_where_set: float | None = None
    fd_vs_aba: float | None = None
    fd_error: float | None = None
    codegen: bool = False


@dataclass(frozen=True)
class ModelProfile:
    """Everything known about a model besides its mechanics.

    avsc: the AVSC design (None: the general basis and unit gains, and no AVSC in the C).
    hybrid: the hybrid swing-up/balance design (None: none is known; a scenario can give one).
    asmc: the sliding-mode balance design ``--controller asmc`` builds and ``verify`` certifies: an
    :class:`EmitTable` of an ASMC table (derive.controllers.tables.ASMCTable; None: that table's defaults).
    emit: the controllers its generated C carries, in order.
    reference: the independent reference for validating the generated dynamics.
    loop_reference: the reference for long closed loops (None: ``reference``).
    bench: the benchmark's targets for it.
    """

    avsc: AVSCDesign | None = None
    emit: tuple[Emit, ...] = (EmitLQR(),)
    hybrid: HybridDesign | None = None
    asmc: EmitTable | None = None
    reference: DynamicsReference = DynamicsReference.RNEA
    loop_reference: DynamicsReference | None = None
    bench: BenchTargets = field(default_factory=BenchTargets)

    def controllers(self, model: Model) -> list[ControllerLaw]:
        """The laws emitted to C for ``model``, in the order of ``emit``; for a model without its closed form
        (:class:`~underact.derive.model.RecursiveModel`) the LQRs only (the other laws are built from H, C, G)."""
        from underact.derive.model import RecursiveModel

        if isinstance(model, RecursiveModel):
            return [law for recipe in self.emit if isinstance(recipe, EmitLQR) for law in recipe.build(model, self)]
        return [law for recipe in self.emit for law in recipe.build(model, self)]

    @property
    def sliding_mode(self) -> EmitTable:
        """The sliding-mode balance design: ``asmc``, else the ASMC table's defaults."""
        from underact.derive.controllers.tables import ASMCTable

        return self.asmc if self.asmc is not None else EmitTable("asmc", ASMCTable(type="asmc"))

    @property
    def sliding_gains(self) -> tuple[float, float]:
        """(k1, k2) for the uncertainty-bound certificate: the design's, else (1, 1)."""
        return self.avsc.sliding_gains if self.avsc is not None else (1.0, 1.0)

    @property
    def bounding_basis(self) -> BoundingBasis:
        return self.avsc.basis if self.avsc is not None else BoundingBasis.GENERAL

    @property
    def closed_loop_reference(self) -> DynamicsReference:
        return self.loop_reference or self.reference


def profile_for(kind: str) -> ModelProfile:
    """The profile a model gets from its own contents: RNEA for a chain, no reference for an energy model."""
    return ModelProfile(reference=DynamicsReference.RNEA if kind == "chain" else DynamicsReference.NONE)
