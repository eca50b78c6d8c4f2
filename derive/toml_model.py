"""Reading model files (TOML) into specs, with errors that name the file and the field.

Layout of a chain model file (see ``derive/models/pendubot.toml`` for a complete one)::

    name = "pendubot"
    kind = "chain"                  # or "energy"
    actuated = ["theta1"]
    gravity = [0, 0, 0]             # numbers or expression strings
    default_parameter_set = "table1"

    [parameters]
    m1 = { value = 0.056, unit = "kg", description = "mass of link 1" }
    l1 = 0.16                       # a bare number is fine too

    [parameter_sets.table1-j2-small]
    J2 = 0.0001785

    [[joints]]
    name = "theta1"
    type = "revolute"               # or "prismatic"
    axis = [0, 0, 1]
    origin = { xyz = [0, 0, 0], rpy = [0, 0, 0] }
    friction = { viscous = 0, coulomb = 0 }
    limits = { lower = -3.14, upper = 3.14 }
    link = { mass = "m1", com = ["c1", 0, 0], inertia = { ixx = 0, iyy = "J1", izz = "J1" } }

An energy model has ``[[coordinates]]`` (name, type, friction, limits) and
``[energy] kinetic = "…", potential = "…"`` in the coordinates, ``<name>_dot`` and the
parameters. Expressions are parsed by :mod:`derive.expr`, never evaluated.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Set
from pathlib import Path
from typing import Any

from underact.derive.codegen.ctext import check_identifier
from underact.derive.datafile import read_toml
from underact.derive.errors import ModelError
from underact.derive.resolve import resolve
from underact.derive.spec import (
    ChainModel,
    Coordinate,
    EnergyModel,
    Friction,
    Joint,
    Limits,
    Link,
    Mimic,
    ModelSpec,
    Origin,
    Parameter,
)

_TOP_CHAIN = {
    "name",
    "kind",
    "description",
    "actuated",
    "gravity",
    "default_parameter_set",
    "parameters",
    "parameter_sets",
    "joints",
    "set_points",
    "controllers",
}
_TOP_ENERGY = {
    "name",
    "kind",
    "description",
    "actuated",
    "default_parameter_set",
    "parameters",
    "parameter_sets",
    "coordinates",
    "energy",
    "set_points",
    "controllers",
}
_TOP_URDF = {"name", "kind", "description", "file", "passive", "symbolic", "lock", "set_points", "controllers"}


def _table(value: Any, fieldpath: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ModelError(f"expected a table, got {type(value).__name__}", field=fieldpath, value=value)
    return value


def check_keys(table: Mapping[str, Any], allowed: Set[str], fieldpath: str, required: tuple[str, ...] = ()) -> None:
    """Every key of ``table`` is in ``allowed`` and every ``required`` one is there; else a ModelError naming it."""
    if not isinstance(table, Mapping):
        raise ModelError(f"expected a table, got {type(table).__name__}", field=fieldpath or "(top level)", value=table)
    for key in table:
        if key not in allowed:
            where = f"{fieldpath}.{key}" if fieldpath else key
            near = difflib.get_close_matches(str(key), sorted(allowed), n=1, cutoff=0.6)
            raise ModelError(
                "unknown key",
                field=where,
                hint=(f"did you mean {near[0]!r}? " if near else "")
                + f"allowed keys here: {', '.join(sorted(allowed))}",
            )
    for key in required:
        if key not in table:
            where = f"{fieldpath}.{key}" if fieldpath else key
            raise ModelError("required key is missing", field=where)


def _str(value: Any, fieldpath: str, max_chars: int = 1000) -> str:
    """A string of printable characters (no line breaks or controls), at most ``max_chars`` long."""
    if not isinstance(value, str):
        raise ModelError(f"expected a string, got {type(value).__name__}", field=fieldpath, value=value)
    if len(value) > max_chars:
        raise ModelError(f"longer than {max_chars} characters", field=fieldpath, value=value[:40] + "…")
    bad = next((ch for ch in value if not ch.isprintable()), None)
    if bad is not None:
        raise ModelError(
            f"holds the control character {bad!r}", field=fieldpath, value=value, hint="one line of plain text"
        )
    return value


def _list(value: Any, fieldpath: str) -> list[Any]:
    if not isinstance(value, list):
        raise ModelError(f"expected an array, got {type(value).__name__}", field=fieldpath, value=value)
    return value


def _parameters(raw: Any) -> list[Parameter]:
    out = []
    for name, spec in _table(raw, "parameters").items():
        fp = f"parameters.{name}"
        if isinstance(spec, Mapping):
            check_keys(spec, {"value", "unit", "description"}, fp, required=("value",))
            out.append(
                Parameter(
                    name,
                    spec["value"],
                    _str(spec.get("unit", ""), f"{fp}.unit"),
                    _str(spec.get("description", ""), f"{fp}.description"),
                )
            )
        else:
            out.append(Parameter(name, spec))
    return out


def _friction(raw: Any, fieldpath: str) -> Friction:
    t = _table(raw, fieldpath)
    check_keys(t, {"viscous", "coulomb"}, fieldpath)
    return Friction(t.get("viscous", 0), t.get("coulomb", 0))


def _limits(raw: Any, fieldpath: str) -> Limits | None:
    if raw is None:
        return None
    t = _table(raw, fieldpath)
    check_keys(t, {"lower", "upper"}, fieldpath, required=("lower", "upper"))
    return Limits(t["lower"], t["upper"])


def _inertia(raw: Any, fieldpath: str) -> Any:
    if isinstance(raw, Mapping):
        check_keys(raw, {"ixx", "iyy", "izz", "ixy", "ixz", "iyz"}, fieldpath, required=("ixx", "iyy", "izz"))
        g = lambda k: raw.get(k, 0)  # noqa: E731
        return ((g("ixx"), g("ixy"), g("ixz")), (g("ixy"), g("iyy"), g("iyz")), (g("ixz"), g("iyz"), g("izz")))
    rows = _list(raw, fieldpath)
    return tuple(tuple(_list(r, f"{fieldpath}[{i}]")) for i, r in enumerate(rows))


def _joint(raw: Any, k: int) -> Joint:
    fp = f"joints[{k}]"
    t = _table(raw, fp)
    check_keys(
        t,
        {"name", "type", "axis", "origin", "friction", "limits", "link", "description", "parent", "mimic"},
        fp,
        required=("name", "type", "link"),
    )
    link = _table(t["link"], f"{fp}.link")
    check_keys(link, {"mass", "com", "inertia"}, f"{fp}.link", required=("mass",))
    origin = _table(t.get("origin", {}), f"{fp}.origin")
    check_keys(origin, {"xyz", "rpy"}, f"{fp}.origin")
    return Joint(
        name=t["name"],
        type=t["type"],
        link=Link(
            mass=link["mass"],
            com=tuple(_list(link.get("com", [0, 0, 0]), f"{fp}.link.com")),
            inertia=_inertia(link.get("inertia", [[0, 0, 0], [0, 0, 0], [0, 0, 0]]), f"{fp}.link.inertia"),
        ),
        axis=tuple(_list(t.get("axis", [0, 0, 1]), f"{fp}.axis")),
        origin=Origin(
            xyz=tuple(_list(origin.get("xyz", [0, 0, 0]), f"{fp}.origin.xyz")),
            rpy=tuple(_list(origin.get("rpy", [0, 0, 0]), f"{fp}.origin.rpy")),
        ),
        friction=_friction(t.get("friction", {}), f"{fp}.friction"),
        limits=_limits(t.get("limits"), f"{fp}.limits"),
        description=_str(t.get("description", ""), f"{fp}.description"),
        parent=_str(t["parent"], f"{fp}.parent") if "parent" in t else None,
        mimic=_mimic(t["mimic"], f"{fp}.mimic") if "mimic" in t else None,
    )


def _mimic(raw: Any, fieldpath: str) -> Mimic:
    """``mimic = { leader = "q1", multiplier = 1, offset = 0 }``: the joint moves at multiplier·q1 + offset."""
    t = _table(raw, fieldpath)
    check_keys(t, {"leader", "multiplier", "offset"}, fieldpath, required=("leader",))
    numbers = {}
    for key, default in (("multiplier", 1.0), ("offset", 0.0)):
        value = t.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ModelError(
                "expected a finite number", field=f"{fieldpath}.{key}", value=value, hint="e.g. multiplier = -1"
            )
        numbers[key] = float(value)
    return Mimic(_str(t["leader"], f"{fieldpath}.leader"), numbers["multiplier"], numbers["offset"])


def _coordinate(raw: Any, k: int) -> Coordinate:
    fp = f"coordinates[{k}]"
    t = _table(raw, fp)
    check_keys(t, {"name", "type", "friction", "limits", "description"}, fp, required=("name",))
    return Coordinate(
        name=t["name"],
        type=t.get("type", "revolute"),
        friction=_friction(t.get("friction", {}), f"{fp}.friction"),
        limits=_limits(t.get("limits"), f"{fp}.limits"),
        description=_str(t.get("description", ""), f"{fp}.description"),
    )


def _number(value: Any, fieldpath: str, *, low: float | None = None, strict: bool = False) -> float:
    """A finite number (``low``: its least value, ``strict``: excluded), else a ModelError naming the field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelError("expected a finite number", field=fieldpath, value=value)
    if low is not None and (value < low or (strict and value == low)):
        relation = ">" if strict else "≥"
        raise ModelError(f"must be {relation} {low:g}", field=fieldpath, value=value)
    return float(value)


def _enum(cls: Any, value: Any, fieldpath: str) -> Any:
    try:
        return cls(value)
    except ValueError:
        raise ModelError(
            "invalid value", field=fieldpath, value=value, hint=f"one of: {', '.join(m.value for m in cls)}"
        ) from None


def _controller(name: str, raw: Any, set_points: Mapping[str, Any]) -> Any:
    """One ``[controllers.NAME]`` table -> the profile's recipe for it: its family's table
    (:mod:`underact.derive.controllers.tables`, the one scenarios use) and ``set_point``, the name of one of the
    file's ``[set_points.NAME]`` (default: the first it is an equilibrium at, for an LQR every one)."""
    from underact.derive.controllers.tables import AVSCTable, BangBangTable, LQRTable, controller_table
    from underact.derive.profile import AVSCDesign, EmitAVSC, EmitBangBang, EmitLQR, EmitTable

    fp = f"controllers.{name}"
    t = dict(_table(raw, fp))
    check_identifier(name, "a controller name (it names C functions)", fp)
    set_point = _str(t.pop("set_point"), f"{fp}.set_point") if "set_point" in t else None
    if set_point is not None and set_point not in set_points:
        raise ModelError(
            "unknown set point",
            field=f"{fp}.set_point",
            value=set_point,
            hint=f"the file's [set_points.NAME]: {', '.join(set_points) or 'none'}",
        )
    table = controller_table(t, "", fp)
    if isinstance(table, LQRTable) and table.observer is None and table.velocity_filter_hz is None:
        weights = tuple(table.q_weights) if table.q_weights is not None else None
        return EmitLQR(name, set_point, weights, table.r_weight, table.u_max)
    if isinstance(table, BangBangTable):
        return EmitBangBang(**{k.removesuffix("_swing"): v for k, v in table.gains.items()})
    if isinstance(table, AVSCTable) and table.type == "avsc":
        from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis

        options = table.options.applied_to(AVSCOptions())
        design = AVSCDesign(BoundingBasis(table.basis or "general"), dict(table.gains), options)
        return EmitAVSC(name, design=design, set_point=set_point)  # its switching is in the design's options
    return EmitTable(name, table, set_point)


def _profile(data: Mapping[str, Any], kind: str) -> Any:
    """The profile of a model file: its ``[controllers]`` if it has any, else the one of its contents."""
    from underact.derive.profile import ModelProfile, profile_for

    if "controllers" not in data:
        return None
    set_points = _table(data.get("set_points", {}), "set_points")
    from underact.derive.controllers.tables import ASMCTable
    from underact.derive.profile import EmitTable

    emit = tuple(_controller(n, c, set_points) for n, c in _table(data["controllers"], "controllers").items())
    # the file's first sliding-mode table is the design ``--controller asmc`` builds and ``verify`` certifies
    asmc = next((e for e in emit if isinstance(e, EmitTable) and isinstance(e.table, ASMCTable)), None)
    return ModelProfile(emit=emit, reference=profile_for(kind).reference, asmc=asmc)


def _lock_value(value: object, fieldpath: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelError(
            "a locked joint's position must be a finite number [rad or m]",
            field=fieldpath,
            value=value,
            hint="e.g. lock = { panda_finger_joint1 = 0.02 }",
        )
    return float(value)


def _urdf(data: Mapping[str, Any], folder: Path) -> ModelSpec:
    from dataclasses import replace

    from underact.derive.urdf_model import load_urdf

    check_keys(data, _TOP_URDF, "", required=("file",))
    file = folder / _str(data["file"], "file")
    spec = load_urdf(
        file,
        passive=[_str(p, "passive") for p in _list(data.get("passive", []), "passive")] if data.get("passive") else [],
        symbolic=[_str(s, "symbolic") for s in _list(data.get("symbolic", []), "symbolic")]
        if data.get("symbolic")
        else [],
        set_points={
            k: _table(v, f"set_points.{k}") for k, v in _table(data.get("set_points", {}), "set_points").items()
        },
        name=_str(data["name"], "name") if "name" in data else None,
        lock={k: _lock_value(v, f"lock.{k}") for k, v in _table(data.get("lock", {}), "lock").items()},
    )
    if "description" in data:
        spec = replace(spec, description=_str(data["description"], "description"))
    return replace(spec, profile=_profile(data, "chain"))


def spec_from_dict(data: Mapping[str, Any], folder: Path | None = None) -> ModelSpec:
    """Build a spec from parsed TOML data; raise ModelError naming the field.

    folder: where the file lies (a ``kind = "urdf"`` file names its URDF relative to it).
    """
    kind = data.get("kind", "chain")
    if kind not in ("chain", "energy", "urdf"):
        raise ModelError("unknown model kind", field="kind", value=kind, hint="use 'chain', 'energy' or 'urdf'")
    if kind == "urdf":
        return _urdf(data, folder or Path("."))
    check_keys(data, _TOP_CHAIN if kind == "chain" else _TOP_ENERGY, "", required=("name", "actuated", "parameters"))
    name = _str(data["name"], "name")
    common: dict[str, Any] = {
        "name": name,
        "actuated": list(_list(data["actuated"], "actuated")),
        "parameters": _parameters(data["parameters"]),
        "parameter_sets": {
            k: _table(v, f"parameter_sets.{k}")
            for k, v in _table(data.get("parameter_sets", {}), "parameter_sets").items()
        },
        "default_set": _str(data.get("default_parameter_set", "nominal"), "default_parameter_set"),
        "description": _str(data.get("description", ""), "description"),
        "set_points": {
            k: _table(v, f"set_points.{k}") for k, v in _table(data.get("set_points", {}), "set_points").items()
        },
    }
    if kind == "chain":
        if "joints" not in data:
            raise ModelError("required key is missing", field="joints", hint="add [[joints]] tables, base first")
        joints = [_joint(j, k) for k, j in enumerate(_list(data["joints"], "joints"))]
        return ChainModel(
            joints=joints,
            gravity=tuple(_list(data.get("gravity", [0, 0, 0]), "gravity")),
            profile=_profile(data, kind),
            **common,
        )
    if "coordinates" not in data or "energy" not in data:
        raise ModelError(
            "an energy model needs [[coordinates]] and [energy]",
            field="coordinates" if "coordinates" not in data else "energy",
        )
    energy = _table(data["energy"], "energy")
    check_keys(energy, {"kinetic", "potential"}, "energy", required=("kinetic", "potential"))
    coords = [_coordinate(c, k) for k, c in enumerate(_list(data["coordinates"], "coordinates"))]
    return EnergyModel(
        coordinates=coords,
        kinetic=energy["kinetic"],
        potential=energy["potential"],
        profile=_profile(data, kind),
        **common,
    )


def load_model(path: str | Path) -> ModelSpec:
    """Read and validate a TOML model file; errors name the file, the field and the fix."""
    p = Path(path)
    data = read_toml(p, "model file")
    try:
        spec = spec_from_dict(data, p.parent)
        resolve(spec)  # validate now, so that errors carry the file name
    except ModelError as err:
        raise err.with_source(str(p)) from None
    return spec
