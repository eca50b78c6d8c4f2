"""URDF files as model sources: the tree of moving joints becomes a :class:`ChainModel`.

Parsed with yourdfpy (no mesh is loaded). What real files hold is supported:

- ``revolute`` and ``continuous`` joints (revolute), ``prismatic`` joints, with their limits;
- ``fixed`` joints: the child link is merged into its parent body (mass, COM and inertia by
  the parallel-axis theorem) and the fixed transform is folded into the next joint's origin;
- kinematic trees (a gripper's two fingers): each joint names its parent joint
  (``Joint.parent``), parents before children;
- locked joints (``lock``: joint -> position): held at that position, merged like a fixed
  joint — the common way to drop a gripper; a ``<mimic>`` joint whose leader is locked is
  held at ``multiplier·q + offset`` with it;
- an undeclared root link (``world``, as Pinocchio and Drake accept it);
- inertial origins with rpy (the inertia tensor is rotated into the link frame);
- ``<dynamics damping friction>`` -> viscous and Coulomb friction of the joint;
- gravity g = 9.81 m/s² along −z of the root link (parameter ``g``).

- ``<mimic>`` joints whose leader moves: no coordinate of their own (:class:`Mimic`), their
  links move at ``multiplier·q_leader + offset``, as Pinocchio's ``mimic=True`` reads them.

Floating and planar joints (a free base) and closed loops (a link with two parent joints)
get a ModelError naming the joint and the fix. The
coordinates are the moving joints from the root, parents first; actuated are all but
``passive``. Numbers stay numbers (exact decimals) unless their link is named in
``symbolic`` (``"*"``: every link with a mass but the root): then its mass, COM and inertia become
parameters ``m_<link>``, ``cx_<link>``…, ``Ixx_<link>``… with the file's values, so that the regressor,
the uncertainty bounds and a campaign's parameter spread apply.
"""

from __future__ import annotations

import io
import logging
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from underact.derive.datafile import read_text
from underact.derive.errors import ModelError
from underact.derive.resolve import exact
from underact.derive.spec import BASE, ChainModel, Friction, Joint, Limits, Link, Mimic, Origin, Parameter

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
    lock: Mapping[str, float] | None = None,
) -> ChainModel:
    """The kinematic tree of the URDF file ``path`` (see the module docstring).

    passive: URDF names of the moving joints that have no actuator.
    symbolic: URDF names of links whose mass, COM and inertia become parameters ("*": every link with a mass
    but the root).
    lock: URDF joint name -> position [rad or m] at which that joint is held (a fixed joint there).
    """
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
        return _tree(robot, passive, symbolic, set_points or {}, name, dict(lock or {}))
    except ModelError as err:
        raise err.with_source(source) from None


def _check_joints(robot: Any, links: Mapping[str, Any]) -> str | None:
    """Refuse what underact does not model, naming the joint; return an undeclared root link's name (``world``)."""
    undeclared: set[str] = set()
    child_of: dict[str, str] = {}
    for j in robot.joints:
        if j.type in ("floating", "planar"):
            raise ModelError(
                f"{j.type} joints are not supported: underact models fixed-base manipulators",
                field=f"joint {j.name}.type",
                value=j.type,
                hint=f"fix the base: make joint {j.name} `fixed` (or remove it and start the file at the robot's base)",
            )
        if j.type not in _MOVING and j.type != "fixed":
            raise ModelError(
                f"{j.type} joints are not supported",
                field=f"joint {j.name}.type",
                value=j.type,
                hint="underact models revolute, continuous, prismatic and fixed joints",
            )
        if j.child not in links:
            raise ModelError(
                "joint names a child link the file does not define", field=f"joint {j.name}.child", value=j.child
            )
        if j.child in child_of:
            raise ModelError(
                f"link {j.child} is the child of two joints ({child_of[j.child]} and {j.name}): a closed kinematic "
                "loop, which a URDF tree cannot describe",
                field=f"joint {j.name}.child",
                value=j.child,
                hint="open the loop: keep one of the two joints (underact models trees of rigid links)",
            )
        child_of[j.child] = j.name
        if j.parent not in links:
            undeclared.add(j.parent)
    if len(undeclared) > 1:
        raise ModelError(
            "joints name parent links the file does not define",
            field="joints",
            value=sorted(undeclared),
            hint="declare the links (one undeclared root, such as `world`, is accepted)",
        )
    return next(iter(undeclared), None)


def _root(robot: Any, children: Mapping[str, list[Any]]) -> str:
    """The one link no joint moves (the base); ModelError otherwise."""
    child_links = {j.child for j in robot.joints}
    roots = [n for n in children if n not in child_links]
    if len(roots) != 1:
        raise ModelError(
            "a robot needs exactly one root link (the base)",
            field="links",
            value=roots,
            hint="connect every link to the base by a joint",
        )
    return roots[0]


def _passive_ids(robot: Any, passive: Sequence[str], coordinate_names: Sequence[str]) -> list[str]:
    """The model's names of the URDF joints given as passive (each must be a moving joint)."""
    by_urdf = {j.name: identifier(j.name) for j in robot.joints}
    out = []
    for p in passive:
        if p not in by_urdf or by_urdf[p] not in coordinate_names:
            raise ModelError(
                "unknown moving joint", field="passive", value=p, hint=f"moving joints: {', '.join(coordinate_names)}"
            )
        out.append(by_urdf[p])
    return out


def _tree(
    robot: Any,
    passive: Sequence[str],
    symbolic: Sequence[str],
    set_points: Mapping[str, Mapping[str, float]],
    name: str | None,
    lock: dict[str, float],
) -> ChainModel:
    links = {link.name: link for link in robot.links}
    world = _check_joints(robot, links)
    by_name = {j.name: j for j in robot.joints}
    locked = _locked_positions(robot, by_name, lock)
    children: dict[str, list[Any]] = {n: [] for n in [*links, *([world] if world else [])]}
    for j in robot.joints:
        children[j.parent].append(j)
    root = _root(robot, children)
    symbolic_set = set(symbolic)
    if "*" in symbolic_set:  # every link with a mass but the root (fixed to the world, its inertia never acts)
        symbolic_set = {
            n for n, link in links.items() if n != root and link.inertial is not None and link.inertial.mass
        }
    unknown = symbolic_set - set(links)
    if unknown:
        raise ModelError("unknown link", field="symbolic", value=sorted(unknown), hint=f"links: {', '.join(links)}")

    parameters: list[Parameter] = [Parameter("g", 9.81, "m/s^2", "gravitational acceleration")]
    inertial = _Inertials(symbolic_set, parameters)
    joints: list[Joint] = []
    # grow the tree from the root, depth first (siblings in the file's order): a body collects its link and the
    # links fixed (or locked) to it; each moving joint leaving it moves a child body. Parents precede children.
    order = {j.name: k for k, j in enumerate(robot.joints)}

    def body_of(first: str) -> tuple[_Body, list[tuple[Any, np.ndarray]]]:
        body = _Body()
        frontier: list[tuple[str, np.ndarray]] = [(first, np.eye(4))]
        leaving: list[tuple[Any, np.ndarray]] = []
        while frontier:
            link_name, T = frontier.pop()
            if link_name in links:
                m, c, I = inertial.of(links[link_name])
                R, p = _mat(T[:3, :3]), _mat(T[:3, 3].reshape(3, 1))
                body.add(m, R * c + p, R * I * R.T)
            for j in children[link_name]:
                T_j = T @ (np.eye(4) if j.origin is None else np.asarray(j.origin, float))
                if j.type == "fixed":
                    frontier.append((j.child, T_j))
                elif j.name in locked:
                    frontier.append((j.child, T_j @ _motion(j, locked[j.name])))
                else:
                    leaving.append((j, T_j))
        return body, sorted(leaving, key=lambda item: order[item[0].name])

    _, leaving = body_of(root)  # the base: fixed, its mass bears on nothing
    stack = [(j, T, BASE) for j, T in reversed(leaving)]
    while stack:
        j, T, parent = stack.pop()
        body, leaving = body_of(j.child)
        joints.append(replace(_joint(j, T, parent), link=body.link()))
        stack += [(jj, TT, joints[-1].name) for jj, TT in reversed(leaving)]
    if not joints:
        raise ModelError("the file has no moving joint", field="joints", hint="lock fewer joints")
    coordinate_names = [jt.name for jt in joints if jt.mimic is None]
    passive_ids = _passive_ids(robot, passive, coordinate_names)
    if joints[0].link.mass == 0 and len(joints) == 1:
        raise ModelError("the only moving link has no mass", field="links")
    described = f"URDF robot {robot.name}" + (f", locked: {_lock_text(locked)}" if locked else "")
    return ChainModel(
        name=name or (re.sub(r"_+", "_", identifier(robot.name)).rstrip("_") or "robot"),
        joints=joints,
        actuated=[n for n in coordinate_names if n not in passive_ids],
        parameters=parameters,
        gravity=(0, 0, "-g"),
        description=described,
        set_points={k: dict(v) for k, v in set_points.items()},
    )


def _lock_text(locked: Mapping[str, float]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in locked.items())


def _locked_positions(robot: Any, by_name: Mapping[str, Any], lock: Mapping[str, float]) -> dict[str, float]:
    """URDF joint name -> held position, for the joints ``lock`` names and the mimic joints that follow them.

    A mimic joint (``<mimic joint="J" multiplier="k" offset="c"/>``) sits at k·q_J + c: locked with J. A
    mimic joint whose leader moves is refused with the fix (lock the leader).
    """
    moving = [j.name for j in robot.joints if j.type in _MOVING]
    out: dict[str, float] = {}
    for joint_name, value in lock.items():
        if joint_name not in by_name or by_name[joint_name].type not in _MOVING:
            raise ModelError(
                "unknown moving joint",
                field="lock",
                value=joint_name,
                hint=f"moving joints: {', '.join(moving)}",
            )
        if by_name[joint_name].mimic is not None:
            raise ModelError(
                "a mimic joint follows its leader: lock the leader instead",
                field="lock",
                value=joint_name,
                hint=f"lock {by_name[joint_name].mimic.joint}",
            )
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ModelError(
                "a locked joint's position must be a finite number", field=f"lock.{joint_name}", value=value
            )
        out[joint_name] = _within_limits(by_name[joint_name], float(value), f"lock.{joint_name}")
    for j in robot.joints:
        if j.mimic is None or j.type not in _MOVING:
            continue
        leader = j.mimic.joint
        if leader not in by_name or by_name[leader].type not in _MOVING:
            raise ModelError(
                "a mimic joint must follow a moving joint of the file",
                field=f"joint {j.name}.mimic",
                value=leader,
                hint=f"moving joints: {', '.join(moving)}",
            )
        if by_name[leader].mimic is not None:
            raise ModelError(
                f"joint {j.name} mimics joint {leader}, which mimics another",
                field=f"joint {j.name}.mimic",
                value=leader,
                hint=f"let {j.name} mimic {by_name[leader].mimic.joint} directly",
            )
        if leader in out:  # a locked leader holds its follower too; a moving one makes it a Mimic (_joint)
            multiplier, offset = _mimic_numbers(j)
            out[j.name] = multiplier * out[leader] + offset
    return out


def _mimic_numbers(j: Any) -> tuple[float, float]:
    multiplier = 1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier)
    offset = 0.0 if j.mimic.offset is None else float(j.mimic.offset)
    return multiplier, offset


def _within_limits(j: Any, value: float, fieldpath: str) -> float:
    if j.type != "continuous" and j.limit is not None and None not in (j.limit.lower, j.limit.upper):
        lower, upper = float(j.limit.lower), float(j.limit.upper)
        if lower < upper and not lower - 1e-12 <= value <= upper + 1e-12:
            raise ModelError(
                "the locked position is outside the joint's limits",
                field=fieldpath,
                value=value,
                hint=f"give a value in [{lower:g}, {upper:g}]",
            )
    return value


def _motion(j: Any, value: float) -> np.ndarray:
    """The 4×4 transform of joint ``j``'s motion by ``value`` about/along its axis (in its own frame)."""
    axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
    norm = float(np.linalg.norm(axis))
    if not norm > 0:
        raise ModelError("axis has zero length", field=f"joint {j.name}.axis", value=axis.tolist())
    u = axis / norm
    T = np.eye(4)
    if _MOVING[j.type] == "prismatic":
        T[:3, 3] = u * value
    else:
        K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        T[:3, :3] = np.eye(3) + math.sin(value) * K + (1 - math.cos(value)) * (K @ K)
    return T


class _Inertials:
    """Each link's (mass, COM, inertia about the COM) in its frame; symbolic links as parameters."""

    def __init__(self, symbolic: set[str], parameters: list[Parameter]) -> None:
        self.symbolic = symbolic
        self.parameters = parameters

    def of(self, link: Any) -> tuple[sp.Expr, sp.Matrix, sp.Matrix]:
        inertial = link.inertial
        if inertial is None:
            return sp.Integer(0), sp.zeros(3, 1), sp.zeros(3, 3)
        T = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float)
        I_frame = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), float)
        R = _mat(T[:3, :3])
        I_exact = R * _mat(I_frame) * R.T  # exactly symmetric
        com_num, I_num = T[:3, 3], np.array(I_exact.tolist(), float)
        if link.name not in self.symbolic:
            return _num(inertial.mass or 0.0), _mat(com_num.reshape(3, 1)), I_exact
        tag = identifier(link.name)
        m = sp.Symbol(f"m_{tag}")
        self.parameters.append(Parameter(str(m), float(inertial.mass or 0.0), "kg", f"mass of link {link.name}"))
        com = []
        for axis, value in zip("xyz", com_num):
            s = sp.Symbol(f"c{axis}_{tag}")
            self.parameters.append(Parameter(str(s), float(value), "m", f"COM of link {link.name} along {axis}"))
            com.append(s)
        I = sp.zeros(3, 3)
        for label, a, b in _INERTIA_NAMES:
            s = sp.Symbol(f"{label}_{tag}")
            self.parameters.append(Parameter(str(s), float(I_num[a, b]), "kg*m^2", f"inertia of link {link.name}"))
            I[a, b] = I[b, a] = s
        return m, sp.Matrix(com), I


def _joint(j: Any, T: np.ndarray, parent: str) -> Joint:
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
    mimic = None
    if j.mimic is not None:
        multiplier, offset = _mimic_numbers(j)
        mimic = Mimic(identifier(j.mimic.joint), multiplier, offset)
    return Joint(
        identifier(j.name),
        kind,
        Link(0),
        axis=tuple(float(a) for a in axis),
        origin=Origin(xyz=tuple(float(v) for v in T[:3, 3]), rpy=(roll, pitch, yaw)),
        friction=friction,
        limits=limits,
        description=f"URDF joint {j.name} ({j.type}), moves link {j.child}"
        + (f", mimics {j.mimic.joint}" if mimic else ""),
        parent=parent,
        mimic=mimic,
    )
