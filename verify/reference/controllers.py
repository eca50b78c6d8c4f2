"""Independent numpy references of the control laws, one per :class:`ControllerFamily`, batched.

Each re-implements its family's equations from the paper (not from ``derive``'s sympy
expressions) and takes only the law's data: its typed settings, gains, clamps, limit and the
model's actuated / passive partition. One sample is a batch of one (N = 1) in closed loops.

Shapes: x (N, 2n) = (q, q'), r (N, n) set point, c (N, nc) controller state, dt [s];
``step`` returns u (N, m) and c_next (N, nc), the Euler step c + dt·c' clamped, as the
generated C and a firmware loop at sample time dt compute it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from underact.derive.controllers.avsc import BoundingBasis, K5Term, SigmaLaw
from underact.derive.controllers.law import (
    AVSCSettings,
    ControllerFamily,
    ControllerLaw,
    DiscreteLQRSettings,
    EnergyShaping,
    HybridSettings,
    StateObserver,
    Switching,
)
from underact.derive.errors import ReferenceUnavailable
from underact.derive.spec import JointType
from underact.verify.reference.dynamics import DynamicsModel
from underact.verify.reference.linalg import solve


class LawReference(Protocol):
    """A family's reference law, evaluated on batches."""

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(u (N, m), c_next (N, nc))."""
        ...


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms ‖v‖₂ of (N, k); |v| for k = 1."""
    return np.abs(v[:, 0]) if v.shape[1] == 1 else np.sqrt(np.sum(v * v, axis=1))


def _clip(u: np.ndarray, u_max: float | None) -> np.ndarray:
    return np.clip(u, -u_max, u_max) if u_max is not None else u


@dataclass
class AVSCReference:
    """(2.11)–(2.16) with the errata's choices: s1 = e1' + k1 e1, s2 = e2' + k2 e2, e = q − r,

    u_k = −k3 s1_k − sg_k Σ δ^i Qi − sg_k ‖s2‖ ξ − k5·(sg_k ‖s2‖ | s2_k),  ξ = max(z, 0)^((2n+1)/(2n)),
    δ^i' = Γai ‖s1‖ Qi − λ δ^i,  σ^j' = Γbj ‖s2 | s1‖ Qj − λ σ^j,  z' = −(2n/(2n+1))(k4 ‖s2‖² + ‖s2‖ Σ σ^j Qj).
    """

    settings: AVSCSettings
    actuated: list[int]
    passive: list[int]
    clamps: list[tuple[int, float | None, float | None]]
    u_max: float | None

    def _basis(self, qd: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v2 = np.sum(qd * qd, axis=1)
        e2 = np.sum(e * e, axis=1)
        one = np.ones_like(v2)
        if self.settings.basis is BoundingBasis.PAPER:
            e_act = np.sum(e[:, self.actuated] ** 2, axis=1)
            return np.stack([v2, e2, one], 1), np.stack([v2, e_act, one], 1)
        return np.stack([v2, e2, one], 1), np.stack([v2, e2, one], 1)

    def _sliding(
        self, x: np.ndarray, r: np.ndarray, k: Mapping[str, float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = r.shape[1]
        e = x[:, :n] - r
        qd = x[:, n:]
        s1 = qd[:, self.actuated] + k["k1"] * e[:, self.actuated]
        s2 = qd[:, self.passive] + k["k2"] * e[:, self.passive]
        return e, s1, s2

    def _switch(self, s1: np.ndarray) -> np.ndarray:
        o = self.settings.options
        if o.switching is Switching.SIGN:
            return np.sign(s1)
        if o.switching is Switching.SAT:
            return np.clip(s1 / o.epsilon, -1.0, 1.0)
        return np.tanh(s1 / o.epsilon)

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        o = self.settings.options
        n_root = o.n_root
        e, s1, s2 = self._sliding(x, r, k)
        Q1, Q2 = self._basis(x[:, r.shape[1] :], e)
        nd, ns = Q1.shape[1], Q2.shape[1]
        delta, sigma, z = c[:, :nd], c[:, nd : nd + ns], c[:, nd + ns]
        n1, n2 = _norm(s1), _norm(s2)
        sg = self._switch(s1)
        xi = np.maximum(z, 0.0) ** ((2 * n_root + 1) / (2 * n_root))
        dQ = np.sum(delta * Q1, axis=1)
        last = k["k5"] * sg * n2[:, None] if o.k5_term is K5Term.SGN_S1_NORM_S2 else k["k5"] * s2
        u = -k["k3"] * s1 - sg * dQ[:, None] - sg * (n2 * xi)[:, None] - last
        Ga = np.array([k[f"Gamma_a{i + 1}"] for i in range(nd)])
        Gb = np.array([k[f"Gamma_b{j + 1}"] for j in range(ns)])
        drive = n2 if o.sigma_law is SigmaLaw.S2 else n1
        d_delta = Ga[None] * n1[:, None] * Q1 - o.leakage * delta
        d_sigma = Gb[None] * drive[:, None] * Q2 - o.leakage * sigma
        dz = -(2 * n_root) / (2 * n_root + 1) * (k["k4"] * n2**2 + n2 * np.sum(sigma * Q2, axis=1))
        nxt = c + dt * np.hstack([d_delta, d_sigma, dz[:, None]])
        for index, lo, hi in self.clamps:
            nxt[:, index] = np.clip(nxt[:, index], lo, hi)
        return _clip(u, self.u_max), nxt


@dataclass
class LQRReference:
    """u = u_eq − K x̃, x̃ = (q − q_eq wrapped to (−π, π] for revolute joints, q').

    u_eq = g1(q_eq), the holding torque, from the reference's G.
    """

    dynamics: DynamicsModel
    joint_types: list[JointType]
    actuated: list[int]
    u_max: float | None

    def _gain(self, k: Mapping[str, float], m: int, n2: int) -> np.ndarray:
        return np.array([[k[f"K_{i + 1}_{j + 1}"] for j in range(n2)] for i in range(m)])

    def _holding(self, r: np.ndarray) -> np.ndarray:
        return np.asarray(self.dynamics.gravity_vector(r), float).reshape(r.shape)[:, self.actuated]

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        K = self._gain(k, len(self.actuated), x.shape[1])
        u = self._holding(r) - _wrapped_error(x, r, self.joint_types) @ K.T
        return _clip(u, self.u_max), c.copy()


@dataclass
class BangBangReference:
    """(4.4) with the state rule: u = +c1 while h21(q)·q2' < 0, else −c2 (h21 from the reference's H)."""

    dynamics: DynamicsModel
    actuated: int
    passive: int

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = r.shape[1]
        H = np.asarray(self.dynamics.mass_matrix(x[:, :n])).reshape(-1, n, n)
        pump = H[:, self.passive, self.actuated] * x[:, n + self.passive]
        return np.where(pump < 0, k["c1_swing"], -k["c2_swing"])[:, None], c.copy()


def _avsc(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    assert isinstance(law.settings, AVSCSettings)
    clamps = [(cl.index, cl.lo, cl.hi) for cl in law.clamps]
    return AVSCReference(law.settings, list(law.model.actuated), law.model.passive, clamps, law.u_max)


def _lqr(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    return LQRReference(dynamics, list(law.model.joint_types), list(law.model.actuated), law.u_max)


def _bang_bang(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    return BangBangReference(dynamics, law.model.actuated[0], law.model.passive[0])


def _wrapped_error(x: np.ndarray, r: np.ndarray, joint_types: list[JointType]) -> np.ndarray:
    """x̃ = (q − r wrapped to (−π, π] for revolute joints, q'), shape (N, 2n)."""
    n = r.shape[1]
    d = x[:, :n] - r
    for j, t in enumerate(joint_types):
        if t is JointType.REVOLUTE:
            d[:, j] = np.arctan2(np.sin(d[:, j]), np.cos(d[:, j]))
    return np.hstack([d, x[:, n:]])


@dataclass
class DiscreteLQRReference:
    """u = g1(r) − K_x x̃ − K_w (w − u_eq) − K_ζ ζ, c = (w, ζ): w the delay line (the d commands on their way,
    newest first), ζ the integrals of the errors of the coordinates ``integral``; w_next = (u, w_1 … w_{d−1})
    with u before saturation, ζ_next = ζ + dt·x̃_i; u_eq = g1(q_eq)."""

    dynamics: DynamicsModel
    joint_types: list[JointType]
    actuated: list[int]
    q_eq: np.ndarray
    delay: int
    u_max: float | None
    integral: tuple[int, ...] = ()
    prefix: str = ""  # of its gains' names in k (the hybrid's tight loop: "tight_")

    def split(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(w, ζ) of the controller state c."""
        line = len(self.actuated) * self.delay
        return c[:, :line], c[:, line:]

    def command(self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float]) -> np.ndarray:
        """u before saturation, (N, m)."""
        m, n2 = len(self.actuated), x.shape[1]
        w, zeta = self.split(c)
        pre = self.prefix
        Kx = np.array([[k[f"{pre}K_{i + 1}_{j + 1}"] for j in range(n2)] for i in range(m)])
        g = np.atleast_2d(np.asarray(self.dynamics.gravity_vector(r), float)).reshape(r.shape)
        u = g[:, self.actuated] - _wrapped_error(x, r, self.joint_types) @ Kx.T
        if self.delay:
            Kw = np.array([[k[f"{pre}Kw_{i + 1}_{j + 1}"] for j in range(m * self.delay)] for i in range(m)])
            g_eq = np.asarray(self.dynamics.gravity_vector(self.q_eq[None]), float).reshape(1, -1)
            u_eq = np.tile(g_eq[:, self.actuated], (1, self.delay))
            u = u - (w - u_eq) @ Kw.T
        if self.integral:
            Kz = np.array([[k[f"{pre}Kz_{i + 1}_{j + 1}"] for j in range(len(self.integral))] for i in range(m)])
            u = u - zeta @ Kz.T
        return u

    def shifted(self, u: np.ndarray, c: np.ndarray) -> np.ndarray:
        w, _ = self.split(c)
        m = len(self.actuated)
        return np.hstack([u, w[:, : m * (self.delay - 1)]]) if self.delay else w[:, :0]

    def integrated(self, x: np.ndarray, r: np.ndarray, c: np.ndarray, dt: float) -> np.ndarray:
        _, zeta = self.split(c)
        e = _wrapped_error(x, r, self.joint_types)
        return zeta + dt * e[:, list(self.integral)] if self.integral else zeta

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        u = self.command(x, r, c, k)
        return _clip(u, self.u_max), np.hstack([self.shifted(u, c), self.integrated(x, r, c, dt)])


@dataclass
class HybridReference:
    """The hybrid law of derive.controllers.hybrid, from its settings: modes SWING 0, BALANCE 1, BRAKE 2,
    BALANCE_TIGHT 3 (with a tight loop: while balancing, if V_t = x̃ᵀ S_t x̃ < ρ_tight or (was TIGHT and
    V_t < ρ_tight_release), its discrete LQR commands).

    V = x̃ᵀ S x̃; BALANCE if V < ρ_catch or (was BALANCE and V < ρ_release); else BRAKE if max|q'| > ω_max, or
    BALANCE was just left, or (was BRAKE and (max|q'| > ω_max/2 or Ẽ > −E_brake)); else SWING.
    SWING: u = τ_PFL(v) (− k_E Ẽ q_a' for the total energy; v += −kick sgn(G_p h_pa) (1 − |q_p'| / kick_speed)⁺
    when the law has a kick); BALANCE: the discrete LQR (+ dither · sgn((H⁻¹)_pa at the upright) while the phase
    counter, the law's last own state, is under dither_period / 2, − after, when the law has a dither); BRAKE:
    −k_b q_a'.
    The delay line records the saturated command of every mode; the integrators run in BALANCE and are reset
    (ζ − dt·ζ/Ts) otherwise.
    """

    dynamics: DynamicsModel
    settings: HybridSettings
    balance: DiscreteLQRReference
    joint_types: list[JointType]
    actuated: list[int]
    passive: int
    u_max: float
    Ts: float
    tight: DiscreteLQRReference | None = None

    def _energy(self, q: np.ndarray, qd: np.ndarray, k: Mapping[str, float]) -> np.ndarray:
        H = np.asarray(self.dynamics.mass_matrix(q)).reshape(-1, q.shape[1], q.shape[1])
        up = np.asarray(self.settings.upright, float)[None]
        V = np.asarray(self.dynamics.potential(q)).reshape(-1) - float(np.asarray(self.dynamics.potential(up))[0])
        p = self.passive
        if self.settings.swing.energy is EnergyShaping.TOTAL:
            T = 0.5 * np.einsum("ni,nij,nj->n", qd, H, qd)
        else:
            T = 0.5 * H[:, p, p] * qd[:, p] ** 2
        return T + V - k["energy_target"]

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = r.shape[1]
        q, qd = x[:, :n], x[:, n:]
        a, p = self.actuated, self.passive
        dithered = self.settings.swing.dither > 0  # the law then carries the phase counter as its last own state
        mode, w = c[:, 0], c[:, 1 : c.shape[1] - 1] if dithered else c[:, 1:]
        e = _wrapped_error(x, r, self.joint_types)
        S = np.asarray(self.settings.balance.cost_to_go, float)
        V = np.einsum("ni,ij,nj->n", e, S, e)
        E = self._energy(q, qd, k)
        speed = np.max(np.abs(qd), axis=1)
        was_balancing = ((mode > 0.5) & (mode < 1.5)) | (mode > 2.5)
        balancing = (k["rho_catch"] > V) | (was_balancing & (k["rho_release"] > V))
        braking = (
            (speed > k["speed_limit"])
            | (was_balancing & ~balancing)
            | ((mode > 1.5) & (mode < 2.5) & ((speed > k["speed_limit"] / 2) | (-k["brake_energy"] < E)))
        )
        tight_on = np.zeros_like(balancing)
        if self.tight is not None and self.settings.tight is not None:
            S_t = np.asarray(self.settings.tight.cost_to_go, float)
            V_t = np.einsum("ni,ij,nj->n", e, S_t, e)
            tight_on = balancing & ((k["rho_tight"] > V_t) | ((mode > 2.5) & (k["rho_tight_release"] > V_t)))
        H = np.asarray(self.dynamics.mass_matrix(q)).reshape(-1, n, n)
        bias = np.atleast_2d(self.dynamics.rnea(q, qd, np.zeros_like(q))) + self.dynamics.friction(qd)
        up = np.asarray(self.settings.upright, float)
        posture = q[:, a] - up[a]
        revolute = np.array([self.joint_types[i] is JointType.REVOLUTE for i in a])
        posture = np.where(revolute, np.arctan2(np.sin(posture), np.cos(posture)), posture)
        v = -k["kp"] * posture - k["kd"] * qd[:, a]  # (N, m)
        h_pa = H[:, p, a]  # (N, m)
        if self.settings.swing.energy is EnergyShaping.PASSIVE:
            v = v + k["k_energy"] * (E * qd[:, p])[:, None] * h_pa
        if "kick" in k:  # the breakaway kick: −kick sgn(G_p h_pa) (+ at 0) · (1 − |q_p'| / kick_speed)⁺
            gravity = np.atleast_2d(self.dynamics.rnea(q, np.zeros_like(q), np.zeros_like(q)))[:, p]
            push = np.where(gravity[:, None] * h_pa >= 0, -k["kick"], k["kick"])
            v = v + push * np.maximum(0.0, 1.0 - np.abs(qd[:, p]) / k["kick_speed"])[:, None]
        # collocated PFL: τ = (H_aa − H_ap H_pa / h_pp) v + n_a − H_ap n_p / h_pp
        h_ap = H[:, a, p]  # (N, m)
        reduced = H[:, a][:, :, a] - h_ap[:, :, None] * h_pa[:, None, :] / H[:, p, p][:, None, None]
        tau = np.einsum("nij,nj->ni", reduced, v) + bias[:, a] - h_ap * (bias[:, p] / H[:, p, p])[:, None]
        if self.settings.swing.energy is EnergyShaping.TOTAL:
            tau = tau - k["k_energy"] * E[:, None] * qd[:, a]
        u_balance = self.balance.command(x, r, w, k)
        if self.tight is not None:
            u_balance = np.where(tight_on[:, None], self.tight.command(x, r, w, k), u_balance)
        if dithered:
            phase = c[:, -1]
            H_up = np.asarray(self.dynamics.mass_matrix(np.asarray(self.settings.upright, float)[None])).reshape(n, n)
            directions = np.where(np.linalg.inv(H_up)[p, a] >= 0, 1.0, -1.0)  # (m,)
            wave = np.where(phase < k["dither_period"] / 2 - 0.5, 1.0, -1.0)  # (N,)
            u_balance = u_balance + k["dither"] * wave[:, None] * directions[None, :]
        u_brake = -k["k_brake"] * qd[:, a]
        u = np.where(balancing[:, None], u_balance, np.where(braking[:, None], u_brake, tau))
        applied = _clip(u, self.u_max)
        mode_next = np.where(tight_on, 3.0, np.where(balancing, 1.0, np.where(braking, 2.0, 0.0)))[:, None]
        _, zeta = self.balance.split(w)
        zeta_next = np.where(balancing[:, None], self.balance.integrated(x, r, w, dt), zeta - dt / self.Ts * zeta)
        own_next = [mode_next, self.balance.shifted(applied, w), zeta_next]
        if dithered:
            phase = c[:, -1:]
            own_next.append(np.where(phase > k["dither_period"] - 1.5, 0.0, phase + 1.0))
        return applied, np.hstack(own_next)


@dataclass
class ASMCReference:
    """The adaptive sliding-mode law of derive.controllers.asmc from its settings: s = c·x̃ (cB = 1),
    a = c_q q' − c_v H⁻¹ n, b = c_v H⁻¹ B, u = (−a − k s − ρ sat(s/ε)) / b,
    ρ = (δ̂₁ + δ̂₂ q'ᵀq' + σ*|a + k s|)/(1 − σ*) + ξ; δ̂, ξ integrated by Euler with leakage, kept ≥ 0."""

    dynamics: DynamicsModel
    joint_types: list[JointType]
    actuated: int
    u_max: float | None

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = r.shape[1]
        q, qd = x[:, :n], x[:, n:]
        cs = np.array([k[f"c_{j + 1}"] for j in range(2 * n)])
        s = _wrapped_error(x, r, self.joint_types) @ cs
        H = np.asarray(self.dynamics.mass_matrix(q)).reshape(-1, n, n)
        bias = np.atleast_2d(self.dynamics.rnea(q, qd, np.zeros_like(q))) + self.dynamics.friction(qd)
        B = np.zeros(n)
        B[self.actuated] = 1.0
        a = qd @ cs[:n] - np.einsum("j,nj->n", cs[n:], solve(H, bias))  # in the state's precision
        b = np.einsum("j,nj->n", cs[n:], solve(H, np.tile(B, (len(x), 1)).astype(x.dtype)))
        Q2 = np.sum(qd * qd, axis=1)
        d1, d2, xi = c[:, 0], c[:, 1], c[:, 2]
        sig = k["sigma_star"]
        rho = (d1 + d2 * Q2 + sig * np.abs(a + k["k_s"] * s)) / (1 - sig) + xi
        u = (-a - k["k_s"] * s - rho * np.clip(s / k["epsilon"], -1.0, 1.0)) / b
        rates = np.stack(
            [
                k["Gamma_1"] * np.abs(s) - k["leakage"] * d1,
                k["Gamma_2"] * np.abs(s) * Q2 - k["leakage"] * d2,
                k["gamma_xi"] * np.abs(s) - k["leakage"] * xi,
            ],
            axis=1,
        )
        return _clip(u[:, None], self.u_max), np.maximum(c + dt * rates, 0.0)


def _asmc(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    return ASMCReference(dynamics, list(law.model.joint_types), law.model.actuated[0], law.u_max)


def _dlqr_reference(law: ControllerLaw, dynamics: DynamicsModel, settings: DiscreteLQRSettings) -> DiscreteLQRReference:
    return DiscreteLQRReference(
        dynamics,
        list(law.model.joint_types),
        list(law.model.actuated),
        np.asarray(settings.q_eq, float),
        settings.delay,
        law.u_max,
        settings.integral,
    )


def _dlqr(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    assert isinstance(law.settings, DiscreteLQRSettings)
    return _dlqr_reference(law, dynamics, law.settings)


def _hybrid(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    settings = law.settings
    assert isinstance(settings, HybridSettings) and law.u_max is not None
    balance = _dlqr_reference(law, dynamics, settings.balance)
    balance.u_max = None
    tight = None
    if settings.tight is not None:
        tight = replace(_dlqr_reference(law, dynamics, settings.tight), u_max=None, prefix="tight_")
    model = law.model
    return HybridReference(
        dynamics,
        settings,
        balance,
        list(model.joint_types),
        list(model.actuated),
        model.passive[0],
        law.u_max,
        settings.balance.Ts,
        tight,
    )


@dataclass
class EstimatedReference:
    """A family reference fed velocities estimated from the angles (derive.controllers.estimator):
    v = a v_prev + (1 − a) s (q − q_prev)/Ts, a = exp(−2π f Ts), s = 0 on the first step; the estimator's
    states (q_prev, v_prev, s) follow the law's own in c."""

    inner: LawReference
    cutoff_hz: float
    Ts: float

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = r.shape[1]
        own = c[:, : c.shape[1] - 2 * n - 1]
        base = own.shape[1]
        q_prev, v_prev, started = c[:, base : base + n], c[:, base + n : base + 2 * n], c[:, -1:]
        a = np.exp(-2 * np.pi * self.cutoff_hz * self.Ts)
        q = x[:, :n]
        v = a * v_prev + (1 - a) * started * (q - q_prev) / self.Ts
        u, own_next = self.inner.step(np.hstack([q, v]), r, own, k, dt)
        # the law's states step c + dt·c' with c' = (new − old)/Ts: exact at dt = Ts
        ratio = dt / self.Ts
        tail = np.hstack(
            [q_prev + ratio * (q - q_prev), v_prev + ratio * (v - v_prev), started + ratio * (1 - started)]
        )
        return u, np.hstack([own_next, tail])


@dataclass
class ObservedReference:
    """A family reference fed the state a steady-state Kalman observer estimates from the angles and the commands
    sent (derive.controllers.estimator.with_state_observer), from the observer's matrices alone:

        x̂⁻ = Ad x̂ + Bd (w_{d+1} − u_eq),  x̂ = x̂⁻ + M (y − x̂⁻_q),  y = q − r wrapped  (first step: x̂ = (y, 0)),

    the law sees (r + x̂_q, x̂_q'), its command clipped to ±u_max enters the line w; the observer's states
    (x̂, w, started) follow the law's own in c."""

    inner: LawReference
    observer: StateObserver
    joint_types: list[JointType]
    u_max: float | None

    def step(
        self, x: np.ndarray, r: np.ndarray, c: np.ndarray, k: Mapping[str, float], dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        o = self.observer
        n = r.shape[1]
        Ad, Bd, M = (np.asarray(X, float) for X in (o.Ad, o.Bd, o.gain))
        m = Bd.shape[1]
        line_size = m * (o.delay + 1)
        base = c.shape[1] - 2 * n - line_size - 1
        own, x_hat = c[:, :base], c[:, base : base + 2 * n]
        line, started = c[:, base + 2 * n : base + 2 * n + line_size], c[:, -1:]
        y = _wrapped_error(x, r, self.joint_types)[:, :n]
        predicted = x_hat @ Ad.T + (line[:, m * o.delay :] - np.asarray(o.u_eq, float)) @ Bd.T
        corrected = predicted + (y - predicted[:, :n]) @ M.T
        first = np.hstack([y, np.zeros_like(y)])
        estimate = started * corrected + (1 - started) * first
        u, own_next = self.inner.step(np.hstack([r + estimate[:, :n], estimate[:, n:]]), r, own, k, dt)
        shifted = np.hstack([_clip(u, self.u_max), line[:, : m * o.delay]])
        ratio = dt / o.Ts  # the law's states step c + dt·c' with c' = (new − old)/Ts: exact at dt = Ts
        tail = np.hstack(
            [x_hat + ratio * (estimate - x_hat), line + ratio * (shifted - line), started + ratio * (1 - started)]
        )
        return u, np.hstack([own_next, tail])


FAMILY_REFERENCES: dict[ControllerFamily, Callable[[ControllerLaw, DynamicsModel], LawReference]] = {
    ControllerFamily.AVSC: _avsc,
    ControllerFamily.LQR: _lqr,
    ControllerFamily.BANG_BANG: _bang_bang,
    ControllerFamily.DLQR: _dlqr,
    ControllerFamily.HYBRID: _hybrid,
    ControllerFamily.ASMC: _asmc,
}


def law_reference(law: ControllerLaw, dynamics: DynamicsModel) -> LawReference:
    """The independent reference of ``law``'s family, on the dynamics reference ``dynamics``."""
    make = FAMILY_REFERENCES.get(law.family)
    if make is None:
        raise ReferenceUnavailable(
            f"no independent reference for the {law.family.value} family (controller {law.name}): its generated C "
            "cannot be "
            f"validated; families with one: {', '.join(f.value for f in FAMILY_REFERENCES)}"
        )
    reference = make(law, dynamics)
    estimate = law.velocity_estimate
    if isinstance(estimate, StateObserver):
        return ObservedReference(reference, estimate, list(law.model.joint_types), law.u_max)
    return reference if estimate is None else EstimatedReference(reference, estimate.cutoff_hz, estimate.Ts)
