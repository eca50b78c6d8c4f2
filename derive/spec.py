"""Describing a manipulator: the public, typed model specification.

Two forms:

- :class:`ChainModel` — a serial chain of rigid links, URDF-like: each :class:`Joint` is
  revolute or prismatic about an ``axis`` of its own frame, placed relative to the parent
  frame by an :class:`Origin` (translation ``xyz`` [m], then roll-pitch-yaw ``rpy`` [rad],
  R = Rz(yaw)·Ry(pitch)·Rx(roll) as in URDF), and carries the :class:`Link` that moves with
  it (mass [kg], centre of mass [m] and 3×3 inertia tensor about the COM [kg·m²], both in
  the joint's frame).
- :class:`EnergyModel` — generalized coordinates with a kinetic energy T(q, q') and a
  potential energy V(q), for mechanisms the chain form does not fit.

Scalars are numbers, sympy expressions in the declared parameter symbols, or strings in
the restricted grammar of :mod:`derive.expr`. Every :class:`Parameter` has a nominal
value; ``parameter_sets`` name alternative values. :func:`derive.resolve.resolve` turns a
spec into exact sympy data and validates it.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeAlias

import sympy as sp

ExprLike: TypeAlias = int | float | str | sp.Expr
Vector3: TypeAlias = Sequence[ExprLike]


class JointType(str, enum.Enum):
    """Kind of a joint (or of a generalized coordinate in an EnergyModel)."""

    REVOLUTE = "revolute"  # coordinate is an angle [rad]; appears through sin/cos
    PRISMATIC = "prismatic"  # coordinate is a displacement [m]


if TYPE_CHECKING:
    from underact.derive.profile import ModelProfile


@dataclass(frozen=True)
class Parameter:
    """A named physical parameter with its nominal value.

    name: identifier used in expressions (e.g. ``m1``).
    value: nominal value in SI units.
    unit: unit string for documentation (``kg``, ``m``, ``kg*m^2``).
    """

    name: str
    value: float
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Origin:
    """Pose of a joint frame in its parent frame: translation xyz [m], then rotation rpy [rad]."""

    xyz: Vector3 = (0, 0, 0)
    rpy: Vector3 = (0, 0, 0)


@dataclass(frozen=True)
class Link:
    """Rigid body carried by a joint.

    mass: [kg], positive.
    com: centre of mass in the joint frame [m], shape (3,).
    inertia: inertia tensor about the COM in the joint frame [kg·m²], shape (3, 3),
        symmetric positive semi-definite and satisfying the triangle inequality.
    """

    mass: ExprLike
    com: Vector3 = (0, 0, 0)
    inertia: Sequence[Sequence[ExprLike]] = ((0, 0, 0), (0, 0, 0), (0, 0, 0))


@dataclass(frozen=True)
class Friction:
    """Joint friction: viscous [N·m·s/rad or N·s/m] and Coulomb [N·m or N] coefficients."""

    viscous: ExprLike = 0
    coulomb: ExprLike = 0


@dataclass(frozen=True)
class Limits:
    """Joint position limits [rad or m], lower < upper."""

    lower: float
    upper: float


BASE = ""
"""``Joint.parent`` of a joint mounted on the base (the fixed root link)."""


@dataclass(frozen=True)
class Mimic:
    """A joint that moves with another: its position is ``multiplier · q_leader + offset`` [rad or m] (URDF's
    ``<mimic>``). It is no coordinate of its own; its link's inertia acts on the leader's coordinate."""

    leader: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Joint:
    """One joint of a kinematic tree and the link that moves with it.

    parent: the name of the joint whose link this joint is mounted on; :data:`BASE` (``""``)
        for the base; None (the default): the joint listed just before it (the base for the
        first), which makes a plain list of joints a serial chain. A parent is listed before
        its children, so the joints are in topological order (Featherstone's λ(i) < i).
    mimic: the joint moves with another (:class:`Mimic`) instead of having a coordinate of its own.
    """

    name: str
    type: JointType | str
    link: Link
    axis: Vector3 = (0, 0, 1)
    origin: Origin = Origin()
    friction: Friction = Friction()
    limits: Limits | None = None
    description: str = ""
    parent: str | None = None
    mimic: Mimic | None = None


@dataclass(frozen=True)
class Coordinate:
    """A generalized coordinate of an EnergyModel; its velocity is named ``<name>_dot``."""

    name: str
    type: JointType | str = JointType.REVOLUTE
    friction: Friction = Friction()
    limits: Limits | None = None
    description: str = ""


@dataclass(frozen=True)
class ChainModel:
    """A chain (or tree) of rigid links (see the module docstring).

    joints: from the base outwards; a joint's ``parent`` (default: the joint before it)
        makes branches (a gripper's two fingers) — a kinematic tree.
    actuated: names of the joints that have an actuator; the others are passive.
    gravity: gravity acceleration vector in the base frame [m/s²], e.g. (0, "-g", 0).
    default_set: name of the parameter set formed by the parameters' own values.
    set_points: named configurations of interest, name -> {coordinate: value [rad or m]}
        (e.g. "upright"); verify checks their admissibility and controllability.
    profile: what the project knows about the model besides its mechanics (controller
        designs, emitted controllers, reference); None: derived from the contents.
    """

    name: str
    joints: Sequence[Joint]
    actuated: Sequence[str]
    parameters: Sequence[Parameter] = ()
    gravity: Vector3 = (0, 0, 0)
    parameter_sets: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    default_set: str = "nominal"
    description: str = ""
    set_points: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    profile: ModelProfile | None = None


@dataclass(frozen=True)
class EnergyModel:
    """A model given by T(q, q') and V(q) in generalized coordinates.

    kinetic: kinetic energy [J], a quadratic form in the velocities ``<coordinate>_dot``.
    potential: potential energy [J], a function of the coordinates only.
    profile: as for :class:`ChainModel`.
    """

    name: str
    coordinates: Sequence[Coordinate]
    kinetic: ExprLike
    potential: ExprLike
    actuated: Sequence[str]
    parameters: Sequence[Parameter] = ()
    parameter_sets: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    default_set: str = "nominal"
    description: str = ""
    set_points: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    profile: ModelProfile | None = None


ModelSpec: TypeAlias = ChainModel | EnergyModel
