"""Independent numpy reference for validating generated code.

Nothing here evaluates ``derive``'s expressions. Chains are computed from the model *spec*
(axes, origins, masses, COMs, inertias) by recursive Newton–Euler (RNEA) and the
composite-rigid-body view H(:, j) = RNEA(q, 0, e_j) − G; the Christoffel C comes from
complex-step derivatives of that H (exact to rounding). Energy models use the paper's
closed forms ((4.2) for the Furuta pendulum). Controllers are re-implemented from the
paper's equations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Union

import mpmath as mp
import numpy as np
import sympy as sp

from underact.derive.errors import ReferenceUnavailable
from underact.derive.model import Model
from underact.derive.numeric import Vector
from underact.derive.profile import DynamicsReference
from underact.derive.resolve import Resolved, exact
from underact.derive.rotation import exact_rotation
from underact.derive.spec import JointType
from underact.verify.reference.linalg import solve

DIGITS = 50  # the digits a parameter is written with before it is rounded to the reference's type


def scalar(value: float, dtype: type = np.float64) -> np.floating:
    """The exact rational a parameter's decimal denotes (0.1 -> 1/10), rounded once to ``dtype``."""
    return dtype(str(sp.Float(exact(value), DIGITS)))  # type: ignore[no-any-return]


def _num(e: object, values: Mapping[object, float], dtype: type = np.float64) -> np.floating:
    """An expression of the parameters at ``values``, rounded once to ``dtype`` (mpmath.mpf: at mpmath's precision,
    for a reference of 40 digits)."""
    expr = sp.sympify(e).xreplace({k: exact(v) for k, v in values.items()})
    return dtype(str(sp.Float(expr.evalf(DIGITS), DIGITS)))  # type: ignore[no-any-return]


def _sin(a: np.ndarray) -> np.ndarray:
    """sin elementwise, for float, complex or mpmath (object) arrays."""
    return np.frompyfunc(mp.sin, 1, 1)(a) if np.asarray(a).dtype == object else np.sin(a)


def _cos(a: np.ndarray) -> np.ndarray:
    return np.frompyfunc(mp.cos, 1, 1)(a) if np.asarray(a).dtype == object else np.cos(a)


def _origin_rotation(rpy: object, values: Mapping[object, float], dtype: type) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) of a joint origin, in ``dtype``.

    The angles mean what the model file means by them (underact.derive.rotation): a decimal that
    is the double nearest k·π/12 is that angle (1.5707963267948966 is π/2), any other decimal is
    itself (to 1e-19 rad). The rotation's entries are evaluated here, not taken from derived
    expressions.
    """
    R, _ = exact_rotation(sp.Matrix(rpy))
    return np.array([[_num(R[a, b], values, dtype) for b in range(3)] for a in range(3)], dtype)


@dataclass
class ChainReference:
    """RNEA on the spec of a chain, at one parameter set. All arrays float or complex."""

    types: list[JointType]
    axes: list[np.ndarray]
    xyz: list[np.ndarray]
    R0: list[np.ndarray]
    mass: list[float]
    com: list[np.ndarray]
    inertia: list[np.ndarray]
    gravity: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    actuated: list[int]
    parents: list[int] | None = None  # λ(k), −1 for the base; None: a serial chain (k − 1)
    # joint k sits at multiplier[k]·q[coordinate[k]] + offset[k] (a mimic joint); None: joint k is coordinate k
    coupling: tuple[list[int], np.ndarray, np.ndarray] | None = None

    @staticmethod
    def from_resolved(res: Resolved, values: Mapping[object, float], dtype: type = np.float64) -> ChainReference:
        """The chain of a resolved spec at ``values``, every number rounded once to ``dtype``
        (np.longdouble: a reference whose own rounding is negligible beside a double kernel's)."""
        if res.kind != "chain":
            raise ReferenceUnavailable(f"model {res.name}: recursive Newton–Euler needs a chain")
        J = res.joints

        def vec(items: object) -> np.ndarray:
            return np.array([_num(a, values, dtype) for a in items], dtype)  # type: ignore[attr-defined]

        axes = [vec(j.axis) for j in J]
        return ChainReference(
            types=[j.type for j in J],
            axes=[a / (mp.sqrt(np.sum(a * a)) if a.dtype == object else np.sqrt(np.sum(a * a))) for a in axes],
            xyz=[vec(j.xyz) for j in J],
            R0=[_origin_rotation(j.rpy, values, dtype) for j in J],
            mass=[_num(j.mass, values, dtype) for j in J],  # type: ignore[misc]
            com=[vec(j.com) for j in J],
            inertia=[
                np.array([[_num(j.inertia[a, b], values, dtype) for b in range(3)] for a in range(3)], dtype) for j in J
            ],
            gravity=vec(res.gravity),
            viscous=vec(res.viscous),
            coulomb=vec(res.coulomb),
            actuated=list(res.actuated),
            parents=[j.parent for j in J],
            coupling=(
                ([j.coordinate for j in J], vec([j.multiplier for j in J]), vec([j.offset for j in J]))
                if res.has_mimic
                else None
            ),
        )

    @property
    def n(self) -> int:
        """The number of coordinates (the joints' less their mimic joints)."""
        return len(self.viscous)

    @property
    def parent(self) -> list[int]:
        return list(range(-1, len(self.types) - 1)) if self.parents is None else list(self.parents)

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: bool | np.ndarray = True) -> np.ndarray:
        """τ = H q'' + C q' + G (no friction) by Newton–Euler in each link frame.

        q, qd, qdd: shape (n,) or (N, n) (a batch); complex q is allowed (complex step).
        gravity: with G or not, for the whole batch or per state (a boolean array (N,)).
        """
        single = np.ndim(q) == 1
        q, qd, qdd = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)
        if self.coupling is not None:  # coordinates -> joints; the joints' forces are projected back below
            q, qd, qdd = self._joint_values(q, True), self._joint_values(qd, False), self._joint_values(qdd, False)
        N, n = q.shape
        dtype = np.result_type(q, qd, qdd, float)
        mv = lambda R, v: (R @ v[..., None])[..., 0]  # noqa: E731  (batched R v; matmul is much faster than einsum here)
        mtv = lambda R, v: (np.swapaxes(R, -1, -2) @ v[..., None])[..., 0]  # noqa: E731
        base = (
            np.zeros((N, 3), dtype),
            np.zeros((N, 3), dtype),
            # base acceleration: the gravity trick, on the states that have gravity
            (-(np.asarray(gravity, bool).reshape(-1, 1) * self.gravity[None, :]) * np.ones((N, 1))).astype(dtype),
        )
        parent = self.parent
        Rs, ps, f_list, n_list = [], [], [], []
        motion: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for k in range(n):
            w, dw, a = base if parent[k] < 0 else motion[parent[k]]
            Rf = np.broadcast_to(self.R0[k], (N, 3, 3))
            z = self.axes[k]
            if self.types[k] is JointType.REVOLUTE:
                R = Rf @ _axis_rot_batch(z, q[:, k])
                d = np.zeros((N, 3), dtype)
            else:
                R = Rf.astype(dtype)
                d = z[None, :] * q[:, k : k + 1]
            p = self.xyz[k][None, :] + mv(Rf, d)
            a_origin = a + _cross(dw, p) + _cross(w, _cross(w, p))
            w_in = mtv(R, w)
            if self.types[k] is JointType.REVOLUTE:
                w = w_in + z[None, :] * qd[:, k : k + 1]
                dw = mtv(R, dw) + z[None, :] * qdd[:, k : k + 1] + _cross(w_in, z[None, :] * qd[:, k : k + 1])
                a = mtv(R, a_origin)
            else:
                w = w_in
                dw = mtv(R, dw)
                a = mtv(R, a_origin) + z[None, :] * qdd[:, k : k + 1] + 2 * _cross(w, z[None, :] * qd[:, k : k + 1])
            motion.append((w, dw, a))
            c = self.com[k][None, :]
            ac = a + _cross(dw, c) + _cross(w, _cross(w, c))
            F = self.mass[k] * ac
            I = self.inertia[k]
            Nn = dw @ I.T + _cross(w, w @ I.T)
            Rs.append(R)
            ps.append(p)
            f_list.append(F)
            n_list.append(Nn + _cross(c, F))
        tau = np.zeros((N, n), dtype)
        for k in reversed(range(n)):  # children (k > λ(k)) pass their totals on before their parent is read
            f_tot, n_tot = f_list[k], n_list[k]
            tau[:, k] = (n_tot if self.types[k] is JointType.REVOLUTE else f_tot) @ self.axes[k]
            if parent[k] >= 0:
                fc = mv(Rs[k], f_tot)
                f_list[parent[k]] = f_list[parent[k]] + fc
                n_list[parent[k]] = n_list[parent[k]] + mv(Rs[k], n_tot) + _cross(ps[k], fc)
        if self.coupling is not None:
            coordinate, multiplier, _ = self.coupling
            out = np.zeros((N, max(coordinate) + 1), dtype)
            for k, ci in enumerate(coordinate):
                out[:, ci] += multiplier[k] * tau[:, k]
            tau = out
        return tau[0] if single else tau

    def _joint_values(self, x: np.ndarray, position: bool) -> np.ndarray:
        """Each joint's position (k·x + o) or rate (k·x), shape (N, joints), from coordinate values x (N, n)."""
        assert self.coupling is not None
        coordinate, multiplier, offset = self.coupling
        out = x[:, coordinate] * multiplier[None, :]
        return out + offset[None, :] if position else out

    def gravity_vector(self, q: np.ndarray) -> np.ndarray:
        q2 = np.atleast_2d(q)
        z = np.zeros(q2.shape)
        out = self.rnea(q2, z, z, True)
        return out if np.ndim(q) > 1 else out.reshape(-1)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """H(q), shape (n, n) or (N, n, n): column j is RNEA(q, 0, e_j) without gravity."""
        q2 = np.atleast_2d(q)
        N, n = q2.shape
        # one batch of N·n calls: state s·n + j has q'' = e_j
        qs = np.repeat(q2, n, axis=0)
        unit = np.tile(np.eye(n), (N, 1))
        cols = self.rnea(qs, np.zeros_like(unit), unit, gravity=False).reshape(N, n, n)  # (N, j, i)
        H = np.swapaxes(cols, 1, 2)
        return H if np.ndim(q) > 1 else H[0]

    def mass_matrix_and_bias(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H(q), RNEA(q, q', 0)) of a batch (N, n) in one Newton–Euler call of N·(n + 1) states: for the
        sequential loops of a simulation, where each call's overhead, not its arithmetic, is the cost."""
        q2, qd2 = np.atleast_2d(q), np.atleast_2d(qd)
        N, n = q2.shape
        qs = np.repeat(q2, n + 1, axis=0)
        vel = np.zeros_like(qs, dtype=np.result_type(qs, qd2))
        acc = np.zeros_like(vel)
        last = np.arange(N) * (n + 1) + n  # state s·(n + 1) + j: q'' = e_j (j < n), then (q', 0) with gravity
        rows = np.setdiff1d(np.arange(N * (n + 1)), last)
        acc[rows, np.tile(np.arange(n), N)] = 1.0
        vel[last] = qd2
        gravity = np.zeros(N * (n + 1), bool)
        gravity[last] = True
        out = self.rnea(qs, vel, acc, gravity)
        H = np.swapaxes(out[rows].reshape(N, n, n), 1, 2)
        return H, out[last]

    def mass_matrix_derivatives(self, q: np.ndarray) -> np.ndarray:
        """∂H_ij/∂q_k by complex steps (exact to rounding): shape (N, k, i, j) for q of shape (N, n) or (n,)."""
        q2 = np.atleast_2d(q)
        n = q2.shape[1]
        h = 1e-30
        columns = []
        for k in range(n):
            qc = q2.astype(np.result_type(q2.dtype, np.complex64))  # complex of the same precision
            qc[:, k] += 1j * h
            columns.append(self.mass_matrix(qc).imag.reshape(q2.shape[0], n, n) / h)
        return np.stack(columns, axis=1)

    def coriolis_parts(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Ḣ, A), each (N, n, n): Ḣ = Σ_k ∂_k H q'_k and A = ∂(H q')/∂q (q' held), by complex steps (exact to
        rounding): one step of H along q' and one of H q' = RNEA(q, 0, q') per coordinate, 2n Newton–Euler
        passes per state where the n derivatives of H take n². The Christoffel C is ½ (Ḣ + A − Aᵀ)."""
        q2, qd2 = np.atleast_2d(q), np.atleast_2d(qd)
        N, n = q2.shape
        h = 1e-30
        cplx = np.result_type(q2.dtype, np.complex64)
        Hdot = self.mass_matrix(q2.astype(cplx) + 1j * h * qd2).imag.reshape(N, n, n) / h
        qs = np.repeat(q2, n, axis=0).astype(cplx)  # state s·n + k steps coordinate k
        qs[np.arange(N * n), np.tile(np.arange(n), N)] += 1j * h
        vel = np.repeat(qd2, n, axis=0)
        Hqd = self.rnea(qs, np.zeros_like(vel), vel, gravity=False).imag / h  # (N·n, i): ∂_k (H q')_i
        A = np.swapaxes(Hqd.reshape(N, n, n), 1, 2)  # (N, i, k)
        return Hdot, A

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The Christoffel C = ½ (Ḣ + A − Aᵀ) from :meth:`coriolis_parts`: exact to rounding. Batched like H."""
        Hdot, A = self.coriolis_parts(q, qd)
        C = 0.5 * (Hdot + A - np.swapaxes(A, 1, 2))
        return C if np.ndim(q) > 1 else C[0]

    def friction(self, qd: np.ndarray) -> np.ndarray:
        return self.viscous * qd + self.coulomb * np.sign(qd)

    def com_positions(self, q: np.ndarray) -> list[np.ndarray]:
        """World positions of the link COMs by forward kinematics: n arrays of shape (N, 3)."""
        q2 = np.atleast_2d(q)
        if self.coupling is not None:
            q2 = self._joint_values(q2, True)
        N = q2.shape[0]
        parent = self.parent
        frames: list[tuple[np.ndarray, np.ndarray]] = []
        out = []
        for k in range(len(self.types)):
            R, p = (np.tile(np.eye(3), (N, 1, 1)), np.zeros((N, 3))) if parent[k] < 0 else frames[parent[k]]
            p = p + np.einsum("nij,j->ni", R, self.xyz[k])
            R = R @ self.R0[k]
            if self.types[k] is JointType.REVOLUTE:
                R = np.einsum("nij,njk->nik", R, _axis_rot_batch(self.axes[k], q2[:, k]))
            else:
                p = p + np.einsum("nij,nj->ni", R, self.axes[k][None, :] * q2[:, k : k + 1])
            frames.append((R, p))
            out.append(p + np.einsum("nij,j->ni", R, self.com[k]))
        return out

    def potential(self, q: np.ndarray) -> np.ndarray:
        """V = −Σ m gᵀ r_com; shape () or (N,)."""
        V = -sum(m * (r @ self.gravity) for m, r in zip(self.mass, self.com_positions(q)))
        return V if np.ndim(q) > 1 else V[0]

    def potential_terms(self, q: np.ndarray) -> np.ndarray:
        """Σ_k |m_k gᵀ r_k| (componentwise): the magnitude scale of V's terms, for forward-error scales."""
        return sum(m * np.abs(r * self.gravity).sum(axis=1) for m, r in zip(self.mass, self.com_positions(q)))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (length 3), broadcast: np.cross's result without its per-call axis
    bookkeeping, which dominated the reference's time on the small batches of a simulation loop."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.result_type(a, b))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _axis_rot_batch(u: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Rotations by angles a (N,) about the unit axis u: shape (N, 3, 3)."""
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    s, c = _sin(a)[:, None, None], _cos(a)[:, None, None]
    return np.eye(3)[None] + s * K[None] + (1 - c) * (K @ K)[None]


class ClosedFormFuruta:
    """The paper's (4.2) with one pendulum mass (README, paper errata 6 and 7). Batched: q of shape (n,) or (N, n)."""

    def __init__(self, values: Mapping[str, float | np.floating]) -> None:
        self.v = dict(values)
        self.n = 2
        self.actuated = [0]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        I0, L0, m, l1, J1 = (self.v[k] for k in ("I0", "L0", "m2", "l1", "J1"))
        t2 = np.asarray(q)[..., 1]
        s, c = np.sin(t2), np.cos(t2)
        H = np.stack(
            [
                np.stack([I0 + m * (L0**2 + l1**2 * s**2), m * L0 * l1 * c], -1),
                np.stack([m * L0 * l1 * c, J1 + m * l1**2 + 0 * c], -1),
            ],
            -2,
        )
        return H

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        L0, m, l1 = (self.v[k] for k in ("L0", "m2", "l1"))
        t2 = np.asarray(q)[..., 1]
        w1, w2 = np.asarray(qd)[..., 0], np.asarray(qd)[..., 1]
        s, s2 = np.sin(t2), np.sin(2 * t2)
        return np.stack(
            [
                np.stack([0.5 * m * l1**2 * w2 * s2, -m * l1 * L0 * w2 * s + 0.5 * m * l1**2 * w1 * s2], -1),
                np.stack([-0.5 * m * l1**2 * w1 * s2, 0 * s], -1),
            ],
            -2,
        )

    def gravity_vector(self, q: np.ndarray) -> np.ndarray:
        t2 = np.asarray(q)[..., 1]
        return np.stack([0 * t2, -self.v["m2"] * self.v["l1"] * self.v["g"] * np.sin(t2)], -1)

    def potential(self, q: np.ndarray) -> np.ndarray:
        return self.v["m2"] * self.v["g"] * self.v["l1"] * np.cos(np.asarray(q)[..., 1])

    def potential_terms(self, q: np.ndarray) -> np.ndarray:
        return np.abs(self.potential(q))

    def friction(self, qd: np.ndarray) -> np.ndarray:
        return np.zeros_like(np.asarray(qd, float))

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: bool = True) -> np.ndarray:
        H, C = self.mass_matrix(q), self.coriolis_matrix(q, qd)
        out = np.einsum("...ij,...j->...i", H, qdd) + np.einsum("...ij,...j->...i", C, qd)
        return out + self.gravity_vector(q) if gravity else out


class ClosedFormPendubot:
    """The paper's (3.6)/(3.8) (horizontal: no parameter g) or the same links under gravity g along −y.

    Scalar and fast: for long closed-loop comparisons. θ2 relative to θ1, angles from the x axis.
    """

    def __init__(self, values: Mapping[str, float]) -> None:
        v = values
        self.a1 = v["m1"] * v["c1"] ** 2 + v["m2"] * v["l1"] ** 2 + v["m2"] * v["c2"] ** 2 + v["J1"] + v["J2"]
        self.a2 = v["m2"] * v["c2"] ** 2 + v["J2"]
        self.h = v["m2"] * v["l1"] * v["c2"]
        g = v.get("g", 0.0)  # the horizontal Pendubot has no g
        self.g1 = (v["m1"] * v["c1"] + v["m2"] * v["l1"]) * g
        self.g2 = v["m2"] * v["c2"] * g

    def xdot(self, x: Vector, u: float) -> list[float]:
        t1, t2, w1, w2 = x
        c2, s2 = math.cos(t2), math.sin(t2)
        m11 = self.a1 + 2 * self.h * c2
        m12 = self.a2 + self.h * c2
        m22 = self.a2
        n1 = -self.h * s2 * (2 * w1 * w2 + w2 * w2) + self.g1 * math.cos(t1) + self.g2 * math.cos(t1 + t2)
        n2 = self.h * s2 * w1 * w1 + self.g2 * math.cos(t1 + t2)
        det = m11 * m22 - m12 * m12
        r1, r2 = u - n1, -n2
        return [w1, w2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det]

    def rk4_step(self, x: Vector, u: float, dt: float) -> list[float]:
        k1 = self.xdot(x, u)
        k2 = self.xdot([a + dt / 2 * b for a, b in zip(x, k1)], u)
        k3 = self.xdot([a + dt / 2 * b for a, b in zip(x, k2)], u)
        k4 = self.xdot([a + dt * b for a, b in zip(x, k3)], u)
        return [a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]


DynamicsModel = Union["ChainReference", "ClosedFormFuruta"]


def reference_for(model: Model, parameter_set: str | None = None, dtype: type = np.float64) -> DynamicsModel:
    """The independent reference the model's profile names, at its active (or the given) parameter set.

    dtype: the precision it computes in; np.longdouble (x86-64: 64-bit mantissa) for judging
    double kernels, so that its own rounding does not count against them.
    """
    reference = model.profile.reference
    build = DYNAMICS_REFERENCES.get(reference)
    if build is None:
        raise ReferenceUnavailable(
            f"model {model.name}: no independent reference for its dynamics (profile reference {reference.value}); "
            "an energy model's generated C cannot be judged against RNEA — give the model as a chain of joints and "
            "links"
        )
    floats = {str(k): v for k, v in model.parameter_values(parameter_set).items()}
    return build(model, floats, dtype)


def _rnea(model: Model, floats: dict[str, float], dtype: type) -> DynamicsModel:
    res = model.source
    if not isinstance(res, Resolved) or res.kind != "chain":
        raise ReferenceUnavailable(f"model {model.name}: recursive Newton–Euler needs the spec of a chain")
    return ChainReference.from_resolved(res, {sp.Symbol(k): v for k, v in floats.items()}, dtype)


def _furuta_paper(model: Model, floats: dict[str, float], dtype: type) -> DynamicsModel:
    return ClosedFormFuruta({k: scalar(v, dtype) for k, v in floats.items()})


DYNAMICS_REFERENCES: dict[DynamicsReference, Callable[[Model, dict[str, float], type], DynamicsModel]] = {
    DynamicsReference.RNEA: _rnea,
    DynamicsReference.FURUTA_PAPER: _furuta_paper,
}
"""The code of each reference a profile can name for judging the generated dynamics (NONE: none)."""


def _pendubot_loop(model: Model, dt: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    fast = ClosedFormPendubot({str(k): v for k, v in model.parameter_values().items()})
    return lambda x, u: np.array(fast.rk4_step(x, float(u[0]), dt))


LOOP_REFERENCES: dict[DynamicsReference, Callable[[Model, float], Callable[[np.ndarray, np.ndarray], np.ndarray]]] = {
    DynamicsReference.PENDUBOT_PAPER: _pendubot_loop,
}
"""Scalar references a profile can name for long closed loops (others: :func:`reference_for`'s, batched)."""


def loop_step(model: Model, dt: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """x_next = RK4(x, u, dt) on the profile's closed-loop reference; x (2n,), u (m,)."""
    fast = LOOP_REFERENCES.get(model.profile.closed_loop_reference)
    if fast is not None:
        return fast(model, dt)
    ref = reference_for(model)
    if isinstance(ref, ChainReference):  # one state at a time: the same Newton–Euler in floats, not arrays
        from underact.verify.reference.scalar_chain import ScalarChain

        chain = ScalarChain(ref)
        return lambda x, u: chain.rk4_step(np.asarray(x, float), np.asarray(u, float), dt)
    R = ReferenceDynamics(ref)
    return lambda x, u: R.rk4_step(x, np.asarray(u, float), dt)


class ReferenceDynamics:
    """Forward/inverse dynamics, energy and RK4 on a reference; arrays (n,) or batches (N, n)."""

    def __init__(self, ref: DynamicsModel) -> None:
        self.ref = ref
        n = ref.n
        self.B = np.zeros((n, len(ref.actuated)))
        for col, i in enumerate(ref.actuated):
            self.B[i, col] = 1.0

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return self.ref.rnea(q, qd, np.zeros_like(q)) + self.ref.friction(qd)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        if isinstance(self.ref, ChainReference):  # H and the bias in one Newton–Euler call
            H, bias = self.ref.mass_matrix_and_bias(q, qd)
            rhs = np.einsum("ij,...j->...i", self.B, u) - bias - self.ref.friction(qd)
            out = solve(H, rhs)
            return out if np.ndim(q) > 1 else out.reshape(-1)
        rhs = np.einsum("ij,...j->...i", self.B, u) - self.bias(q, qd)
        return solve(self.ref.mass_matrix(q), rhs)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self.ref.rnea(q, qd, qdd) + self.ref.friction(qd)

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        H = self.ref.mass_matrix(q)
        return 0.5 * np.einsum("...i,...ij,...j->...", qd, H, qd) + self.ref.potential(q)

    def rk4_step(self, x: np.ndarray, u: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
        n = self.ref.n
        dt = np.asarray(dt)[..., None] if np.ndim(dt) else dt

        def f(y: np.ndarray) -> np.ndarray:
            return np.concatenate([y[..., n:], self.forward_dynamics(y[..., :n], y[..., n:], u)], axis=-1)

        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
