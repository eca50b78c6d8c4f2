"""Validate a model spec and turn it into exact sympy data (:class:`Resolved`).

All validation lives here, so a model from Python and one from TOML are checked by the
same code and fail with the same :class:`~underact.derive.errors.ModelError` naming the field path
(``joints[1].link.inertia``), the value and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from underact.derive.codegen.ctext import IDENTIFIER, check_identifier
from underact.derive.errors import ModelError
from underact.derive.expr import RESERVED, float_value, parse_expression
from underact.derive.rotation import exact_rotation, exact_unit_vector
from underact.derive.spec import (
    BASE,
    ChainModel,
    Coordinate,
    EnergyModel,
    Friction,
    Joint,
    JointType,
    Limits,
    Mimic,
    ModelSpec,
    Parameter,
)

if TYPE_CHECKING:
    from underact.derive.profile import ModelProfile

# names sympy's parser would not read back as plain symbols
_SYMPY_CLASHES = frozenset(
    {"I", "E", "S", "N", "O", "Q", "oo", "zoo", "nan", "beta", "gamma", "zeta", "Lambda", "lambda"}
)


@dataclass
class ResolvedJoint:
    name: str
    type: JointType
    axis: sp.Matrix  # (3, 1) unit vector, exact
    xyz: sp.Matrix  # (3, 1) [m]
    rotation: sp.Matrix  # (3, 3) fixed rotation parent -> joint frame
    rpy: sp.Matrix  # (3, 1) roll, pitch, yaw [rad] that define ``rotation``
    mass: sp.Expr
    com: sp.Matrix  # (3, 1)
    inertia: sp.Matrix  # (3, 3) about COM, joint frame
    parent: int = -1  # index of the joint this one is mounted on (λ(k) < k); −1: the base
    coordinate: int = -1  # the coordinate that moves it (its own, or a mimic joint's leader's)
    multiplier: sp.Expr = sp.S.One  # joint position = multiplier · q[coordinate] + offset
    offset: sp.Expr = sp.S.Zero

    @property
    def mimics(self) -> bool:
        return not (self.multiplier == 1 and self.offset == 0)


@dataclass
class Resolved:
    """Exact, validated model data. ``kind`` is "chain" or "energy"."""

    name: str
    kind: str
    description: str
    coordinates: list[sp.Symbol]
    joint_types: list[JointType]
    velocities: list[sp.Symbol]
    accelerations: list[sp.Symbol]
    parameters: dict[sp.Symbol, float]  # symbol -> nominal value (default set)
    parameter_info: dict[str, Parameter]
    parameter_sets: dict[str, dict[str, float]]  # set name -> complete name -> value map
    default_set: str
    actuated: list[int]  # indices into coordinates, in declared order
    viscous: list[sp.Expr]
    coulomb: list[sp.Expr]
    limits: list[tuple[float, float] | None]
    joints: list[ResolvedJoint] = field(default_factory=list)  # chain only
    gravity: sp.Matrix | None = None  # chain only
    kinetic: sp.Expr | None = None  # energy only
    potential: sp.Expr | None = None  # energy only
    set_points: dict[str, dict[str, float]] = field(default_factory=dict)
    profile: ModelProfile | None = None  # None: derived from the contents (derive.profile.profile_for)
    rotation_deviation: float = 0.0  # largest |angle encoded by an exact joint rotation − angle given| [rad]

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def parents(self) -> list[int]:
        """λ: the index of each joint's parent joint (−1: the base), λ(k) < k; a chain's is k − 1."""
        return [j.parent for j in self.joints]

    @property
    def has_mimic(self) -> bool:
        """Some joint moves with another's coordinate (joints and coordinates are then not one to one)."""
        return any(j.mimics or j.coordinate != k for k, j in enumerate(self.joints))

    def support(self, k: int) -> list[int]:
        """The joints that move link ``k``: k and its ancestors, from k towards the base (Featherstone's κ)."""
        out = []
        while k >= 0:
            out.append(k)
            k = self.joints[k].parent
        return out

    def fingerprint(self) -> str:
        """A stable text of everything that determines the derivation (for cache keys)."""
        parts = [
            self.name,
            self.kind,
            repr([str(c) for c in self.coordinates]),
            repr([t.value for t in self.joint_types]),
        ]
        parts.append(repr(sorted((str(k), v) for k, v in self.parameters.items())))
        parts.append(repr(self.actuated))
        parts.append(repr(sorted(self.set_points.items())))
        parts.append(repr(sorted((k, sorted(v.items())) for k, v in self.parameter_sets.items())))
        parts.append(repr(self.profile))
        parts += [sp.srepr(e) for e in self.viscous + self.coulomb]
        for k, j in enumerate(self.joints):
            if j.parent != k - 1:  # a branch of a tree (a chain's texts, and so its cache keys, stay as they were)
                parts.append(f"parent={j.parent}")
            if j.coordinate != k or j.mimics:  # a mimic joint (or a joint after one)
                parts.append(f"coordinate={j.coordinate} {sp.srepr(j.multiplier)} {sp.srepr(j.offset)}")
            parts += [j.name, j.type.value] + [
                sp.srepr(x) for x in (j.axis, j.xyz, j.rotation, j.mass, j.com, j.inertia)
            ]
        for e in (self.gravity, self.kinetic, self.potential):
            parts.append(sp.srepr(e) if e is not None else "-")
        return "\n".join(parts)


def _check_name(name: object, fieldpath: str, what: str) -> str:
    if not isinstance(name, str):
        raise ModelError(f"{what} name must be a string", field=fieldpath, value=name)
    if not IDENTIFIER.match(name):  # one rule for names, in derive.codegen.ctext (\Z: no trailing newline)
        raise ModelError(
            f"{what} name is not an identifier",
            field=fieldpath,
            value=name,
            hint="use letters, digits and _ and start with a letter, e.g. theta1",
        )
    if name in RESERVED or name in _SYMPY_CLASHES:
        raise ModelError(
            f"{what} name is reserved", field=fieldpath, value=name, hint="choose another name, e.g. add a digit"
        )
    return name


def _number(value: object, fieldpath: str, what: str = "a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, Fraction)):
        raise ModelError(f"expected {what}, got {type(value).__name__}", field=fieldpath, value=value)
    v = float(value)
    if not math.isfinite(v):
        raise ModelError("value must be finite", field=fieldpath, value=value)
    return v


def _parameter_value(value: object, fieldpath: str) -> float:
    v = _number(value, fieldpath)
    if v != 0 and not MIN_PARAMETER <= abs(v) <= MAX_VALUE:
        raise ModelError(
            f"parameter value is outside 0 or [{MIN_PARAMETER:g}, {MAX_VALUE:g}] in magnitude",
            field=fieldpath,
            value=value,
            hint="give it in SI units (kg, m, kg·m², s); underact computes in double precision",
        )
    return v


def exact(value: int | float) -> sp.Rational:
    """The exact rational a decimal literal denotes (0.1 -> 1/10, not the binary float)."""
    frac = Fraction(repr(value)) if isinstance(value, float) else Fraction(value)
    return sp.Rational(frac.numerator, frac.denominator)


class _Scope:
    """Resolves ExprLike values against the declared names."""

    def __init__(self, names: Mapping[str, sp.Symbol]) -> None:
        self.names = dict(names)
        self.symbols = set(names.values())

    def expr(self, value: object, fieldpath: str) -> sp.Expr:
        if isinstance(value, bool):
            raise ModelError("expected a number or an expression string, got bool", field=fieldpath, value=value)
        if isinstance(value, (int, float)):
            v = float(value) if abs(value) < 10**400 else math.inf
            if not math.isfinite(v):
                raise ModelError("value must be finite", field=fieldpath, value=value)
            if v != 0 and not 1e-100 <= abs(v) <= 1e100:
                raise ModelError("number is outside [1e-100, 1e100] in magnitude", field=fieldpath, value=value)
            return exact(value)
        if isinstance(value, str):
            return parse_expression(value, self.names, field=fieldpath)
        if isinstance(value, sp.Basic) and isinstance(value, sp.Expr):
            e = sp.sympify(value)
            unknown = {s for s in e.free_symbols if s not in self.symbols}
            if unknown:
                names = ", ".join(sorted(map(str, unknown)))
                raise ModelError(
                    f"unknown symbol(s) {names}", field=fieldpath, value=str(value), hint="declare them as parameters"
                )
            # floats inside sympy expressions become the exact decimals they print as
            return e.xreplace({f: exact(float(f)) for f in e.atoms(sp.Float)})
        raise ModelError(
            f"expected a number or an expression string, got {type(value).__name__}", field=fieldpath, value=value
        )

    def vector(self, value: object, fieldpath: str, n: int = 3) -> sp.Matrix:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
            raise ModelError(f"expected a list of {n} values", field=fieldpath, value=value)
        return sp.Matrix([self.expr(v, f"{fieldpath}[{i}]") for i, v in enumerate(value)])


def _nominal(e: sp.Expr, values: Mapping[sp.Symbol, float]) -> float:
    """The value of ``e`` with ``values``; nan where it is not a finite real number (e.g. sqrt(-m1)), found in
    doubles first (exp(exp(exp(m1))) overflows at once, where 30-digit evalf would run for minutes)."""
    try:
        float_value(e, {k: float(values[k]) for k in e.free_symbols if k in values})
    except (OverflowError, ValueError, ZeroDivisionError):
        return math.nan
    except KeyError:
        pass  # an operation outside the grammar (a spec's own sympy): evalf alone judges it
    v = e.xreplace({k: sp.Float(values[k], 30) for k in e.free_symbols if k in values}).evalf(30)
    if not v.is_real or not v.is_finite:
        return math.nan
    f = float(v)
    return f if math.isfinite(f) else math.nan


MAX_VALUE = 1e9  # |a model quantity| in SI units (a length, a mass, a moment of inertia, g), per parameter set
MIN_PARAMETER = 1e-12  # |a nonzero parameter value|
MAX_PARAMETERS = 1000
MAX_JOINTS = 12  # moving joints on the symbolic path (planar chains of 10 derive in seconds)


def _physical(e: sp.Expr, sets: Mapping[str, Mapping[sp.Symbol, float]], fieldpath: str, what: str) -> None:
    """``e`` is a finite real number of magnitude at most MAX_VALUE with every parameter set, else a ModelError."""
    for set_name, vals in sets.items():
        v = _nominal(e, vals)
        if not abs(v) <= MAX_VALUE:
            raise ModelError(
                f"{what} is {'not a finite real number' if math.isnan(v) else f'{v:.3g}'} with parameter set "
                f"'{set_name}'; underact reads values that are finite, real and at most {MAX_VALUE:g} in SI units",
                field=fieldpath,
                value=str(e)[:60],
                hint="check the expression and its units",
            )


def _joint_type(value: object, fieldpath: str) -> JointType:
    try:
        return JointType(value.value if isinstance(value, JointType) else value)
    except ValueError:
        raise ModelError(
            "unknown joint type", field=fieldpath, value=value, hint="use 'revolute' or 'prismatic'"
        ) from None


def _limits(value: object, fieldpath: str) -> tuple[float, float] | None:
    if value is None:
        return None
    if not isinstance(value, Limits):
        raise ModelError("expected Limits(lower, upper)", field=fieldpath, value=value)
    lo, hi = _number(value.lower, f"{fieldpath}.lower"), _number(value.upper, f"{fieldpath}.upper")
    if not lo < hi:
        raise ModelError("lower limit must be below upper limit", field=fieldpath, value=(lo, hi), hint="swap them")
    return (lo, hi)


def _check_inertia(I: sp.Matrix, sets: Mapping[str, Mapping[sp.Symbol, float]], fieldpath: str) -> None:
    for i in range(3):
        for j in range(i + 1, 3):
            if sp.expand(I[i, j] - I[j, i]) != 0:
                raise ModelError(
                    f"inertia tensor is not symmetric: entry ({i},{j}) = {I[i, j]} but ({j},{i}) = {I[j, i]}",
                    field=fieldpath,
                    hint="give the same product of inertia on both sides of the diagonal",
                )
    for set_name, values in sets.items():
        M = np.array([[_nominal(I[i, j], values) for j in range(3)] for i in range(3)])
        lam = np.linalg.eigvalsh(M)
        scale = max(1.0, float(np.max(np.abs(lam))))
        tol = 1e-12 * scale
        if lam[0] < -tol:
            raise ModelError(
                f"inertia tensor is not physical: eigenvalue {lam[0]:.6g} < 0 with parameter set '{set_name}'",
                field=fieldpath,
                value=M.tolist(),
                hint="principal moments of inertia must be non-negative",
            )
        a, b, c = lam
        if a + b < c - tol:
            raise ModelError(
                f"inertia tensor is not physical: principal moments {a:.6g} + {b:.6g} < {c:.6g} "
                f"(triangle inequality) with parameter set '{set_name}'",
                field=fieldpath,
                value=M.tolist(),
                hint="no rigid body has one principal moment larger than the sum of the other two",
            )


KINETIC_SAMPLES = 16  # q = 0 and seeded configurations, at one of which an energy model's H must be definite


def _check_kinetic(
    T: sp.Expr, coords: list[sp.Symbol], vels: list[sp.Symbol], sets: Mapping[str, Mapping[sp.Symbol, float]]
) -> None:
    """T = ½ q'ᵀ H(q) q' with H positive definite somewhere: at q = 0 or one of KINETIC_SAMPLES − 1 seeded
    configurations, with every parameter set. A T that is nowhere definite (zero, negative, missing a velocity,
    indefinite) is no mechanical system; one that is indefinite only in places loads, and `underact verify`
    certifies where (positive_definite). A T that is not a quadratic form in the velocities is left to the
    derivation, which names the term.
    """
    if not T.free_symbols & set(vels):
        raise ModelError(
            "kinetic energy does not depend on the velocities",
            field="energy.kinetic",
            value=str(T)[:60],
            hint="T = ½ q'ᵀ H(q) q' with every velocity in it",
        )
    try:
        poly = sp.Poly(sp.expand(T), *vels)
    except sp.PolynomialError:
        return
    if poly.total_degree() != 2 or any(sum(m) != 2 for m in poly.monoms()):
        return
    H = sp.hessian(T, vels)
    rng = np.random.default_rng(0)
    configurations = [np.zeros(len(coords))] + [
        rng.uniform(-math.pi, math.pi, len(coords)) for _ in range(KINETIC_SAMPLES - 1)
    ]
    for set_name, vals in sets.items():
        Hp = H.xreplace({k: sp.Float(v, 30) for k, v in vals.items()})
        f = sp.lambdify(coords, list(Hp), modules="math")
        seen = []
        for q in configurations:
            try:
                lam = np.linalg.eigvalsh(np.array(f(*q), dtype=float).reshape(len(vels), len(vels)))
            except (TypeError, ValueError, ZeroDivisionError, OverflowError, np.linalg.LinAlgError):
                lam = np.array([math.nan])
            if np.all(np.isfinite(lam)) and lam[0] > 1e-12 * max(1.0, float(np.max(np.abs(lam)))):
                break  # positive definite here: where it is not is for `underact verify` to certify
            seen.append((q, lam))
        else:
            q, lam = seen[0]
            raise ModelError(
                f"kinetic energy is not positive definite in the velocities at any of {len(configurations)} "
                f"configurations tried: H(q) = ∂²T/∂q'² has eigenvalues {', '.join(f'{v:.3g}' for v in lam)} at "
                f"q = ({', '.join(f'{v:.3f}' for v in q)}) with parameter set '{set_name}'",
                field="energy.kinetic",
                value=str(T)[:60],
                hint="every motion must cost kinetic energy: check the signs and that every velocity appears",
            )


def _parameters(spec: ModelSpec) -> tuple[dict[str, sp.Symbol], dict[str, Parameter], dict[str, dict[str, float]]]:
    names: dict[str, sp.Symbol] = {}
    info: dict[str, Parameter] = {}
    if isinstance(spec.parameters, (str, bytes)) or not isinstance(spec.parameters, Sequence):
        raise ModelError("expected a list of Parameter", field="parameters", value=spec.parameters)
    base: dict[str, float] = {}
    if len(spec.parameters) > MAX_PARAMETERS:
        raise ModelError(
            f"{len(spec.parameters)} parameters; at most {MAX_PARAMETERS}",
            field="parameters",
            hint="a manipulator has about ten per link",
        )
    for k, p in enumerate(spec.parameters):
        if not isinstance(p, Parameter):
            raise ModelError("expected a Parameter", field=f"parameters[{k}]", value=p)
        fp = f"parameters.{p.name}" if isinstance(p.name, str) else f"parameters[{k}]"
        name = _check_name(p.name, f"{fp}.name", "parameter")
        if name in names:
            raise ModelError(
                "duplicate parameter name", field=f"{fp}.name", value=name, hint="each parameter needs its own name"
            )
        names[name] = sp.Symbol(name)
        info[name] = p
        base[name] = _parameter_value(p.value, f"parameters.{name}.value")
    sets: dict[str, dict[str, float]] = {}
    default = spec.default_set
    if not isinstance(default, str) or not default:
        raise ModelError("default parameter set name must be a non-empty string", field="default_set", value=default)
    sets[default] = dict(base)
    for set_name, overrides in spec.parameter_sets.items():
        fp = f"parameter_sets.{set_name}"
        if set_name == default:
            raise ModelError(
                "parameter set has the name of the default set", field=fp, value=set_name, hint="rename it"
            )
        if not isinstance(overrides, Mapping):
            raise ModelError("expected a table name -> value", field=fp, value=overrides)
        values = dict(base)
        for pname, v in overrides.items():
            if pname not in names:
                raise ModelError(
                    "parameter set overrides an unknown parameter",
                    field=f"{fp}.{pname}",
                    value=v,
                    hint=f"declared parameters: {', '.join(names) or 'none'}",
                )
            values[pname] = _parameter_value(v, f"{fp}.{pname}")
        sets[set_name] = values
    return names, info, sets


def _actuated(spec: ModelSpec, coord_names: list[str]) -> list[int]:
    if isinstance(spec.actuated, (str, bytes)) or not isinstance(spec.actuated, Sequence):
        raise ModelError("expected a list of joint names", field="actuated", value=spec.actuated)
    out: list[int] = []
    for k, a in enumerate(spec.actuated):
        if a not in coord_names:
            raise ModelError(
                "actuated joint does not exist",
                field=f"actuated[{k}]",
                value=a,
                hint=f"joints are: {', '.join(coord_names)}",
            )
        idx = coord_names.index(a)
        if idx in out:
            raise ModelError("joint listed twice as actuated", field=f"actuated[{k}]", value=a)
        out.append(idx)
    if not out:
        raise ModelError(
            "no actuated joint", field="actuated", value=list(spec.actuated), hint="name at least one actuated joint"
        )
    return out


def _set_points(spec: ModelSpec, coord_names: list[str]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    if not isinstance(spec.set_points, Mapping):
        raise ModelError("expected a table name -> {coordinate: value}", field="set_points", value=spec.set_points)
    for name, point in spec.set_points.items():
        fp = f"set_points.{name}"
        if not isinstance(point, Mapping):
            raise ModelError("expected a table coordinate -> value", field=fp, value=point)
        values: dict[str, float] = {}
        for coord, v in point.items():
            if coord not in coord_names:
                raise ModelError(
                    "set point names an unknown coordinate",
                    field=f"{fp}.{coord}",
                    value=v,
                    hint=f"coordinates: {', '.join(coord_names)}",
                )
            values[coord] = _number(v, f"{fp}.{coord}")
        missing = [c for c in coord_names if c not in values]
        if missing:
            raise ModelError(f"set point misses coordinates {', '.join(missing)}", field=fp, value=dict(point))
        out[name] = values
    return out


def _profile(spec: ModelSpec) -> ModelProfile | None:
    from underact.derive.profile import ModelProfile

    profile = getattr(spec, "profile", None)
    if profile is not None and not isinstance(profile, ModelProfile):
        raise ModelError(
            "profile must be a ModelProfile",
            field="profile",
            value=type(profile).__name__,
            hint="build it with underact.derive.profile.ModelProfile(...) or leave it out",
        )
    return profile


def _coordinate_of(
    joint: Joint,
    jtype: JointType,
    res: Resolved,
    scope: _Scope,
    sets: Mapping[str, Mapping[sp.Symbol, float]],
    fieldpath: str,
) -> tuple[int, sp.Expr, sp.Expr]:
    """(coordinate index, multiplier, offset) of ``joint``; a mimic joint's friction is added to its leader's
    (viscous b·k², Coulomb c·|k|: the forces its motion k·q' takes, projected on q')."""
    names = [str(c) for c in res.coordinates]
    if joint.mimic is None:
        return names.index(joint.name), sp.Integer(1), sp.Integer(0)
    mimic = joint.mimic
    if not isinstance(mimic, Mimic) or mimic.leader not in names:
        raise ModelError(
            "a mimic joint must follow a joint with a coordinate",
            field=f"{fieldpath}.mimic",
            value=getattr(mimic, "leader", mimic),
            hint=f"name one of: {', '.join(names)}",
        )
    c = names.index(mimic.leader)
    if res.joint_types[c] is not jtype:
        raise ModelError(
            f"a {jtype.value} joint cannot mimic a {res.joint_types[c].value} one",
            field=f"{fieldpath}.mimic",
            value=mimic.leader,
            hint="mimic a joint of the same type",
        )
    k_, o_ = (
        _number(v, f"{fieldpath}.mimic.{label}")
        for v, label in ((mimic.multiplier, "multiplier"), (mimic.offset, "offset"))
    )
    if k_ == 0:
        raise ModelError(
            "a mimic multiplier of 0 is a fixed joint",
            field=f"{fieldpath}.mimic.multiplier",
            value=0,
            hint="make the joint fixed",
        )
    k, o = exact(k_), exact(o_)
    fr = joint.friction
    if isinstance(fr, Friction):
        for label, e in (("viscous", fr.viscous), ("coulomb", fr.coulomb)):
            value = scope.expr(e, f"{fieldpath}.friction.{label}")
            _physical(value, sets, f"{fieldpath}.friction.{label}", "friction coefficient")
            if label == "viscous":
                res.viscous[c] = res.viscous[c] + k**2 * value
            else:
                res.coulomb[c] = res.coulomb[c] + abs(k) * value
    return c, k, o


def _parent(joint: Joint, k: int, names: list[str], fieldpath: str) -> int:
    """The index of ``joint``'s parent (−1: the base); a parent must be listed before its children."""
    if joint.parent is None:
        return k - 1
    if joint.parent == BASE:
        return -1
    if not isinstance(joint.parent, str) or joint.parent not in names:
        raise ModelError(
            "unknown parent joint",
            field=f"{fieldpath}.parent",
            value=joint.parent,
            hint=f'name a joint listed before it ({", ".join(names[:k]) or "none"}), or "" for the base',
        )
    index = names.index(joint.parent)
    if index >= k:
        raise ModelError(
            "a parent joint must be listed before its children",
            field=f"{fieldpath}.parent",
            value=joint.parent,
            hint=f"move joint {joint.parent} above joint {names[k]} (joints go from the base outwards)",
        )
    return index


def resolve(spec: ModelSpec) -> Resolved:
    """Validate ``spec`` and return exact sympy data; raise ModelError naming the field."""
    if not isinstance(spec, (ChainModel, EnergyModel)):
        raise ModelError("expected a ChainModel or an EnergyModel", field="model", value=type(spec).__name__)
    c_prefix = _check_name(spec.name.replace("-", "_") if isinstance(spec.name, str) else spec.name, "name", "model")
    check_identifier(c_prefix, "the model's name (with - read as _)", "name")  # it prefixes every C symbol
    pnames, pinfo, sets = _parameters(spec)
    sym_sets = {s: {pnames[k]: v for k, v in vals.items()} for s, vals in sets.items()}
    items, joint_names, positions, what = _entries(spec, pnames)
    coord_names = [joint_names[k] for k in positions]
    coords = [sp.Symbol(n) for n in coord_names]
    vels = [sp.Symbol(f"{n}_dot") for n in coord_names]
    accs = [sp.Symbol(f"{n}_ddot") for n in coord_names]
    pscope = _Scope(pnames)
    types, viscous, coulomb, limits = _coordinate_data(items, positions, what, pscope, sym_sets)
    res = Resolved(
        name=spec.name,
        kind="chain" if isinstance(spec, ChainModel) else "energy",
        description=spec.description,
        coordinates=coords,
        joint_types=types,
        velocities=vels,
        accelerations=accs,
        parameters={pnames[k]: v for k, v in sets[spec.default_set].items()},
        parameter_info=pinfo,
        parameter_sets=sets,
        default_set=spec.default_set,
        actuated=_actuated(spec, coord_names),
        viscous=viscous,
        coulomb=coulomb,
        limits=limits,
    )
    res.set_points = _set_points(spec, coord_names)
    res.profile = _profile(spec)
    if isinstance(spec, ChainModel):
        res.gravity = pscope.vector(spec.gravity, "gravity")
        for i, g in enumerate(res.gravity):
            _physical(g, sym_sets, f"gravity[{i}]", "gravity")
        for k, j in enumerate(spec.joints):
            res.joints.append(_chain_joint(j, k, res, pscope, sym_sets, joint_names))
    else:
        _energies(spec, res, pnames, sym_sets)
    return res


def _entries(
    spec: ModelSpec, pnames: Mapping[str, sp.Symbol]
) -> tuple[list[Joint | Coordinate], list[str], list[int], str]:
    """The entries that are coordinates (a chain's joints without the mimic ones, or an energy model's
    coordinates), every entry's name (checked unique and free of clashes), the coordinates' positions among
    the entries, and what the entries are called in the file."""
    items: Sequence[Joint | Coordinate] = spec.joints if isinstance(spec, ChainModel) else spec.coordinates
    what = "joints" if isinstance(spec, ChainModel) else "coordinates"
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or not items:
        raise ModelError(f"a model needs at least one entry in {what}", field=what, value=items)
    all_joints = list(items)
    if isinstance(spec, ChainModel):  # a mimic joint has no coordinate of its own
        items = [j for j in spec.joints if getattr(j, "mimic", None) is None]
        if not items:
            raise ModelError("every joint mimics another: no coordinate is left", field="joints")
    if len(items) > MAX_JOINTS:
        raise ModelError(
            f"{len(items)} {what}; the symbolic derivation takes at most {MAX_JOINTS}",
            field=what,
            hint="split the machine, or lock joints that do not move as fixed",
        )
    joint_names: list[str] = []
    for k, j in enumerate(all_joints):
        name = _check_name(getattr(j, "name", None), f"{what}[{k}].name", "coordinate")
        if name in joint_names:
            raise ModelError(
                f"duplicate name: two {what} have it",
                field=f"{what}[{k}].name",
                value=name,
                hint="give each its own name",
            )
        if name in pnames:
            raise ModelError(
                "duplicate name: a parameter has it already",
                field=f"{what}[{k}].name",
                value=name,
                hint="rename the joint or the parameter",
            )
        joint_names.append(name)
    positions = [k for k, j in enumerate(all_joints) if getattr(j, "mimic", None) is None]  # items in all_joints
    coord_names = [joint_names[k] for k in positions]
    for name in coord_names:
        for suffix in ("_dot", "_ddot"):
            if name + suffix in pnames or name + suffix in coord_names:
                raise ModelError(
                    f"name clashes with the velocity/acceleration of {name}", field="parameters", value=name + suffix
                )

    return list(items), joint_names, positions, what


def _coordinate_data(
    items: Sequence[Joint | Coordinate],
    positions: list[int],
    what: str,
    pscope: _Scope,
    sym_sets: Mapping[str, Mapping[sp.Symbol, float]],
) -> tuple[list[JointType], list[sp.Expr], list[sp.Expr], list[tuple[float, float] | None]]:
    """Each coordinate's joint type, viscous and Coulomb friction (non-negative in every parameter set), limits."""
    types: list[JointType] = []
    viscous: list[sp.Expr] = []
    coulomb: list[sp.Expr] = []
    limits: list[tuple[float, float] | None] = []
    for k, j in enumerate(items):
        fp = f"{what}[{positions[k]}]"
        types.append(_joint_type(j.type, f"{fp}.type"))
        fr = j.friction
        if not isinstance(fr, Friction):
            raise ModelError("expected Friction(viscous, coulomb)", field=f"{fp}.friction", value=fr)
        viscous.append(pscope.expr(fr.viscous, f"{fp}.friction.viscous"))
        coulomb.append(pscope.expr(fr.coulomb, f"{fp}.friction.coulomb"))
        for set_name, vals in sym_sets.items():
            for label, e in (("viscous", viscous[-1]), ("coulomb", coulomb[-1])):
                _physical(e, sym_sets, f"{fp}.friction.{label}", "friction coefficient")
                if _nominal(e, vals) < 0:
                    raise ModelError(
                        f"friction coefficient is negative with parameter set '{set_name}'",
                        field=f"{fp}.friction.{label}",
                        value=str(e),
                    )
        limits.append(_limits(j.limits, f"{fp}.limits"))

    return types, viscous, coulomb, limits


def _chain_joint(
    j: Joint,
    k: int,
    res: Resolved,
    pscope: _Scope,
    sym_sets: Mapping[str, Mapping[sp.Symbol, float]],
    joint_names: list[str],
) -> ResolvedJoint:
    """Joint ``k`` of a chain, exact and checked: its axis, origin, link (positive mass, a physical inertia),
    parent and the coordinate that moves it (``res.rotation_deviation`` records its rotations' rounding)."""
    fp = f"joints[{k}]"
    axis = pscope.vector(j.axis, f"{fp}.axis")
    if axis.free_symbols:
        raise ModelError("axis must be given by numbers", field=f"{fp}.axis", value=[str(a) for a in axis])
    norm2 = sp.nsimplify(sum(a**2 for a in axis))
    if norm2 == 0:
        raise ModelError(
            "axis has zero length",
            field=f"{fp}.axis",
            value=list(j.axis),
            hint="give a non-zero direction, e.g. [0, 0, 1]",
        )
    axis, deviation = exact_unit_vector(axis, norm2)
    res.rotation_deviation = max(res.rotation_deviation, deviation)
    origin = j.origin
    xyz = pscope.vector(origin.xyz, f"{fp}.origin.xyz")
    rpy = pscope.vector(origin.rpy, f"{fp}.origin.rpy")
    for i, e in enumerate(xyz):
        _physical(e, sym_sets, f"{fp}.origin.xyz[{i}]", "a joint offset")
    for i, e in enumerate(rpy):
        _physical(e, sym_sets, f"{fp}.origin.rpy[{i}]", "a joint angle")
    link = j.link
    mass = pscope.expr(link.mass, f"{fp}.link.mass")
    _physical(mass, sym_sets, f"{fp}.link.mass", "the mass")
    for set_name, vals in sym_sets.items():
        mv = _nominal(mass, vals)
        if not mv > 0:
            raise ModelError(
                f"mass must be positive, is {mv:g} with parameter set '{set_name}'",
                field=f"{fp}.link.mass",
                value=link.mass if not isinstance(link.mass, sp.Basic) else str(link.mass),
                hint="give the link's mass in kg (> 0)",
            )
    com = pscope.vector(link.com, f"{fp}.link.com")
    for i, e in enumerate(com):
        _physical(e, sym_sets, f"{fp}.link.com[{i}]", "the centre of mass")
    inertia_rows = link.inertia
    if isinstance(inertia_rows, (str, bytes)) or not isinstance(inertia_rows, Sequence) or len(inertia_rows) != 3:
        raise ModelError("inertia must be a 3×3 matrix", field=f"{fp}.link.inertia", value=inertia_rows)
    I = sp.Matrix([list(pscope.vector(r, f"{fp}.link.inertia[{i}]")) for i, r in enumerate(inertia_rows)])
    for i in range(3):
        for c in range(3):
            _physical(I[i, c], sym_sets, f"{fp}.link.inertia[{i}][{c}]", "an inertia entry")
    _check_inertia(I, sym_sets, f"{fp}.link.inertia")
    rotation, deviation = exact_rotation(rpy)
    res.rotation_deviation = max(res.rotation_deviation, deviation)
    parent = _parent(j, k, joint_names, fp)
    jtype = _joint_type(j.type, f"{fp}.type")
    coordinate, multiplier, offset = _coordinate_of(j, jtype, res, pscope, sym_sets, fp)
    return ResolvedJoint(j.name, jtype, axis, xyz, rotation, rpy, mass, com, I, parent, coordinate, multiplier, offset)


def _energies(
    spec: EnergyModel, res: Resolved, pnames: Mapping[str, sp.Symbol], sym_sets: Mapping[str, Mapping[sp.Symbol, float]]
) -> None:
    """An energy model's T and V, parsed in the coordinates, velocities and parameters and checked."""
    coords, vels = res.coordinates, res.velocities
    escope = _Scope({**pnames, **{str(c): c for c in coords}, **{str(v): v for v in vels}})
    res.kinetic = escope.expr(spec.kinetic, "energy.kinetic")
    res.potential = escope.expr(spec.potential, "energy.potential")
    _check_kinetic(res.kinetic, coords, vels, sym_sets)
    bad = res.potential.free_symbols & set(vels)
    if bad:
        raise ModelError(
            "potential energy depends on velocities",
            field="energy.potential",
            value=str(spec.potential),
            hint="V must be a function of the coordinates only",
        )
