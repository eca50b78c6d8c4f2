"""The chain reference's Newton–Euler one state at a time, in Python floats, for sequential closed loops.

:class:`~underact.verify.reference.dynamics.ChainReference` runs the recursive Newton–Euler algorithm on
batches of states with NumPy; a closed loop integrates one state at a time, where each of its hundred-odd
array operations per joint costs its call overhead, not its arithmetic (about 1 ms per forward dynamics of a
two-link chain). :class:`ScalarChain` is the same algorithm on the same numbers — the joints' fixed rotations,
offsets, axes, masses, COMs, inertias, the gravity trick, trees, prismatic and mimic joints — written for one
state in floats: the rotations and joint offsets of a configuration are computed once and shared by the n + 1
passes that give H (q'' = e_j, no gravity, no velocity) and the bias (q', gravity). The tests check it against
the batched reference to rounding on every kind of chain.

Vectors are 3-tuples of floats, rotations 3-tuples of rows; the frames and conventions are the batched
reference's (link frames, R the parent-to-child rotation: v_child = Rᵀ v_parent).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from underact.derive.spec import JointType
from underact.verify.reference.dynamics import ChainReference

Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]
ZERO: Vec = (0.0, 0.0, 0.0)


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(s: float, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def _mv(R: Mat, v: Vec) -> Vec:
    """R v."""
    return (
        R[0][0] * v[0] + R[0][1] * v[1] + R[0][2] * v[2],
        R[1][0] * v[0] + R[1][1] * v[1] + R[1][2] * v[2],
        R[2][0] * v[0] + R[2][1] * v[1] + R[2][2] * v[2],
    )


def _mtv(R: Mat, v: Vec) -> Vec:
    """Rᵀ v."""
    return (
        R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2],
        R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2],
        R[0][2] * v[0] + R[1][2] * v[1] + R[2][2] * v[2],
    )


def _mm(A: Mat, B: Mat) -> Mat:
    cols = tuple(zip(*B))
    return tuple(tuple(sum(a * b for a, b in zip(row, col)) for col in cols) for row in A)  # type: ignore[return-value]


def _vec(a: np.ndarray) -> Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


def _mat(a: np.ndarray) -> Mat:
    return (_vec(a[0]), _vec(a[1]), _vec(a[2]))


@dataclass(frozen=True)
class _Joint:
    revolute: bool
    parent: int
    axis: Vec
    xyz: Vec
    R0: Mat
    mass: float
    com: Vec
    inertia: Mat
    K: Mat  # the axis's cross-product matrix, for Rodrigues' rotation I + sin θ K + (1 − cos θ) K²
    KK: Mat


class ScalarChain:
    """Forward dynamics of ``ref`` (a float ChainReference) for one state: q, q' (n,), u (m,) -> q'' (n,)."""

    def __init__(self, ref: ChainReference) -> None:
        self.n = ref.n
        self.joints: list[_Joint] = []
        for k, parent in enumerate(ref.parent):
            z = ref.axes[k]
            K = np.array([[0.0, -z[2], z[1]], [z[2], 0.0, -z[0]], [-z[1], z[0], 0.0]], float)
            revolute = ref.types[k] is JointType.REVOLUTE
            R0, inertia = _mat(np.asarray(ref.R0[k], float)), _mat(np.asarray(ref.inertia[k], float))
            frame = (_vec(z), _vec(ref.xyz[k]), R0)
            body = (float(ref.mass[k]), _vec(ref.com[k]), inertia)
            self.joints.append(_Joint(revolute, parent, *frame, *body, _mat(K), _mat(K @ K)))
        self.gravity = _vec(ref.gravity)
        self.viscous = [float(v) for v in ref.viscous]
        self.coulomb = [float(v) for v in ref.coulomb]
        self.actuated = list(ref.actuated)
        if ref.coupling is None:
            self.coordinate = list(range(len(self.joints)))
            self.multiplier = [1.0] * len(self.joints)
            self.offset = [0.0] * len(self.joints)
        else:
            coordinate, multiplier, offset = ref.coupling
            self.coordinate = list(coordinate)
            self.multiplier = [float(v) for v in multiplier]
            self.offset = [float(v) for v in offset]

    def _frames(self, q: Sequence[float]) -> list[tuple[Mat, Vec]]:
        """Each joint's (R, p): its rotation from the parent's frame and its origin in the parent's frame."""
        out = []
        for k, j in enumerate(self.joints):
            value = self.multiplier[k] * q[self.coordinate[k]] + self.offset[k]
            if j.revolute:
                s, c = math.sin(value), 1.0 - math.cos(value)
                rot = tuple(
                    tuple((1.0 if a == b else 0.0) + s * j.K[a][b] + c * j.KK[a][b] for b in range(3)) for a in range(3)
                )
                out.append((_mm(j.R0, rot), j.xyz))  # type: ignore[arg-type]
            else:
                out.append((j.R0, _add(j.xyz, _mv(j.R0, _scale(value, j.axis)))))
        return out

    def _pass(
        self, frames: list[tuple[Mat, Vec]], qd: Sequence[float], qdd: Sequence[float], gravity: bool
    ) -> list[float]:
        """τ (n,) of one Newton–Euler pass at the configuration of ``frames`` (coordinates' rates q', q'')."""
        joints = self.joints
        motion: list[tuple[Vec, Vec, Vec]] = []
        forces: list[Vec] = []
        moments: list[Vec] = []
        base = (ZERO, ZERO, _scale(-1.0, self.gravity) if gravity else ZERO)
        for k, j in enumerate(joints):
            w, dw, a = base if j.parent < 0 else motion[j.parent]
            R, p = frames[k]
            rate = self.multiplier[k] * qd[self.coordinate[k]]
            accel = self.multiplier[k] * qdd[self.coordinate[k]]
            a_origin = _add(_add(a, _cross(dw, p)), _cross(w, _cross(w, p)))
            w_in = _mtv(R, w)
            zq = _scale(rate, j.axis)
            if j.revolute:
                w = _add(w_in, zq)
                dw = _add(_add(_mtv(R, dw), _scale(accel, j.axis)), _cross(w_in, zq))
                a = _mtv(R, a_origin)
            else:
                w = w_in
                dw = _mtv(R, dw)
                a = _add(_add(_mtv(R, a_origin), _scale(accel, j.axis)), _scale(2.0, _cross(w, zq)))
            motion.append((w, dw, a))
            c = j.com
            ac = _add(_add(a, _cross(dw, c)), _cross(w, _cross(w, c)))
            F = _scale(j.mass, ac)
            Iw = _mv(j.inertia, w)
            N = _add(_mv(j.inertia, dw), _cross(w, Iw))
            forces.append(F)
            moments.append(_add(N, _cross(c, F)))
        tau = [0.0] * self.n
        for k in reversed(range(len(joints))):
            j = joints[k]
            f, m = forces[k], moments[k]
            s = m if j.revolute else f  # the moment about the axis, or the force along it
            tau[self.coordinate[k]] += self.multiplier[k] * (s[0] * j.axis[0] + s[1] * j.axis[1] + s[2] * j.axis[2])
            if j.parent >= 0:
                R, p = frames[k]
                fc = _mv(R, f)
                forces[j.parent] = _add(forces[j.parent], fc)
                moments[j.parent] = _add(_add(moments[j.parent], _mv(R, m)), _cross(p, fc))
        return tau

    def forward_dynamics(self, q: Sequence[float], qd: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """q'' = H⁻¹ (B u − C q' − G − F(q')), shape (n,)."""
        n = self.n
        frames = self._frames(q)
        zeros = [0.0] * n
        H = np.empty((n, n))
        for col in range(n):
            unit = [1.0 if i == col else 0.0 for i in range(n)]
            H[:, col] = self._pass(frames, zeros, unit, False)
        rhs = np.array(self._pass(frames, qd, zeros, True))
        for i in range(n):
            rhs[i] = -rhs[i] - self.viscous[i] * qd[i] - self.coulomb[i] * float(np.sign(qd[i]))
        for col, i in enumerate(self.actuated):
            rhs[i] += u[col]
        return np.linalg.solve(H, rhs)

    def rk4_step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """x_next = RK4(x, u, dt) with u held; x (2n,), u (m,)."""
        n = self.n
        uu = [float(v) for v in u]

        def f(y: np.ndarray) -> np.ndarray:
            return np.concatenate([y[n:], self.forward_dynamics(y[:n].tolist(), y[n:].tolist(), uu)])

        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
