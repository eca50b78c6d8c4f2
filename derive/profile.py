"""What the project knows about one model besides its mechanics, in one place: its profile.

A built-in model's module builds its spec with a :class:`ModelProfile` (the paper's AVSC
design for it, the controllers its generated C carries, the independent reference that
judges that C); a model file or a Python spec without one gets :func:`profile_for` of
its own contents. Every consumer asks ``model.profile``, never the model's name.
"""

from __future__ import annotations

import enum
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


@dataclass(frozen=True)
class EmitAVSC:
    """Emit the model's AVSC design as controller ``name`` (a boundary layer: switching sat/tanh, width ε)."""

    name: str = "avsc"
    switching: Switching = Switching.SIGN
    epsilon: float = 0.05

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        if profile.avsc is None:
            raise ModelError(
                "the profile emits an AVSC but has no AVSC design",
                field="profile.avsc",
                value=None,
                hint="give the profile an AVSCDesign",
            )
        if self.switching is Switching.SIGN:
            return [profile.avsc.law(model, self.name)]
        return [profile.avsc.law(model, self.name, switching=self.switching, epsilon=self.epsilon)]


@dataclass(frozen=True)
class EmitLQR:
    """Emit an LQR (Q = I, R = I) at the first named set point that is a stabilizable equilibrium (none if none is)."""

    name: str = "lqr"

    def build(self, model: DerivedModel, profile: ModelProfile) -> list[ControllerLaw]:
        from underact.derive.controllers.lqr import lqr

        for point in model.set_points.values():
            try:
                return [lqr(model, [point[str(q)] for q in model.coordinates])]
            except ModelError:
                continue
        return []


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
