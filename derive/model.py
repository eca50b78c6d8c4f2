"""The model every other part of underact consumes: derived in closed form, or recursive.

A :class:`DerivedModel` carries the symbolic H, C, G, T, V and the regressor; a
:class:`RecursiveModel` (a spatial arm whose closed form would take too long to derive) carries
the chain alone, and its dynamics are computed by the recursive algorithms (RNEA, CRBA, ABA,
traced in CasADi: ``derive.codegen.recursive``). Code that needs the closed form takes a
DerivedModel; code that works from the mechanics takes a :data:`Model`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Self

import numpy as np
import sympy as sp

from underact.derive.errors import ModelError
from underact.derive.origin import ModelOrigin
from underact.derive.spec import JointType

if TYPE_CHECKING:
    import control

    from underact.derive.profile import ModelProfile


@dataclass(frozen=True)
class Regressor:
    """Linear-in-parameters form H q'' + C q' + G + F(q') = Y θ.

    Y: (n, p) matrix of functions of q, q', q''; theta: p parameter monomials.
    Y_base: (n, b) columns of Y that are linearly independent; theta_base: b base
    (minimal identifiable) parameters, each a linear combination of ``theta``, with
    Y θ = Y_base θ_base identically.
    method: "exact" (rational row reduction of the canonical coefficients) or "numeric".
    """

    Y: sp.Matrix
    theta: list[sp.Expr]
    Y_base: sp.Matrix
    theta_base: list[sp.Expr]
    method: str


@dataclass(frozen=True)
class ModelMechanics:
    """What every model knows without its closed form — the fields :class:`DerivedModel` and
    :class:`RecursiveModel` share, and the methods on them.

    coordinates, velocities, accelerations: n symbols each (velocities ``<q>_dot``); joint_types (n);
    actuated / passive: coordinate indices; F: (n, 1) friction, viscous·q' + Coulomb·sign(q'); B: (n, m)
    input matrix, column k the unit vector of the k-th actuated joint; limits: per coordinate (lo, hi) or
    None; parameter_symbols: the model's parameters, their values from the parameter set ``active_set``
    ("" = ``default_set``) of ``parameter_sets``; source: the validated spec (derive.resolve.Resolved);
    profile: what the project knows about the model besides its mechanics (None: from its contents);
    origin: how it was loaded, to load it again (None: built in code).
    """

    name: str
    description: str
    kind: str
    coordinates: list[sp.Symbol]
    velocities: list[sp.Symbol]
    accelerations: list[sp.Symbol]
    joint_types: list[JointType]
    parameter_symbols: tuple[sp.Symbol, ...]
    parameter_sets: dict[str, dict[str, float]]
    default_set: str
    actuated: list[int]
    F: sp.Matrix
    B: sp.Matrix
    limits: list[tuple[float, float] | None]
    parameter_units: dict[str, str] = field(default_factory=dict)
    set_points: dict[str, dict[str, float]] = field(default_factory=dict)
    seconds: float = 0.0
    source: Any = None  # the validated spec (derive.resolve.Resolved) the model was derived from
    profile: ModelProfile = None  # type: ignore[assignment]  # None: the profile of the contents (__post_init__)
    active_set: str = ""  # "" = default_set
    origin: ModelOrigin | None = None  # how it was loaded (a generated folder's manifest records it)

    def __post_init__(self) -> None:
        if self.profile is None:  # a model built without one knows what its contents tell
            from underact.derive.profile import profile_for

            object.__setattr__(self, "profile", profile_for(self.kind))
        # frozen means frozen: the matrices too (``model.H[1, 1] = 0`` raises instead of changing the model)
        for name in ("H", "C", "G", "F", "B"):
            value = getattr(self, name, None)
            if isinstance(value, sp.MatrixBase) and not isinstance(value, sp.ImmutableMatrix):
                object.__setattr__(self, name, sp.ImmutableMatrix(value))

    @property
    def has_closed_form(self) -> bool:
        """True for a :class:`DerivedModel` (symbolic H, C, G), False for a :class:`RecursiveModel`."""
        return isinstance(self, DerivedModel)

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def m(self) -> int:
        return len(self.actuated)

    @property
    def passive(self) -> list[int]:
        return [i for i in range(self.n) if i not in self.actuated]

    @property
    def permutation(self) -> list[int]:
        return list(self.actuated) + self.passive

    @property
    def fully_actuated(self) -> bool:
        return not self.passive

    @property
    def parameter_set(self) -> str:
        """The name of the parameter set whose values this model uses."""
        return self.active_set or self.default_set

    @property
    def parameters(self) -> dict[sp.Symbol, float]:
        """Symbol -> value in the active parameter set."""
        return self.parameter_values()

    def with_parameter_set(self, name: str) -> Self:
        """The same model using the values of parameter set ``name`` everywhere."""
        self.parameter_values(name)  # names the sets if ``name`` is not one
        return replace(self, active_set=name)

    def parameter_values(self, parameter_set: str | None = None) -> dict[sp.Symbol, float]:
        """Symbol -> value for a named parameter set (default: the active set)."""
        name = parameter_set or self.parameter_set
        if name not in self.parameter_sets:
            raise ModelError(
                "unknown parameter set",
                field="parameter_set",
                value=name,
                hint=f"model {self.name} has: {', '.join(self.parameter_sets)}",
            )
        by_name = self.parameter_sets[name]
        return {s: by_name[str(s)] for s in self.parameter_symbols}

    def point(self, set_point: str | Mapping[str, float] | Sequence[float]) -> list[float]:
        """A set point as coordinates (n,) [rad or m]: a named set point of the model, {coordinate: value}
        naming every coordinate, or the n values in coordinate order; a ModelError otherwise."""
        names = [str(q) for q in self.coordinates]
        if isinstance(set_point, str):
            if set_point not in self.set_points:
                named = f"named set points: {', '.join(self.set_points)}" if self.set_points else "it names none"
                every = ",".join(f"{q}=…" for q in names)
                raise ModelError(
                    "unknown set point",
                    field="set_point",
                    value=set_point,
                    hint=f"{named}; or give every coordinate's value ({every} on the command line)",
                )
            set_point = self.set_points[set_point]
        if isinstance(set_point, Mapping):
            missing = [k for k in names if k not in set_point]
            if missing or len(set_point) != len(names):
                raise ModelError(
                    "a set point names every coordinate",
                    field="set_point",
                    value=dict(set_point),
                    hint=", ".join(names),
                )
            return [float(set_point[k]) for k in names]
        values = [float(v) for v in set_point]
        if len(values) != len(names):
            raise ModelError(f"a set point has {len(names)} values", field="set_point", value=values)
        return values

    def linearize(self, set_point: str | Mapping[str, float] | Sequence[float]) -> control.StateSpace:
        """The linearization at the rest point (q*, 0) as a python-control StateSpace.

        States x = (q − q*, q'), shape (2n,); inputs the actuated joints' u − u*, (m,); outputs the
        states (C = I, D = 0). ``holding_input`` (m,) [N·m or N] is u* = g1(q*), the input that holds
        q* (an attribute of the returned system). A ModelError if (q*, 0) is no equilibrium (g2(q*) ≠ 0).
        """
        import control

        from underact.derive.controllers.lqr import _check_equilibrium
        from underact.derive.numeric import linearization

        q_eq = self.point(set_point)
        _check_equilibrium(self, q_eq)  # type: ignore[arg-type]
        A, B, u_eq = linearization(self, q_eq)  # type: ignore[arg-type]
        names = [str(q) for q in self.coordinates] + [str(v) for v in self.velocities]
        inputs = [str(self.coordinates[i]) for i in self.actuated]
        sys = control.ss(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1])), states=names,
                         inputs=[f"u_{k}" for k in inputs], outputs=names, name=self.name)  # fmt: skip
        sys.holding_input = np.asarray(u_eq, float)
        return sys

    def revolute(self) -> list[sp.Symbol]:
        """The revolute coordinates (angles on the torus)."""
        return [q for q, t in zip(self.coordinates, self.joint_types) if t is JointType.REVOLUTE]

    def state_symbols(self) -> list[sp.Symbol]:
        """x = (q, q'), shape (2n,)."""
        return list(self.coordinates) + list(self.velocities)

    def _repr_html_(self) -> str:
        """A small table for notebooks: the coordinates (actuated or passive, revolute or prismatic, limits),
        the parameter set and how the dynamics are known; every string escaped."""
        import html

        rows = "".join(
            f"<tr><td>{html.escape(str(q))}</td><td>{'actuated' if i in self.actuated else 'passive'}</td>"
            f"<td>{t.value}</td><td>{html.escape(str(self.limits[i]) if self.limits[i] else '—')}</td></tr>"
            for i, (q, t) in enumerate(zip(self.coordinates, self.joint_types))
        )
        how = "closed form" if self.has_closed_form else "recursive (no closed form)"
        return (
            f"<b>{html.escape(type(self).__name__)} {html.escape(self.name)}</b>: n = {self.n}, parameter set "
            f"{html.escape(self.parameter_set)}, {how}<table><tr><th>coordinate</th><th>joint</th><th>type</th>"
            f"<th>limits</th></tr>{rows}</table>"
        )

    def _row(self, base_params: object, ops: object) -> dict[str, object]:
        """The model's row of the build's summary table (``summary_row``)."""
        return {
            "model": self.name,
            "n": self.n,
            "actuated": ",".join(str(self.coordinates[i]) for i in self.actuated),
            "passive": ",".join(str(self.coordinates[i]) for i in self.passive) or "(fully actuated)",
            "params": len(self.parameter_symbols),
            "base_params": base_params,
            "ops(H,C,G)": ops,
            "seconds": round(self.seconds, 3),
        }

    def symbols_by_name(self) -> dict[str, sp.Symbol]:
        """Every name an expression of this model may use -> its symbol."""
        out = {str(s): s for s in self.parameter_symbols}
        out.update({str(s): s for s in self.coordinates + self.velocities + self.accelerations})
        return out


@dataclass(frozen=True, kw_only=True)
class DerivedModel(ModelMechanics):
    """H(q) q'' + C(q, q') q' + G(q) + F(q') = B u, with everything symbolic.

    coordinates, velocities, accelerations: n symbols each (velocities ``<q>_dot``).
    H: (n, n) mass matrix [kg·m² / kg·m / kg], symmetric.
    C: (n, n) Coriolis matrix from Christoffel symbols of the first kind (H' − 2C skew).
    G: (n, 1) gravity vector ∂V/∂q.
    F: (n, 1) friction: viscous·q' + Coulomb·sign(q').
    B: (n, m) input matrix; column k is the unit vector of the k-th actuated joint.
    T, V: kinetic and potential energy [J].
    actuated / passive: coordinate indices; ``permutation`` = actuated + passive, the
    reordering of the paper's (2.5) (actuated joints first).
    parameter_symbols: the model's parameters; their values come from one place, the
    parameter set ``active_set`` of ``parameter_sets`` (:meth:`with_parameter_set`).
    profile: what the project knows about the model besides its mechanics.
    Frozen: a model with other parameter values is a new model (:meth:`with_parameter_set`).
    """

    H: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    T: sp.Expr
    V: sp.Expr
    regressor: Regressor
    method: str = "trigpoly"

    def partition(self) -> dict[str, sp.Matrix]:
        """Blocks of the paper's (2.5) with actuated joints first: h11 (m×m), h12, h21, h22, c1.., g1, g2."""
        a, p = list(self.actuated), self.passive
        return {
            "h11": self.H.extract(a, a),
            "h12": self.H.extract(a, p),
            "h21": self.H.extract(p, a),
            "h22": self.H.extract(p, p),
            "c11": self.C.extract(a, a),
            "c12": self.C.extract(a, p),
            "c21": self.C.extract(p, a),
            "c22": self.C.extract(p, p),
            "g1": self.G.extract(a, [0]),
            "g2": self.G.extract(p, [0]),
        }

    def __repr__(self) -> str:
        return _short_repr(self, f"closed form, {self.method}")

    def summary_row(self) -> dict[str, object]:
        ops = sum(sp.count_ops(e) for e in list(self.H) + list(self.C) + list(self.G))
        return self._row(len(self.regressor.theta_base), ops)


@dataclass(frozen=True, kw_only=True)
class RecursiveModel(ModelMechanics):
    """A chain's model without its closed form: H(q) q'' + C(q, q') q' + G(q) + F(q') = B u, where H, C, G
    are computed by the recursive algorithms on ``source`` (a resolved chain) rather than written out.

    The fields mean what :class:`DerivedModel`'s do; F (n, 1) and B (n, m) are symbolic (they are small
    whatever the chain). closed_form_cost: why the closed form was not derived (the estimate, in words).
    """

    closed_form_cost: str = ""

    method = "recursive"

    def __repr__(self) -> str:
        return _short_repr(self, "recursive: no closed form")

    def summary_row(self) -> dict[str, object]:
        return self._row("-", "recursive")


def _short_repr(model: ModelMechanics, how: str) -> str:
    """One line: the name, the coordinates, which are passive, the parameter set and how the dynamics are known."""
    passive = ", ".join(str(model.coordinates[i]) for i in model.passive) or "none"
    return (
        f"<{type(model).__name__} {model.name}: n = {model.n} ({', '.join(map(str, model.coordinates))}), "
        f"passive {passive}, parameter set {model.parameter_set}, {how}>"
    )


Model = DerivedModel | RecursiveModel
"""Either kind of model: what code that works from the mechanics alone accepts."""


def require_closed_form(model: Model, what: str) -> DerivedModel:
    """``model`` itself if it has its closed form; else a ModelError saying that ``what`` needs one and how."""
    if isinstance(model, DerivedModel):
        return model
    raise ModelError(
        f"{what} needs the closed form H, C, G, which model {model.name} does not have ({model.closed_form_cost})",
        field="model",
        value=model.name,
        hint="derive the closed form: --lock the joints the task does not move, or raise --closed-form-limit SECONDS "
        "(generate, validate, firmware, setpoint, verify and an LQR work without it)",
    )
