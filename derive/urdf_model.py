"""URDF files as model sources: a serial chain of moving joints becomes a :class:`ChainModel`.

Parsed with yourdfpy (no mesh is loaded). What real files hold is supported:

- ``revolute`` and ``continuous`` joints (revolute), ``prismatic`` joints, with their limits;
- ``fixed`` joints: the child link is merged into its parent body (mass, COM and inertia by
  the parallel-axis theorem) and the fixed transform is folded into the next joint's origin;
- inertial origins with rpy (the inertia tensor is rotated into the link frame);
- ``<dynamics damping friction>`` -> viscous and Coulomb friction of the joint;
- gravity g = 9.81 m/s² along −z of the root link (parameter ``g``).

Floating, planar and mimic joints and trees that are not chains get a ModelError. The
coordinates are the moving joints in chain order from the root; actuated are all but
``passive``. Numbers stay numbers (exact decimals) unless their link is named in
``symbolic``: then its mass, COM and inertia become parameters ``m_<link>``,
``cx_<link>``…, ``Ixx_<link>``… with the file's values, so that the regressor and the
uncertainty bounds apply.
"""

from __future__ import annotations

import io
import logging
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from underact.derive.datafile import read_text
from underact.derive.errors import ModelError
from underact.derive.resolve import exact
from underact.derive.spec import ChainModel, Friction, Joint, Limits, Link, Origin, Parameter

_MOVING = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
_INERTIA_NAMES = (("Ixx", 0, 0), ("Ixy", 0, 1), ("Ixz", 0, 2), ("Iyy", 1, 1), ("Iyz", 1, 2), ("Izz", 2, 2))


def identifier(name: str) -> str:
    """``name`` as an identifier the expression grammar and C accept: letters, digits, _ (not first a digit)."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not out or not out[0].isalpha():
        out = "r_" + out
    return out


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw with R = Rz(yaw)·Ry(pitch)·Rx(roll) (URDF's convention).

    Angles below 1e-15 rad are rounding left by composing fixed transforms (e.g. −0.3 then
    +0.3 about the same axis) and are returned as 0.
    """
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put the whole turn into roll
        angles = (math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0)
    else:
        angles = (math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0]))
    return tuple(0.0 if abs(a) < 1e-15 else a for a in angles)  # type: ignore[return-value]


def _num(v: float) -> sp.Rational:
    f = float(v)
    if not math.isfinite(f):
        raise ModelError("the file holds a number that is not finite", value=f, hint="give finite values in SI units")
    return exact(f)


def _mat(a: np.ndarray) -> sp.Matrix:
    return sp.Matrix([[_num(x) for x in row] for row in np.atleast_2d(a)])


class _Body:
    """Mass, first moment and inertia about the body frame's origin, accumulated exactly (sympy)."""

    def __init__(self) -> None:
        self.mass: sp.Expr = sp.Integer(0)
        self.first: sp.Matrix = sp.zeros(3, 1)  # Σ m c
        self.inertia_origin: sp.Matrix = sp.zeros(3, 3)  # Σ (I_c + m (|c|² 1 − c cᵀ)), about the origin

    def add(self, mass: sp.Expr, com: sp.Matrix, inertia_com: sp.Matrix) -> None:
        self.mass += mass
        self.first += mass * com
        self.inertia_origin += inertia_com + mass * ((com.T * com)[0, 0] * sp.eye(3) - com * com.T)

    def link(self) -> Link:
        if self.mass == 0:
            return Link(0)
        com = self.first / self.mass
        inertia_com = self.inertia_origin - self.mass * ((com.T * com)[0, 0] * sp.eye(3) - com * com.T)
        return Link(
            self.mass,
            tuple(com),
            tuple(tuple(inertia_com[i, j] for j in range(3)) for i in range(3)),
        )


def checked_xml(text: str, source: str) -> str:
    """``text`` if it is well-formed XML without a document type (URDF needs none; entities are how XML bombs
    and external-file reads work), parsed strictly; else a ModelError with the line."""
    from lxml import etree

    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise ModelError(
            "URDF file declares a document type or entities, which underact does not read",
            source=source,
            hint="remove the <!DOCTYPE …> block: URDF uses none",
        )
    parser = etree.XMLParser(resolve_entities=False, no_network=True, recover=False, huge_tree=False)
    try:
        etree.fromstring(text.encode(), parser=parser)
    except etree.XMLSyntaxError as err:
        raise ModelError(f"not well-formed XML: {err}", source=source, hint="check the file near that line") from None
    return text


def load_urdf(
    path: str | Path,
    passive: Sequence[str] = (),
    symbolic: Sequence[str] = (),
    set_points: Mapping[str, Mapping[str, float]] | None = None,
    name: str | None = None,
) -> ChainModel:
    """The serial chain of the URDF file ``path`` (see the module docstring)."""
    import yourdfpy

    source = str(path)
    text = checked_xml(read_text(path, "URDF file"), source)
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)  # its fallbacks log to stderr; failures raise here
    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(text.encode()),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except (ValueError, OSError) as err:
        raise ModelError(f"cannot read URDF: {err}", source=source) from None
    except Exception as err:  # yourdfpy and lxml raise their own types for malformed XML
        raise ModelError(f"not a valid URDF file: {type(err).__name__}: {err}", source=source) from None
    robot = urdf.robot
    try:
        return _chain(robot, passive, symbolic, set_points or {}, name)
    except ModelError as err:
        raise err.with_source(source) from None


def _chain(
    robot: Any,
    passive: Sequence[str],
    symbolic: Sequence[str],
    set_points: Mapping[str, Mapping[str, float]],
    name: str | None,
) -> ChainModel:
    links = {link.name: link for link in robot.links}
    children: dict[str, list[Any]] = {n: [] for n in links}
    parents = set()
    for j in robot.joints:
        if j.parent not in links or j.child not in links:
            raise ModelError(
                "joint names a link the file does not define", field=f"joint {j.name}", value=f"{j.parent} -> {j.child}"
            )
        if j.mimic is not None:
            raise ModelError(
                "mimic joints are not supported",
                field=f"joint {j.name}.mimic",
                value=j.mimic.joint,
                hint="model the coupled joints as one coordinate",
            )
        if j.type not in _MOVING and j.type != "fixed":
            raise ModelError(
                f"{j.type} joints are not supported",
                field=f"joint {j.name}.type",
                value=j.type,
                hint="underact models serial chains of revolute, continuous, prismatic and fixed joints",
            )
        children[j.parent].append(j)
        parents.add(j.child)
    roots = [n for n in links if n not in parents]
    if len(roots) != 1:
        raise ModelError("a chain needs exactly one root link", field="links", value=roots)
    symbolic_set = set(symbolic)
    unknown = symbolic_set - set(links)
    if unknown:
        raise ModelError("unknown link", field="symbolic", value=sorted(unknown), hint=f"links: {', '.join(links)}")

    parameters: list[Parameter] = [Parameter("g", 9.81, "m/s^2", "gravitational acceleration")]
    joints: list[Joint] = []

    def inertial_of(link: Any) -> tuple[sp.Expr, sp.Matrix, sp.Matrix]:
        """(mass, COM, inertia about the COM) in the link frame."""
        inertial = link.inertial
        if inertial is None:
            return sp.Integer(0), sp.zeros(3, 1), sp.zeros(3, 3)
        T = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float)
        I_frame = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), float)
        R = _mat(T[:3, :3])
        I_exact = R * _mat(I_frame) * R.T  # exactly symmetric
        com_num, I_num = T[:3, 3], np.array(I_exact.tolist(), float)
        if link.name not in symbolic_set:
            return _num(inertial.mass or 0.0), _mat(com_num.reshape(3, 1)), I_exact
        tag = identifier(link.name)
        m = sp.Symbol(f"m_{tag}")
        parameters.append(Parameter(str(m), float(inertial.mass or 0.0), "kg", f"mass of link {link.name}"))
        com = []
        for axis, value in zip("xyz", com_num):
            s = sp.Symbol(f"c{axis}_{tag}")
            parameters.append(Parameter(str(s), float(value), "m", f"COM of link {link.name} along {axis}"))
            com.append(s)
        I = sp.zeros(3, 3)
        for label, a, b in _INERTIA_NAMES:
            s = sp.Symbol(f"{label}_{tag}")
            parameters.append(Parameter(str(s), float(I_num[a, b]), "kg*m^2", f"inertia of link {link.name}"))
            I[a, b] = I[b, a] = s
        return m, sp.Matrix(com), I

    # walk the chain: a body collects its link and the links fixed to it; one moving joint continues it
    body = _Body()
    frontier: list[tuple[Any, np.ndarray]] = [(links[roots[0]], np.eye(4))]
    moving: list[tuple[Any, np.ndarray]] = []
    while True:
        while frontier:
            link, T = frontier.pop()
            m, c, I = inertial_of(link)
            R, p = _mat(T[:3, :3]), _mat(T[:3, 3].reshape(3, 1))
            body.add(m, R * c + p, R * I * R.T)
            for j in children[link.name]:
                T_j = T @ (np.eye(4) if j.origin is None else np.asarray(j.origin, float))
                if j.type == "fixed":
                    frontier.append((links[j.child], T_j))
                else:
                    moving.append((j, T_j))
        if joints:
            joints[-1] = _with_link(joints[-1], body.link())
        if not moving:
            break
        if len(moving) > 1:
            raise ModelError(
                "the moving joints do not form a chain: a body has several",
                field="joints",
                value=[j.name for j, _ in moving],
                hint="underact models serial chains",
            )
        j, T = moving.pop()
        joints.append(_joint(j, T))
        body = _Body()
        frontier = [(links[j.child], np.eye(4))]
    if not joints:
        raise ModelError("the file has no moving joint", field="joints")
    coordinate_names = [jt.name for jt in joints]
    by_urdf = {j.name: identifier(j.name) for j in robot.joints}
    passive_ids = []
    for p in passive:
        if p not in by_urdf or by_urdf[p] not in coordinate_names:
            raise ModelError(
                "unknown moving joint", field="passive", value=p, hint=f"moving joints: {', '.join(coordinate_names)}"
            )
        passive_ids.append(by_urdf[p])
    if joints[0].link.mass == 0 and len(joints) == 1:
        raise ModelError("the only moving link has no mass", field="links")
    return ChainModel(
        name=name or identifier(robot.name),
        joints=joints,
        actuated=[n for n in coordinate_names if n not in passive_ids],
        parameters=parameters,
        gravity=(0, 0, "-g"),
        description=f"URDF robot {robot.name}",
        set_points={k: dict(v) for k, v in set_points.items()},
    )


def _joint(j: Any, T: np.ndarray) -> Joint:
    kind = _MOVING[j.type]
    axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
    if not np.linalg.norm(axis) > 0:
        raise ModelError("axis has zero length", field=f"joint {j.name}.axis", value=axis.tolist())
    limits = None
    bounded = j.type != "continuous" and j.limit is not None and None not in (j.limit.lower, j.limit.upper)
    if bounded and j.limit.lower < j.limit.upper:  # a URDF writes lower = upper = 0 for "not given"
        limits = Limits(float(j.limit.lower), float(j.limit.upper))
    friction = Friction()
    if j.dynamics is not None:
        friction = Friction(viscous=float(j.dynamics.damping or 0.0), coulomb=float(j.dynamics.friction or 0.0))
    roll, pitch, yaw = _rpy_of(T[:3, :3])
    return Joint(
        identifier(j.name),
        kind,
        Link(0),
        axis=tuple(float(a) for a in axis),
        origin=Origin(xyz=tuple(float(v) for v in T[:3, 3]), rpy=(roll, pitch, yaw)),
        friction=friction,
        limits=limits,
        description=f"URDF joint {j.name} ({j.type}), moves link {j.child}",
    )


def _with_link(joint: Joint, link: Link) -> Joint:
    from dataclasses import replace

    return replace(joint, link=link)
