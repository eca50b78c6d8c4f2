"""What the project knows about one model besides its mechanics, in one place: its profile.

A built-in model's module builds its spec with a :class:`ModelProfile` (the paper's AVSC
design for it, the controllers its generated C carries, the independent reference that
judges that C); a model file or a Python spec without one gets :func:`profile_for` of
its own contents. Every consumer asks ``model.profile``, never the model's name.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, TypeAlias

from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis, avsc
from underact.derive.controllers.law import ControllerLaw, Switching
from underact.derive.errors import ModelError

if TYPE_CHECKING:
    from underact.derive.model import DerivedModel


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


def c_identifier(label: str) -> str:
    """A set point's name as part of a C identifier: letters, digits and _ kept, anything else _."""
    return re.sub(r"\W", "_", label, flags=re.ASCII) or "_"


def _named_point(model: DerivedModel, name: str, what: str) -> list[float]:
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

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        import numpy as np

        from underact.derive.controllers.lqr import lqr

        if self.q_weights is not None and len(self.q_weights) != 2 * model.n:
            raise ModelError(
                f"q_weights needs {2 * model.n} entries (q then q')",
                field=f"controllers.{self.name}.q_weights",
                value=list(self.q_weights),
            )
        Q = None if self.q_weights is None else np.diag(self.q_weights)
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


@dataclass(frozen=True)
class EmitBangBang:
    """Emit the paper's bang-bang swing-up (4.4) with levels c1, c2 [N·m]."""

    c1: float = 0.05
    c2: float = 0.05

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        from underact.derive.controllers.swingup import bang_bang

        return [bang_bang(model, self.c1, self.c2)]


Emit: TypeAlias = EmitAVSC | EmitLQR | EmitBangBang


@dataclass(frozen=True)
class ModelProfile:
    """Everything known about a model besides its mechanics.

    avsc: the AVSC design (None: the general basis and unit gains, and no AVSC in the C).
    emit: the controllers its generated C carries, in order.
    reference: the independent reference for validating the generated dynamics.
    loop_reference: the reference for long closed loops (None: ``reference``).
    """

    avsc: AVSCDesign | None = None
    emit: tuple[Emit, ...] = (EmitLQR(),)
    reference: DynamicsReference = DynamicsReference.RNEA
    loop_reference: DynamicsReference | None = None

    def controllers(self, model: DerivedModel) -> list[ControllerLaw]:
        """The laws emitted to C for ``model``, in the order of ``emit``."""
        return [law for recipe in self.emit for law in recipe.build(model, self)]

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
