"""Recursive rigid-body algorithms traced in CasADi SX: the code-generation path that scales.

The closed form (``derive.lagrange``) writes every entry of H, C, G as a sum of products of
sines and cosines; its size grows steeply with the number of joints (much faster still on
spatial chains with rotated joint frames). The recursive algorithms below compute the same
quantities in O(n) (RNEA, ABA) or O(n²) (CRBA) arithmetic per call, from the chain's joint
data alone (no symbolic derivation): traced once with CasADi SX symbols they become an
expression graph whose size grows gently with n. Constants are folded while tracing (CasADi
drops products with a constant zero and one on the fly), so a planar chain keeps its
structural zeros out of the code.

Conventions (the chain's, see ``derive.kinematics``): frame k is frame k−1 moved by joint
k's fixed origin (translation ``xyz``, then rotation ``rotation``) and then by the joint
motion about/along ``axis``. Link k's mass, COM and inertia (about the COM) are in frame k.
Vectors are 3×1 SX, expressed in the frame of the link they belong to; ``gravity`` is the
acceleration of gravity in the base frame [m/s²], as in V = −Σ m_k gᵀ r_k.

References: J. Y. S. Luh, M. W. Walker, R. P. C. Paul, "On-line computational scheme for
mechanical manipulators" (1980) for the RNEA; R. Featherstone, *Rigid Body Dynamics
Algorithms* (2008), chapters 6 and 7, for the CRBA and the articulated-body algorithm.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial

import casadi as ca
import sympy as sp

from underact.derive.codegen.casadi_bridge import times_reciprocal, to_casadi_matrix
from underact.derive.errors import CodegenError
from underact.derive.resolve import Resolved
from underact.derive.spec import JointType


@dataclass(frozen=True)
class TracedJoint:
    """One joint and the link it moves, as CasADi values (numbers when parameters are folded).

    xyz: (3, 1) origin of frame k in frame k−1 [m]; rotation: (3, 3) fixed rotation frame
    k−1 <- joint frame; axis: (3, 1) unit axis in the joint frame; mass [kg]; com: (3, 1)
    [m] in frame k; inertia: (3, 3) about the COM in frame k [kg·m²].
    """

    revolute: bool
    xyz: ca.SX
    rotation: ca.SX
    axis: ca.SX
    mass: ca.SX
    com: ca.SX
    inertia: ca.SX
    parent: int = -1  # λ(k): the joint this one is mounted on, −1 for the base
    coordinate: int = -1  # the coordinate that moves it: its position is multiplier · q[coordinate] + offset
    multiplier: float = 1.0
    offset: float = 0.0

    @property
    def mimics(self) -> bool:
        return not (self.multiplier == 1 and self.offset == 0)


@dataclass(frozen=True)
class TracedChain:
    """A chain's (or tree's) joints and gravity [m/s²] (3, 1) as CasADi values; joint k's parent
    λ(k) < k (a serial chain: λ(k) = k − 1). ``coordinates``: how many (fewer than the joints where
    some joint mimics another)."""

    joints: tuple[TracedJoint, ...]
    gravity: ca.SX
    coordinates: int = -1  # −1: one per joint

    @property
    def n(self) -> int:
        return len(self.joints) if self.coordinates < 0 else self.coordinates

    @property
    def has_mimic(self) -> bool:
        return any(j.mimics or j.coordinate != k for k, j in enumerate(self.joints))

    def joint_values(self, x: ca.SX, position: bool) -> list[ca.SX]:
        """Each joint's position (``position``: k·x + o) or rate (k·x) from coordinate values x (n, 1)."""
        out = []
        for j in self.joints:
            v = x[j.coordinate]
            if j.multiplier != 1:
                v = j.multiplier * v
            if position and j.offset != 0:
                v = v + j.offset
            out.append(v)
        return out

    @property
    def parents(self) -> list[int]:
        return [j.parent for j in self.joints]


def trace_chain(res: Resolved, sub: Mapping[sp.Symbol, ca.SX], values: Mapping[sp.Symbol, sp.Expr]) -> TracedChain:
    """The joint data of chain ``res`` as CasADi values.

    sub: parameter symbol -> SX symbol for parameters kept symbolic; values: parameter
    symbol -> exact value for parameters folded in (one of the two for every parameter).
    """
    if res.kind != "chain" or res.gravity is None:
        raise CodegenError(
            f"model {res.name}: the recursive algorithms need a kinematic chain (joints with origins, masses "
            "and inertias); an energy model has no links to recurse over"
        )

    def conv(M: sp.Matrix) -> ca.SX:
        return to_casadi_matrix(M.xreplace(dict(values)), sub)

    joints = []
    for j in res.joints:
        joints.append(
            TracedJoint(
                revolute=j.type is JointType.REVOLUTE,
                xyz=conv(j.xyz),
                rotation=conv(j.rotation),
                axis=conv(j.axis),
                mass=conv(sp.Matrix([j.mass])),
                com=conv(j.com),
                inertia=conv(j.inertia),
                parent=j.parent,
                coordinate=j.coordinate,
                multiplier=float(j.multiplier),
                offset=float(j.offset),
            )
        )
    return TracedChain(tuple(joints), conv(res.gravity), res.n)


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def _rodrigues(u: ca.SX, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` about unit axis ``u``: cos θ I + sin θ [u]× + (1 − cos θ) u uᵀ, (3, 3)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return c * ca.SX.eye(3) + s * _skew(u) + (1 - c) * ca.mtimes(u, u.T)


@dataclass(frozen=True)
class _Link:
    """Joint k's placement at configuration q: E = rotation frame k−1 <- frame k, p = origin of k in k−1."""

    E: ca.SX  # (3, 3)
    p: ca.SX  # (3, 1)
    s_w: ca.SX  # (3, 1) angular part of the joint's motion subspace, frame k
    s_v: ca.SX  # (3, 1) linear part, frame k


def _placements(chain: TracedChain, q: ca.SX) -> list[_Link]:
    out = []
    zero = ca.SX.zeros(3, 1)
    for j, qk in zip(chain.joints, chain.joint_values(q, position=True)):
        if j.revolute:
            E = ca.mtimes(j.rotation, _rodrigues(j.axis, qk))
            out.append(_Link(E, j.xyz, j.axis, zero))
        else:
            p = j.xyz + ca.mtimes(j.rotation, j.axis) * qk
            out.append(_Link(j.rotation, p, zero, j.axis))
    return out


def _motions(
    chain: TracedChain, links: list[_Link], qd_j: list[ca.SX], qdd_j: list[ca.SX], gravity: bool
) -> list[tuple[ca.SX, ca.SX, ca.SX]]:
    """Each link's (ω, ω', a), in its own frame: the RNEA's forward pass (a includes −g at the base)."""
    base = (ca.SX.zeros(3, 1), ca.SX.zeros(3, 1), -chain.gravity if gravity else ca.SX.zeros(3, 1))
    motion: list[tuple[ca.SX, ca.SX, ca.SX]] = []
    for k, (j, L) in enumerate(zip(chain.joints, links)):
        w, dw, a = base if j.parent < 0 else motion[j.parent]
        Et = L.E.T
        w_in = ca.mtimes(Et, w)
        a = ca.mtimes(Et, a + ca.cross(dw, L.p) + ca.cross(w, ca.cross(w, L.p)))
        dw = ca.mtimes(Et, dw)
        if j.revolute:
            w = w_in + L.s_w * qd_j[k]
            dw = dw + ca.cross(w_in, L.s_w * qd_j[k]) + L.s_w * qdd_j[k]
        else:
            w = w_in
            a = a + 2 * ca.cross(w_in, L.s_v * qd_j[k]) + L.s_v * qdd_j[k]
        motion.append((w, dw, a))
    return motion


def _joint_forces(chain: TracedChain, links: list[_Link], forces: list[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """τ (n, 1) from each link's own (f, n) about its frame's origin: the RNEA's backward pass."""
    forces = list(forces)
    tau: list[ca.SX | None] = [None] * chain.n
    for k in reversed(range(len(chain.joints))):
        j, L = chain.joints[k], links[k]
        f, n = forces[k]
        tau_k = ca.dot(L.s_w, n) + ca.dot(L.s_v, f)
        if j.multiplier != 1:
            tau_k = j.multiplier * tau_k  # a mimic joint's force, projected on its leader's coordinate
        c, earlier = j.coordinate, tau[j.coordinate]
        tau[c] = tau_k if earlier is None else earlier + tau_k
        if j.parent >= 0:
            f_parent = ca.mtimes(L.E, f)
            fp, np_ = forces[j.parent]
            forces[j.parent] = (fp + f_parent, np_ + (ca.mtimes(L.E, n) + ca.cross(L.p, f_parent)))
    return ca.vertcat(*[ca.SX(0) if t is None else t for t in tau])


def rnea(chain: TracedChain, q: ca.SX, qd: ca.SX, qdd: ca.SX, gravity: bool = True) -> ca.SX:
    """Inverse dynamics without friction: τ = H(q) q'' + C(q, q') q' + G(q), shape (n, 1) [N·m or N].

    Recursive Newton–Euler in link frames (Luh–Walker–Paul); gravity enters as an upward
    acceleration of the base (a_0 = −g), dropped when ``gravity`` is False.
    """
    links = _placements(chain, q)
    qd_j, qdd_j = chain.joint_values(qd, position=False), chain.joint_values(qdd, position=False)  # per joint
    motion = _motions(chain, links, qd_j, qdd_j, gravity)
    forces = []
    for j, (w, dw, a) in zip(chain.joints, motion):
        a_com = a + ca.cross(dw, j.com) + ca.cross(w, ca.cross(w, j.com))
        f_c = j.mass * a_com
        n_c = ca.mtimes(j.inertia, dw) + ca.cross(w, ca.mtimes(j.inertia, w))
        forces.append((f_c, n_c + ca.cross(j.com, f_c)))  # about frame k's origin; children add theirs
    return _joint_forces(chain, links, forces)


INERTIAL_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
"""Each link's standard (barycentric) parameters, in this order: mass [kg], first moment m·c [kg·m] and inertia
about its frame's origin [kg·m²] (Atkeson, An, Hollerbach 1986; the order Pinocchio's ``dynamicParameters`` uses
for the inertia is xx, xy, yy, xz, yz, zz — here xx, xy, xz, yy, yz, zz)."""


def inertial_parameters(chain: TracedChain) -> ca.SX:
    """θ: the joints' links' standard parameters (:data:`INERTIAL_PARAMETERS`), shape (10·joints, 1)."""
    out = []
    for j in chain.joints:
        c = j.com
        I_o = j.inertia + j.mass * (ca.dot(c, c) * ca.SX.eye(3) - ca.mtimes(c, c.T))  # parallel axes
        out += [j.mass, j.mass * c, I_o[0, 0], I_o[0, 1], I_o[0, 2], I_o[1, 1], I_o[1, 2], I_o[2, 2]]
    return ca.vertcat(*out)


def regressor(chain: TracedChain, q: ca.SX, qd: ca.SX, qdd: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(Y, θ): Y(q, q', q'') (n, 10·joints) with τ = Y θ (no friction), θ = :func:`inertial_parameters`.

    The Newton–Euler equations of a link are linear in its standard parameters: f = m a + ω' × h + ω × (ω × h),
    n_o = I_o ω' + ω × I_o ω + h × a (h = m c, a: the frame origin's acceleration, gravity included), so Y is the
    Jacobian of that RNEA in θ, free of θ. Columns of massless links or of parameters that do not act stay
    (θ is every link's; the base parameters are the closed form's, not this).
    """
    links = _placements(chain, q)
    qd_j, qdd_j = chain.joint_values(qd, position=False), chain.joint_values(qdd, position=False)
    motion = _motions(chain, links, qd_j, qdd_j, True)
    pi = ca.SX.sym("pi", 10 * len(chain.joints))
    forces = []
    for k, (w, dw, a) in enumerate(motion):
        m, h, P = pi[10 * k], pi[10 * k + 1 : 10 * k + 4], pi[10 * k + 4 : 10 * k + 10]
        I_o = ca.vertcat(
            ca.horzcat(P[0], P[1], P[2]),
            ca.horzcat(P[1], P[3], P[4]),
            ca.horzcat(P[2], P[4], P[5]),
        )
        f = m * a + ca.cross(dw, h) + ca.cross(w, ca.cross(w, h))
        n = ca.mtimes(I_o, dw) + ca.cross(w, ca.mtimes(I_o, w)) + ca.cross(h, a)
        forces.append((f, n))
    tau = _joint_forces(chain, links, forces)
    Y = ca.substitute(ca.jacobian(tau, pi), pi, ca.DM.zeros(pi.shape))  # τ is linear in π: Y is free of it
    return Y, inertial_parameters(chain)


def christoffel(H: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """The Christoffel Coriolis matrix of H(q), (n, n): C_ij = ½ Σ_k (∂_k H_ij + ∂_j H_ik − ∂_i H_jk) q'_k.

    With A = ∂(H q')/∂q (q' held), C = ½ (Ḣ + A − Aᵀ), Ḣ = Σ_k ∂_k H q'_k: so Ḣ − 2C = Aᵀ − A is skew by
    construction, whatever rounding the kernel does. Derivatives by CasADi's algorithmic differentiation of
    the traced H (exact: no finite differences).
    """
    n = q.numel()
    Hdot = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(H), q), qd), n, n)
    A = ca.jacobian(ca.mtimes(H, qd), q)
    return 0.5 * (Hdot + A - A.T)


def potential(chain: TracedChain, q: ca.SX) -> ca.SX:
    """V(q) = −Σ_k m_k gᵀ r_k [J], r_k: link k's COM in the base frame (forward kinematics)."""
    links = _placements(chain, q)
    frames: list[tuple[ca.SX, ca.SX]] = []
    V = ca.SX(0)
    for j, L in zip(chain.joints, links):
        R, o = (ca.SX.eye(3), ca.SX.zeros(3, 1)) if j.parent < 0 else frames[j.parent]
        o = o + ca.mtimes(R, L.p)
        R = ca.mtimes(R, L.E)
        frames.append((R, o))
        V = V - j.mass * ca.dot(chain.gravity, o + ca.mtimes(R, j.com))
    return V


# --- spatial algebra (Featherstone): motion vectors (ω, v), force vectors (n, f), 6 × 1


def _spatial_inertia(j: TracedJoint) -> ca.SX:
    """Link k's spatial inertia about frame k's origin, (6, 6)."""
    cx = _skew(j.com)
    top = ca.horzcat(j.inertia + j.mass * ca.mtimes(cx, cx.T), j.mass * cx)
    bottom = ca.horzcat(j.mass * cx.T, j.mass * ca.SX.eye(3))
    return ca.vertcat(top, bottom)


def crba(chain: TracedChain, q: ca.SX) -> ca.SX:
    """Mass matrix H(q), (n, n), by the composite-rigid-body algorithm (Featherstone, table 6.2)."""
    X = _joint_transforms(chain, q)
    n = len(chain.joints)
    S = [x.subspace for x in X]
    parent = chain.parents
    Ic = [_spatial_inertia(j) for j in chain.joints]
    for k in reversed(range(n)):
        if parent[k] >= 0:
            Ic[parent[k]] = Ic[parent[k]] + X[k].inertia_to_parent(Ic[k])
    H = ca.SX(n, n)
    for i in range(n):
        F = ca.mtimes(Ic[i], S[i])
        H[i, i] = ca.dot(S[i], F)
        j = i
        while parent[j] >= 0:  # up the path to the base; joints off it couple with i through nothing
            F = X[j].force_to_parent(F)
            j = parent[j]
            H[i, j] = ca.dot(F, S[j])
            H[j, i] = H[i, j]
    if not chain.has_mimic:
        return H
    # joints -> coordinates: joint k moves by multiplier_k · q'[coordinate_k], so H = Gᵀ H_joints G
    G = ca.DM.zeros(n, chain.n)
    for k, jt in enumerate(chain.joints):
        G[k, jt.coordinate] = jt.multiplier
    return ca.mtimes([G.T, H, G])


@dataclass(frozen=True)
class _JointTransform:
    """Motion vectors parent -> joint k as two factors, X = X_J(q) X_T: the tree's constant placement X_T
    (rotation R, origin p) and the joint's own motion X_J (a rotation about its axis, or a slide along it).
    Applied one after the other, each sparse factor costs less than their product, whose entries mix
    q's sines with the placement's constants (Featherstone, section 4.1)."""

    tree: ca.SX  # X_T (6, 6): [[Rᵀ, 0], [−Rᵀ[p]×, Rᵀ]]
    joint: ca.SX  # X_J(q) (6, 6)
    subspace: ca.SX  # S (6, 1) in frame k

    def motion(self, m: ca.SX) -> ca.SX:
        """X m of a motion vector m (6, 1) of the parent's frame."""
        return ca.mtimes(self.joint, ca.mtimes(self.tree, m))

    def force_to_parent(self, f: ca.SX) -> ca.SX:
        """Xᵀ f of a force vector f (6, 1) of frame k."""
        return ca.mtimes(self.tree.T, ca.mtimes(self.joint.T, f))

    def inertia_to_parent(self, inertia: ca.SX) -> ca.SX:
        """Xᵀ I X of a symmetric (6, 6) inertia of frame k, one triangle per factor."""
        return _congruence(self.tree, _congruence(self.joint, inertia))


def _joint_transforms(chain: TracedChain, q: ca.SX) -> list[_JointTransform]:
    out = []
    zero3 = ca.SX.zeros(3, 3)
    for j, qk in zip(chain.joints, chain.joint_values(q, position=True)):
        Rt = j.rotation.T
        tree = ca.vertcat(ca.horzcat(Rt, zero3), ca.horzcat(-ca.mtimes(Rt, _skew(j.xyz)), Rt))
        if j.revolute:
            Jt = _rodrigues(j.axis, qk).T
            joint = ca.vertcat(ca.horzcat(Jt, zero3), ca.horzcat(zero3, Jt))
            S = ca.vertcat(j.axis, ca.SX.zeros(3, 1))
        else:
            eye = ca.SX.eye(3)
            joint = ca.vertcat(ca.horzcat(eye, zero3), ca.horzcat(-_skew(j.axis * qk), eye))
            S = ca.vertcat(ca.SX.zeros(3, 1), j.axis)
        out.append(_JointTransform(tree, joint, S))
    return out


def aba(chain: TracedChain, q: ca.SX, qd: ca.SX, tau: ca.SX) -> ca.SX:
    """Forward dynamics without friction, q'' of H q'' + C q' + G = τ, (n, 1): the articulated-body
    algorithm (Featherstone, table 7.1), O(n), each joint's transform applied as its two factors and each
    articulated inertia formed as one triangle. Not for a chain with mimic joints (their coupling is no joint
    of the articulated-body recursion): solve with CRBA and RNEA there."""
    if chain.has_mimic:
        raise CodegenError("the articulated-body algorithm has no mimic joints: use CRBA and RNEA")
    X = _joint_transforms(chain, q)
    n = chain.n
    S = [x.subspace for x in X]
    v: list[ca.SX] = []
    c = []
    IA = []
    pA = []
    parent = chain.parents
    for k in range(n):
        v_prev = ca.SX.zeros(6, 1) if parent[k] < 0 else v[parent[k]]
        vJ = S[k] * qd[k]
        vk = X[k].motion(v_prev) + vJ
        v.append(vk)
        c.append(_crm(vk, vJ))
        Ik = _spatial_inertia(chain.joints[k])
        IA.append(Ik)
        pA.append(_crf(vk, ca.mtimes(Ik, vk)))
    U = [ca.SX.zeros(6, 1)] * n  # filled from the tip down
    d = [ca.SX(0)] * n
    u = [ca.SX(0)] * n
    for k in reversed(range(n)):
        U[k] = ca.mtimes(IA[k], S[k])
        d[k] = ca.dot(S[k], U[k])
        u[k] = tau[k] - ca.dot(S[k], pA[k])
        if parent[k] >= 0:
            # U / D, not U · (1/D): CasADi then cancels U_j / D where U_j is D (Ia S = 0 exactly), which saves
            # more than the divisions cost (nlink 8: 693 instructions, 20 divisions; 856 with reciprocals, 7)
            Ud = U[k] / d[k]
            Ia = _symmetric(partial(_downdate, IA[k], U[k], Ud))  # IA − U Uᵀ / D, one triangle
            pa = pA[k] + ca.mtimes(Ia, c[k]) + Ud * u[k]
            IA[parent[k]] = IA[parent[k]] + X[k].inertia_to_parent(Ia)
            pA[parent[k]] = pA[parent[k]] + X[k].force_to_parent(pa)
    a_base = ca.vertcat(ca.SX.zeros(3, 1), -chain.gravity)
    acc: list[ca.SX] = []
    qdd = [ca.SX(0)] * n
    for k in range(n):
        a_k = X[k].motion(a_base if parent[k] < 0 else acc[parent[k]]) + c[k]
        qdd[k] = (u[k] - ca.dot(U[k], a_k)) / d[k]
        acc.append(a_k + S[k] * qdd[k])
    return ca.vertcat(*qdd)


def _downdate(I: ca.SX, U: ca.SX, Ud: ca.SX, i: int, j: int) -> ca.SX:
    """Entry (i, j) of I − U Udᵀ."""
    return I[i, j] - U[i] * Ud[j]


def _symmetric(entry: Callable[[int, int], ca.SX], size: int = 6) -> ca.SX:
    """The symmetric (size, size) matrix whose upper triangle is ``entry(i, j)``, i <= j, formed once each
    (the lower triangle refers to the same expressions: CasADi's CSE does not see that a·b is b·a)."""
    M = ca.SX(size, size)
    for i in range(size):
        for j in range(i, size):
            M[i, j] = entry(i, j)
            M[j, i] = M[i, j]
    return M


def _congruence(X: ca.SX, I: ca.SX) -> ca.SX:
    """Xᵀ I X (6, 6) of a symmetric I: the upper triangle only, mirrored."""
    T = ca.mtimes(I, X)
    return _symmetric(lambda i, j: ca.dot(X[:, i], T[:, j]))


def _crm(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial cross product v × m of motion vectors, (6, 1)."""
    w, lin = v[:3], v[3:]
    mw, ml = m[:3], m[3:]
    return ca.vertcat(ca.cross(w, mw), ca.cross(w, ml) + ca.cross(lin, mw))


def _crf(v: ca.SX, f: ca.SX) -> ca.SX:
    """Spatial cross product v ×* f of a motion and a force vector, (6, 1)."""
    w, lin = v[:3], v[3:]
    fn, ff = f[:3], f[3:]
    return ca.vertcat(ca.cross(w, fn) + ca.cross(lin, ff), ca.cross(w, ff))


def ldl_solve(H: ca.SX, b: ca.SX) -> ca.SX:
    """x with H x = b for symmetric positive definite H (n, n), b (n, 1): H = L D Lᵀ without pivoting
    (none is needed on a positive definite matrix: the factorization is backward stable, unlike the
    unpivoted QR that ``ca.solve`` traces), then two triangular solves.

    Written out rather than ``ca.ldl``/``ca.ldl_solve`` because those divide by D in every entry
    (n(n+1)/2 divisions traced for a dense H); here each 1/d_j is formed once, n divisions in all,
    which matters on a Cortex-M4F where a division costs 14 cycles and a multiplication one.
    """
    return ldl_substitute(*ldl_factor(H), b)


@dataclass(frozen=True)
class Pivot:
    """One pivot D_j of an LDLᵀ as the back substitution applies it: z · value when ``reciprocal`` (value is
    1/D_j, formed once and shared), else z / value (value is D_j: one division where 1/D_j has no other use)."""

    value: ca.SX
    reciprocal: bool

    def apply(self, z: ca.SX) -> ca.SX:
        return times_reciprocal(z, self.value) if self.reciprocal else z / self.value


def ldl_factor(H: ca.SX) -> tuple[list[list[ca.SX]], list[Pivot]]:
    """H = L D Lᵀ of a symmetric positive definite H (n, n), no pivoting: (L, pivots), L[i][j] for i > j the
    strictly lower entries (the rest unused), each pivot's reciprocal formed once (the factorization uses it too)."""
    n = H.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    d: list[ca.SX] = []
    inv_d: list[ca.SX] = []
    for j in range(n):
        dj = H[j, j] - sum((L[j][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))
        d.append(dj)
        inv_d.append(1 / dj)
        for i in range(j + 1, n):
            L[i][j] = times_reciprocal(H[i, j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0)), inv_d[j])
    return L, [Pivot(v, reciprocal=True) for v in inv_d]


def ldl_substitute(L: list[list[ca.SX]], pivots: list[Pivot], b: ca.SX) -> ca.SX:
    """x with L D Lᵀ x = b (n, 1), from :func:`ldl_factor`'s (L, pivots): L z = b, then Lᵀ x = D⁻¹ z."""
    n = len(pivots)
    z: list[ca.SX] = []
    for i in range(n):  # L z = b
        z.append(b[i] - sum((L[i][k] * z[k] for k in range(i)), ca.SX(0)))
    x: list[ca.SX] = [ca.SX(0)] * n
    for i in reversed(range(n)):  # Lᵀ x = D⁻¹ z
        x[i] = pivots[i].apply(z[i]) - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*x)


def ldl_solve_tip_first(H: ca.SX, b: ca.SX) -> ca.SX:
    """:func:`ldl_solve` on the joints in reverse order (P H Pᵀ, P the reversal): the factorization pivots on
    the chain's tip first, as Featherstone's LTDL does. Equally backward stable on a positive definite H, and
    cheaper where the tip's entries are simpler: a planar chain's last diagonal entry I_n + m_n c_n² is a
    constant, so its pivot's reciprocal folds into a number (the Pendubot: one division instead of three)."""
    n = H.shape[0]
    order = list(reversed(range(n)))
    x = ldl_solve(H[order, order], b[order])
    return x[order]


def ldl_substitute_tip_first(L: list[list[ca.SX]], pivots: list[Pivot], b: ca.SX) -> ca.SX:
    """x with H x = b (n, 1) from the factors (L, pivots) of P H Pᵀ, P the joint order reversed (the factors
    :func:`ldl_solve_tip_first` forms, here given: ``derive.codegen.expanded`` forms them exactly)."""
    order = list(reversed(range(len(pivots))))
    return ldl_substitute(L, pivots, b[order])[order]
