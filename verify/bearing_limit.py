"""How much bearing friction a balance on a passive joint can take: the damping no linear law stabilizes.

A passive joint p's bearing damping c [N·m·s/rad or N·s/m] enters the linearization at the set point as
A(c) = A − c·b_p·e_{n+p}ᵀ, b_p = [0; H⁻¹ e_p] (the passive torque's column, x = (q̃, q')). An unstable invariant
zero z of the inputs to q_p — the motion the actuators can make with q_p held still, the acrobot's elbow falling
with its shoulder fixed — does not move with c (q'_p = 0 along it), while the open-loop poles do: where one meets
it, at

    c* = −1 / (e_{n+p}ᵀ (z I − A)⁻¹ b_p)        (det(zI − A(c)) = det(zI − A)·(1 + c e_{n+p}ᵀ(zI − A)⁻¹ b_p)),

(A(c*), B) has the unstable, uncontrollable mode z: no linear balance law, static or dynamic, holds the set point
against that damping (PBH: the residual σ_min[A(c*) − zI, B] is reported as the check). Coulomb friction f on
the bearing acts, in describing-function terms, like damping 4f/(π v) on an oscillation of speed amplitude v,
so it passes through c* at v* = 4f/(π c*): near that speed a linear balance loses its hold (a limit cycle of
about that speed, an estimate, not a bound).

:func:`damping_tolerance` asks a designed discrete balance law (:class:`BalanceLoop`: its gains K_x, K_w on the
delay line) the same question directly: the smallest bearing damping at which its closed loop is no longer stable.

**Why no linear law settles such a bearing's stiction.** Close the loop with any linear time-invariant law,
static or dynamic, of order N in all, that holds the frictionless chain: its characteristic polynomial is
P_c(s) = P_0(s) + c Q(s), Q(s) = e_{n+p}ᵀ adj(sI − A_cl) b_p (b_p enters with rank one). P_0 is monic with
every root in the left half plane, so P_0(z) > 0 at the real zero z > 0; at c* the mode z is uncontrollable,
so z is a root of P_{c*} whatever the law: Q(z) = −P_0(z)/c* < 0. Q's leading coefficient is e_{n+p}ᵀ b_p =
(H⁻¹)_pp > 0, so Q has a real root above z; as c → ∞ (the joint held still: stiction) the closed loop's roots
tend to Q's. Hence **every linear balance that holds the free chain diverges, at a real rate above z, with the
passive joint stuck**: no rest state is stable, the chain cannot settle, and Coulomb friction leaves it
hunting. :func:`locked_rate` measures that rate for the designed discrete law (its sampled, delayed loop
with the joint held), and ``tests/test_bearing_limit.py`` checks the statement on seeded random laws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from underact.derive.controllers.law import ControllerLaw, DiscreteLQRSettings, HybridSettings
from underact.derive.model import Model
from underact.derive.numeric import linearization

DAMPING_GRID = np.geomspace(1e-4, 1e4, 161)  # [N·m·s/rad] the damping values :func:`damping_tolerance` tries


@dataclass(frozen=True)
class BearingLimit:
    """Passive joint ``joint``: its unstable zero z [1/s], the damping c* [N·m·s/rad or N·s/m] at which a pole
    meets it (None: no positive real one), the PBH residual there, and for the bearing's Coulomb friction f
    [N·m or N] the describing-function speed v* = 4f/(π c*) [rad/s or m/s]."""

    joint: str
    zero: float
    damping: float | None
    pbh_residual: float | None
    coulomb: float
    speed: float | None

    def as_dict(self) -> dict[str, object]:
        return {
            "joint": self.joint,
            "unstable_zero": self.zero,
            "critical_damping": self.damping,
            "pbh_residual": self.pbh_residual,
            "coulomb": self.coulomb,
            "limit_cycle_speed": self.speed,
        }

    @property
    def sentence(self) -> str:
        if self.damping is None:
            return (
                f"{self.joint}: unstable zero {self.zero:.4g} /s, no bearing damping makes the set point unstabilizable"
            )
        text = (
            f"{self.joint}: at bearing damping {self.damping:.4g} an open-loop pole meets the unstable zero "
            f"{self.zero:.4g} /s of the inputs to {self.joint}: no linear balance law holds the set point there"
        )
        if self.speed is not None:
            text += (
                f"; its Coulomb friction {self.coulomb:.4g} acts like that damping at speed amplitude "
                f"{self.speed:.3g} (4f/(πc*), a describing-function estimate of the limit cycle a linear "
                "balance falls into)"
            )
        return text


def _mass_matrix(model: Model, point: Sequence[float], parameter_set: str | None) -> np.ndarray:
    """H(q) (n, n) at ``point``: from the closed form at the parameter set, or from the traced dynamics' mass
    matrix for a model without one."""
    from underact.derive.model import RecursiveModel

    if isinstance(model, RecursiveModel):
        from underact.derive.traced import TracedDynamics

        return np.asarray(TracedDynamics(model, parameter_set).mass_matrix(point), float)
    values = model.parameter_values(parameter_set)
    return np.array(model.H.xreplace(values).xreplace(dict(zip(model.coordinates, point))).evalf().tolist(), float)


def _passive_column(model: Model, point: Sequence[float], p: int, parameter_set: str | None) -> np.ndarray:
    """b_p = [0; H⁻¹ e_p] (2n,) at ``point``: the column through which a torque on joint p enters."""
    n = model.n
    column = np.zeros(2 * n)
    column[n:] = np.linalg.solve(_mass_matrix(model, point, parameter_set), np.eye(n)[:, p])
    return column


def locked_linearization(
    model: Model, point: Sequence[float], joint: int, parameter_set: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(A_L (2k, 2k), B_L (2k, m)): the linearization at (``point``, 0) of the chain with passive ``joint`` held
    still (its bearing stuck), k = n − 1, state (q̃_r, q'_r) of the other joints r: from the free chain's
    H q̃'' + D q̃' + ∂G/∂q q̃ = B_τ u (read off its linearization A = [0 I; −H⁻¹∂G/∂q −H⁻¹D], B = [0; H⁻¹B_τ])
    by dropping the held joint's row and column."""
    A, B, _ = linearization(model, list(point), parameter_set)
    n = model.n
    H = _mass_matrix(model, point, parameter_set)
    stiffness, damping, inputs = -H @ A[n:, :n], -H @ A[n:, n:], H @ B[n:]
    rest = [i for i in range(n) if i != joint]
    k = len(rest)
    M = H[np.ix_(rest, rest)]
    A_L = np.zeros((2 * k, 2 * k))
    A_L[:k, k:] = np.eye(k)
    A_L[k:, :k] = -np.linalg.solve(M, stiffness[np.ix_(rest, rest)])
    A_L[k:, k:] = -np.linalg.solve(M, damping[np.ix_(rest, rest)])
    B_L = np.vstack([np.zeros((k, B.shape[1])), np.linalg.solve(M, inputs[rest])])
    return A_L, B_L


def _unstable_zeros(A: np.ndarray, B: np.ndarray, row: int) -> list[float]:
    """Real unstable zeros [1/s] of the inputs to state ``row``: common zeros of every input's channel (the
    invariant zeros of each SISO (A, B_j, e_row) from the Rosenbrock pencil), real parts > 0."""
    n2 = A.shape[0]
    C = np.zeros((1, n2))
    C[0, row] = 1.0
    per_input: list[np.ndarray] = []
    for j in range(B.shape[1]):
        M = np.block([[A, B[:, j : j + 1]], [C, np.zeros((1, 1))]])
        N = np.block([[np.eye(n2), np.zeros((n2, 1))], [np.zeros((1, n2 + 1))]])
        z = scipy.linalg.eigvals(M, N)
        per_input.append(z[np.isfinite(z)])
    common = [
        z
        for z in per_input[0]
        if all(np.min(np.abs(other - z), initial=np.inf) < 1e-6 * (1 + abs(z)) for other in per_input[1:])
    ]
    return sorted(float(z.real) for z in common if z.real > 1e-9 and abs(z.imag) < 1e-9 * (1 + abs(z)))


def bearing_limits(
    model: Model, point: Sequence[float], coulomb: Mapping[int, float] | None = None, parameter_set: str | None = None
) -> list[BearingLimit]:
    """:class:`BearingLimit` for each passive joint's unstable zeros at (``point``, 0) (module docstring);
    ``coulomb``: {joint index: f [N·m or N]} of the rig's bearings (missing: 0, no speed)."""
    A, B, _ = linearization(model, list(point), parameter_set)
    n = model.n
    limits: list[BearingLimit] = []
    for p in model.passive:
        b_p = _passive_column(model, point, p, parameter_set)
        f = float((coulomb or {}).get(p, 0.0))
        for z in _unstable_zeros(A, B, p):
            g = complex(np.linalg.solve(z * np.eye(2 * n) - A, b_p)[n + p])
            c = -1.0 / g.real if g.real < 0 and abs(g.imag) < 1e-9 else None
            residual = None
            if c is not None:
                Ac = A - c * np.outer(b_p, np.eye(2 * n)[n + p])
                residual = float(np.linalg.svd(np.hstack([Ac - z * np.eye(2 * n), B]), compute_uv=False)[-1])
            speed = 4 * f / (math.pi * c) if c is not None and f > 0 else None
            limits.append(BearingLimit(str(model.coordinates[p]), z, c, residual, f, speed))
    return limits


@dataclass(frozen=True)
class DampingTolerance:
    """Where a discrete balance law stops holding: the smallest bearing damping ``damping`` [N·m·s/rad or N·s/m]
    on ``joint`` at which its closed loop is unstable, the crossing mode's frequency [rad/s] (0: a drift), and
    for the bearing's Coulomb friction f [N·m or N] the describing-function estimate of the limit cycle it
    leaves: speed amplitude 4f/(π·damping) [rad/s or m/s] and angle amplitude speed/frequency [rad or m]."""

    joint: str
    damping: float
    frequency: float
    coulomb: float
    locked_rate: float | None = None  # [1/s] the loop's divergence with the joint held still (locked_rate)

    @property
    def speed(self) -> float:
        return 4 * self.coulomb / (math.pi * self.damping)

    @property
    def amplitude(self) -> float | None:
        return self.speed / self.frequency if self.frequency > 0 else None

    def as_dict(self) -> dict[str, object]:
        return {
            "joint": self.joint,
            "damping": self.damping,
            "frequency": self.frequency,
            "coulomb": self.coulomb,
            "limit_cycle_speed": self.speed,
            "limit_cycle_amplitude": self.amplitude,
            "locked_rate": self.locked_rate,
        }


@dataclass(frozen=True)
class BalanceLoop:
    """A designed discrete balance law at (``point``, 0): its ``gains`` (``{prefix}K_i_j`` on x̃ (m, 2n),
    ``{prefix}Kw_i_j`` on its delay line), sampled every ``Ts`` [s] with ``delay`` samples of input delay."""

    point: Sequence[float]
    gains: Mapping[str, float]
    Ts: float
    delay: int
    prefix: str = ""

    def gain_matrix(self, n: int, m: int) -> np.ndarray:
        """K (m, 2n + m·delay) of a chain of n joints and m inputs: ``K_i_j`` on x̃, then ``Kw_i_j``."""
        g, pre = self.gains, self.prefix
        return np.array(
            [
                [g[f"{pre}K_{i + 1}_{j + 1}"] for j in range(2 * n)]
                + [g[f"{pre}Kw_{i + 1}_{j + 1}"] for j in range(m * self.delay)]
                for i in range(m)
            ]
        )


def damping_tolerance(
    model: Model, loop: BalanceLoop, joint: int, parameter_set: str | None = None
) -> tuple[float, float] | None:
    """(damping, frequency): the smallest bearing damping on ``joint`` [N·m·s/rad or N·s/m] over
    :data:`DAMPING_GRID` at which ``loop`` no longer keeps the closed loop stable (spectral radius ≥ 1), and
    its crossing mode's frequency [rad/s]; None: stable over the whole grid."""
    from underact.derive.controllers.lqr import _augmented

    A, B, _ = linearization(model, list(loop.point), parameter_set)
    n2 = A.shape[0]
    K = loop.gain_matrix(model.n, B.shape[1])
    b_p = _passive_column(model, loop.point, joint, parameter_set)
    e = np.eye(n2)[model.n + joint]
    for c in DAMPING_GRID:
        Az, Bz = _augmented(A - c * np.outer(b_p, e), B, loop.Ts, loop.delay, [])
        eig = np.linalg.eigvals(Az - Bz @ K)
        k = int(np.argmax(np.abs(eig)))
        if abs(eig[k]) >= 1:
            return float(c), float(abs(np.angle(eig[k])) / loop.Ts)
    return None


def locked_rate(model: Model, loop: BalanceLoop, joint: int, parameter_set: str | None = None) -> float:
    """ln ρ / Ts [1/s]: the growth rate of ``loop``'s closed loop with passive ``joint`` held still by its
    bearing, ρ the loop's spectral radius (the held joint's own velocity reads 0, its angle is a constant
    offset). Positive: no rest state of the chain is stable, so stiction cannot settle it (module docstring)."""
    from underact.derive.controllers.lqr import _augmented

    n, m = model.n, len(model.actuated)
    K = loop.gain_matrix(n, m)
    rest = [i for i in range(n) if i != joint]
    columns = rest + [n + i for i in rest] + list(range(2 * n, 2 * n + m * loop.delay))
    A_L, B_L = locked_linearization(model, loop.point, joint, parameter_set)
    Az, Bz = _augmented(A_L, B_L, loop.Ts, loop.delay, [])
    radius = float(np.max(np.abs(np.linalg.eigvals(Az - Bz @ K[:, columns]))))
    return math.log(radius) / loop.Ts


def balance_tolerances(
    model: Model, law: ControllerLaw, coulomb: Mapping[int, float] | None = None, parameter_set: str | None = None
) -> dict[str, list[DampingTolerance]]:
    """{balance loop: [:class:`DampingTolerance` per passive joint the loop does not hold at every damping]} of
    a discrete-LQR or hybrid ``law``: "balance" (its DLQR) and, for a hybrid with a stiffer loop, "tight";
    coulomb: {joint index: the bearing's f [N·m or N]}. Other laws, and loops with integral action (their
    integrators are not in the question), are left out."""
    settings = law.settings
    loops: list[tuple[str, DiscreteLQRSettings, str]] = []
    if isinstance(settings, DiscreteLQRSettings):
        loops.append(("balance", settings, ""))
    elif isinstance(settings, HybridSettings):
        loops.append(("balance", settings.balance, ""))
        if settings.tight is not None:
            loops.append(("tight", settings.tight, "tight_"))
    out: dict[str, list[DampingTolerance]] = {}
    for name, lqr, prefix in loops:
        if lqr.integral:
            continue
        found = []
        for p in model.passive:
            loop = BalanceLoop(lqr.q_eq, law.gains, lqr.Ts, lqr.delay, prefix)
            hit = damping_tolerance(model, loop, p, parameter_set)
            if hit is not None:
                rate = locked_rate(model, loop, p, parameter_set)
                f = float((coulomb or {}).get(p, 0.0))
                found.append(DampingTolerance(str(model.coordinates[p]), *hit, f, rate))
        out[name] = found
    return out


def bearing_findings(
    model: Model,
    point: Sequence[float],
    law: ControllerLaw,
    rig: Mapping[str, object],
    parameter_set: str | None = None,
) -> tuple[dict[str, object], list[str]]:
    """What the bearings of a rig (a ``[campaign]`` table: its plant's Coulomb friction, its success band) mean
    for ``law`` at ``point``: ({"limits": …, "tolerances": …} for design.json, the sentences worth a note — every
    critical damping, and every loop whose estimated limit cycle is wider than the band)."""
    coords = [str(q) for q in model.coordinates]
    plant = rig.get("plant", {})
    friction = plant.get("friction", {}) if isinstance(plant, Mapping) else {}
    success = rig.get("success", {})
    band = success.get("band", {}) if isinstance(success, Mapping) else {}
    coulomb = {i: float(friction.get(c, {}).get("coulomb", 0.0)) for i, c in enumerate(coords) if c in friction}
    limits = bearing_limits(model, point, coulomb, parameter_set)
    tolerances = balance_tolerances(model, law, coulomb, parameter_set)
    notes = [b.sentence for b in limits if b.damping is not None]
    for loop, found in tolerances.items():
        for t in found:
            width = band.get(t.joint) if isinstance(band, Mapping) else None
            if t.amplitude is not None and width is not None and t.amplitude > float(width):
                notes.append(
                    f"the {loop} loop holds {t.joint}'s bearing damping up to {t.damping:.3g} only: its Coulomb "
                    f"friction {t.coulomb:.3g} leaves a limit cycle of about ±{t.amplitude:.3g} (describing "
                    f"function, {t.frequency:.3g} rad/s), wider than the success band ±{float(width):g}"
                    + (
                        f"; with {t.joint} stuck by the bearing the loop diverges at {t.locked_rate:.3g} /s, so "
                        "stiction cannot settle it"
                        if t.locked_rate is not None and t.locked_rate > 0
                        else ""
                    )
                )
    found_dict: dict[str, object] = {
        "limits": [b.as_dict() for b in limits],
        "tolerances": {loop: [t.as_dict() for t in found] for loop, found in tolerances.items()},
    }
    return found_dict, notes
