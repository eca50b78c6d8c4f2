"""Independent reference: the same chain derived with sympy.physics.mechanics.

Only the *input* (the resolved spec: joint axes, origins, masses, COMs, inertias, gravity)
is shared with :mod:`derive`; the kinematics and the equations of motion come from
sympy's own ``ReferenceFrame``/``Point`` machinery and Kane's or Lagrange's method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import sympy as sp
import sympy.physics.mechanics as me

from underact.derive.errors import ModelError
from underact.derive.resolve import Resolved
from underact.derive.spec import JointType


@dataclass
class MechanicsModel:
    """Equations M(q) u' = forcing(q, u) with u = q' and plain symbols for q, u.

    mass_matrix: (n, n); forcing: (n, 1) = −(C q' + G) for a frictionless chain;
    gravity: (n, 1) = G(q) (forcing at u = 0, negated).
    """

    mass_matrix: sp.Matrix
    forcing: sp.Matrix
    gravity: sp.Matrix
    coordinates: list[sp.Symbol]
    velocities: list[sp.Symbol]


def mechanics_chain(res: Resolved, method: Literal["kane", "lagrange"] = "kane") -> MechanicsModel:
    """Build ``res`` (a chain) with sympy.physics.mechanics and return its equations."""
    if res.kind != "chain":
        raise ModelError("the sympy.physics.mechanics reference needs a chain model", field="kind", value=res.kind)
    n = res.n
    q = me.dynamicsymbols(f"q0:{n}")
    u = me.dynamicsymbols(f"u0:{n}")
    t = me.dynamicsymbols._t
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    bodies, loads = [], []
    assert res.gravity is not None  # a chain always has one
    g_vec = res.gravity[0] * N.x + res.gravity[1] * N.y + res.gravity[2] * N.z
    placed: list[tuple[me.ReferenceFrame, me.Point]] = []  # each link's frame and origin
    for k, j in enumerate(res.joints):
        parent_frame, parent_point = (N, O) if j.parent < 0 else placed[j.parent]
        pre = me.ReferenceFrame(f"P{k}")
        yaw, pitch, roll = j.rpy[2], j.rpy[1], j.rpy[0]
        # URDF rpy: parent_R_pre = Rz(yaw) Ry(pitch) Rx(roll) = body-fixed Z-Y-X rotation
        pre.orient_body_fixed(parent_frame, (yaw, pitch, roll), "ZYX")
        joint_point = parent_point.locatenew(
            f"J{k}", j.xyz[0] * parent_frame.x + j.xyz[1] * parent_frame.y + j.xyz[2] * parent_frame.z
        )
        axis = j.axis[0] * pre.x + j.axis[1] * pre.y + j.axis[2] * pre.z
        body_frame = me.ReferenceFrame(f"B{k}")
        if j.type is JointType.REVOLUTE:
            body_frame.orient_axis(pre, axis, j.multiplier * q[j.coordinate] + j.offset)
            origin = joint_point
        else:
            body_frame.orient_axis(pre, pre.z, 0)
            origin = joint_point.locatenew(f"D{k}", (j.multiplier * q[j.coordinate] + j.offset) * axis)
        com = origin.locatenew(f"G{k}", j.com[0] * body_frame.x + j.com[1] * body_frame.y + j.com[2] * body_frame.z)
        com.set_vel(N, com.pos_from(O).dt(N))
        I = j.inertia
        dyad = me.inertia(body_frame, I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[0, 2])
        body = me.RigidBody(f"body{k}", com, body_frame, j.mass, (dyad, com))
        bodies.append(body)
        loads.append((com, j.mass * g_vec))
        placed.append((body_frame, origin))

    qs = [sp.Symbol(f"_q{k}") for k in range(n)]
    us = [sp.Symbol(f"_u{k}") for k in range(n)]
    if method == "kane":
        # generalized speeds u = q' make the speeds' kinematics trivial
        for b in bodies:
            b.frame.set_ang_vel(N, b.frame.ang_vel_in(N).subs({qi.diff(t): ui for qi, ui in zip(q, u)}))
        for b in bodies:
            b.masscenter.set_vel(N, b.masscenter.vel(N).subs({qi.diff(t): ui for qi, ui in zip(q, u)}))
        kane = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=[qi.diff(t) - ui for qi, ui in zip(q, u)])
        kane.kanes_equations(bodies, loads)
        M, f = kane.mass_matrix, kane.forcing
        repl = {**dict(zip(u, us)), **dict(zip(q, qs))}
    else:
        L = me.Lagrangian(N, *bodies)
        lm = me.LagrangesMethod(L, q, forcelist=loads, frame=N)
        lm.form_lagranges_equations()
        M, f = lm.mass_matrix, lm.forcing
        repl = {**{qi.diff(t): us_ for qi, us_ in zip(q, us)}, **dict(zip(q, qs))}
    M = me.msubs(M, repl)
    f = me.msubs(f, repl)
    G = -f.subs(dict.fromkeys(us, 0))
    # rename to the model's own coordinate/velocity symbols
    names = {**dict(zip(qs, res.coordinates)), **dict(zip(us, res.velocities))}
    return MechanicsModel(
        M.xreplace(names), f.xreplace(names), G.xreplace(names), list(res.coordinates), list(res.velocities)
    )
