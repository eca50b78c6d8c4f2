"""Forward kinematics of a serial chain in exact trigonometric-polynomial form.

Frames follow URDF: frame k is frame k−1 moved by the joint's fixed origin (translation,
then rotation) and then by the joint motion (rotation about ``axis`` by θ_k for a revolute
joint, translation along ``axis`` by d_k for a prismatic one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp

from underact.derive.errors import DerivationError
from underact.derive.resolve import Resolved
from underact.derive.spec import JointType
from underact.derive.trigpoly import TrigPoly, TrigRing

Vec = list[TrigPoly]  # length 3
Mat = list[list[TrigPoly]]  # 3 × 3, row-major


def matvec(R: Mat, v: Vec) -> Vec:
    return [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]


def matmul(A: Mat, B: Mat) -> Mat:
    return [[A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)] for i in range(3)]


def transpose(A: Mat) -> Mat:
    return [[A[j][i] for j in range(3)] for i in range(3)]


def vadd(a: Vec, b: Vec) -> Vec:
    return [a[i] + b[i] for i in range(3)]


def dot(a: Vec, b: Vec) -> TrigPoly:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@dataclass
class LinkKinematics:
    """World-frame kinematics of one link.

    com: COM position r_k [m], shape (3,).
    rotation: R_k, world <- link frame, shape (3, 3).
    axis_world: world direction of joint k's axis (pre-joint frame), shape (3,).
    """

    com: Vec
    rotation: Mat
    axis_world: Vec


def _const_vec(R: TrigRing, v: sp.Matrix) -> Vec:
    return [R.from_sympy(v[i]) for i in range(3)]


def _const_mat(R: TrigRing, M: sp.Matrix) -> Mat:
    return [[R.from_sympy(M[i, j]) for j in range(3)] for i in range(3)]


def _axis_rotation(R: TrigRing, u: Vec, angle: sp.Symbol) -> Mat:
    """Rodrigues: cos θ I + sin θ [u]× + (1 − cos θ) u uᵀ (u a unit vector)."""
    c, s = R.cos(angle), R.sin(angle)
    one = R.const(1)
    omc = one - c
    ux, uy, uz = u
    cross = [[R.zero(), -uz, uy], [uz, R.zero(), -ux], [-uy, ux, R.zero()]]
    out: Mat = []
    for i in range(3):
        row = []
        for j in range(3):
            e = u[i] * u[j] * omc + cross[i][j] * s
            if i == j:
                e = e + c
            row.append(e)
        out.append(row)
    return out


def chain_kinematics(
    res: Resolved, R: TrigRing, on_link: Callable[[int, LinkKinematics], None] | None = None
) -> list[LinkKinematics]:
    """World-frame COM position, rotation and joint axis of every link of ``res`` (a chain or a tree).

    on_link: called with each link's index and kinematics as soon as they are known (it may raise to stop).
    """
    one, zero = R.const(1), R.zero()
    base_rot: Mat = [[one if i == j else zero for j in range(3)] for i in range(3)]
    base_pos: Vec = [zero, zero, zero]
    out: list[LinkKinematics] = []
    frames: list[tuple[Mat, Vec]] = []  # link k's frame: rotation world <- k, origin in the world
    for k, j in enumerate(res.joints):
        q = res.coordinates[j.coordinate]
        rot, pos = (base_rot, base_pos) if j.parent < 0 else frames[j.parent]
        pos = vadd(pos, matvec(rot, _const_vec(R, j.xyz)))
        rot = matmul(rot, _const_mat(R, j.rotation))
        u = _const_vec(R, j.axis)
        axis_world = matvec(rot, u)
        if j.type is JointType.REVOLUTE:
            if j.mimics:  # k·q + o: in the algebra of sin q, cos q only for k = ±1 and no offset
                if j.offset != 0 or abs(j.multiplier) != 1:
                    raise DerivationError(
                        f"model {res.name}: joint {j.name} turns by {j.multiplier}·{q} + {j.offset}: the closed form "
                        "takes revolute mimic joints with a multiplier of ±1 and no offset (fix: lock its leader "
                        f"{q} with --lock, or describe the coupling as one joint)"
                    )
                if j.multiplier == -1:
                    u = [-a for a in u]
            rot = matmul(rot, _axis_rotation(R, u, q))
        else:
            dq = R.gen(q)
            if j.mimics:
                dq = dq * R.const(j.multiplier) + R.const(j.offset)
            pos = vadd(pos, [a * dq for a in axis_world])
        com = vadd(pos, matvec(rot, _const_vec(R, j.com)))
        frames.append((rot, pos))
        out.append(LinkKinematics(com, rot, axis_world))
        if on_link is not None:
            on_link(k, out[-1])
    return out
