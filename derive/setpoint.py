"""The admissible set point nearest a wanted pose: solve g2(q) = 0 for the passive joints.

A rest point (q*, 0) of an underactuated arm exists only where gravity on the passive
joints vanishes, g2(q*) = 0 (m_p equations; the actuated joints then hold u = g1(q*)).
A pose a user writes down — a URDF's zero pose, "shoulder up, the rest straight" — is
rarely one: the passive joint's centre of mass is off its axis. This module finds the
admissible point next to such a guess q_g, in one of two ways (:class:`Hold`):

- ``ACTUATED``: keep the actuated joints where the guess puts them and solve the m_p
  passive coordinates, q_p* with g2(q_a,g, q_p*) = 0 (Newton on ∂g2/∂q_p, m_p × m_p,
  with a backtracking line search on ‖g2‖): "where does the failed joint balance if the
  others are held here";
- ``NEAREST``: the point of {g2 = 0} nearest q_g in every coordinate: Gauss–Newton on the
  constraint linearized at each iterate, q_{k+1} = q_g − J⁺ (g2(q_k) + J (q_g − q_k)),
  J = ∂g2/∂q (m_p × n); its fixed points are the KKT points of min ‖q − q_g‖ s.t. g2 = 0.

Which solution is found depends on the guess (a pendulum balances hanging and upright):
start near the one wanted. The result states its residual, how far it moved the guess,
the holding torque and how many open-loop eigenvalues are unstable, and gives the
``--set-point`` text the other commands take. Bounded: at most ``MAX_ITERATIONS`` steps.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel, Model, RecursiveModel
from underact.derive.numeric import linearization, scalar_function
from underact.derive.resolve import exact
from underact.derive.spec import JointType

if TYPE_CHECKING:
    from underact.derive.traced import TracedDynamics

MAX_STEP = 0.5  # [rad or m] the largest Newton step on any coordinate
MAX_ITERATIONS = 60
RESIDUAL_TOLERANCE = 1e-12
"""Converged when max |g2(q)| ≤ RESIDUAL_TOLERANCE · max(1, max |G|) (verify admits 1e-9 of that scale)."""


class Hold(enum.Enum):
    """What the solver keeps of the guess."""

    ACTUATED = "actuated"  # the actuated joints stay; the passive ones are solved
    NEAREST = "nearest"  # every coordinate may move; the nearest admissible point


@dataclass(frozen=True)
class AdmissiblePoint:
    """An admissible set point q* found near a guess q_g.

    point: coordinate name -> q*_i [rad or m]; guess: the same for q_g;
    holding_torque: u* = g1(q*), shape (m,) [N·m or N], in actuated-joint order;
    residual: max_i |g2,i(q*)| [N·m or N]; moved: ‖q* − q_g‖₂ [rad/m mixed];
    unstable_modes: open-loop eigenvalues of the linearization at (q*, 0) with Re > 0;
    outside_limits: coordinates whose joint limits q* violates.
    """

    point: dict[str, float]
    guess: dict[str, float]
    hold: Hold
    holding_torque: tuple[float, ...]
    residual: float
    moved: float
    unstable_modes: int
    outside_limits: tuple[str, ...]

    def set_point_text(self) -> str:
        """The ``--set-point`` argument for this point (every coordinate, round-trip precision)."""
        return ",".join(f"{k}={v!r}" for k, v in self.point.items())

    def as_dict(self) -> dict[str, object]:
        return {
            "point": self.point,
            "guess": self.guess,
            "hold": self.hold.value,
            "holding_torque": list(self.holding_torque),
            "residual": self.residual,
            "moved": self.moved,
            "unstable_modes": self.unstable_modes,
            "outside_limits": list(self.outside_limits),
            "set_point": self.set_point_text(),
        }


class _ClosedFormGravity:
    """Numeric G(q), shape (n,), and ∂G/∂q, shape (n, n), at the model's active parameters."""

    def __init__(self, model: DerivedModel) -> None:
        values = {k: exact(v) for k, v in model.parameter_values().items()}
        G = model.G.xreplace(values)
        self._G = scalar_function(model.coordinates, list(G))
        self._dG = scalar_function(model.coordinates, list(G.jacobian(model.coordinates)))
        self.n = model.n

    def value(self, q: np.ndarray) -> np.ndarray:
        return np.array(self._G(*q), dtype=float)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return np.array(self._dG(*q), dtype=float).reshape(self.n, self.n)


def _gravity(model: Model) -> _ClosedFormGravity | TracedDynamics:
    """G and ∂G/∂q: lambdified from the closed form, or (no closed form) the traced RNEA differentiated by CasADi."""
    if isinstance(model, RecursiveModel):
        from underact.derive.traced import TracedDynamics

        return TracedDynamics(model)
    return _ClosedFormGravity(model)


def _damped_step(
    g2: Callable[[np.ndarray], np.ndarray], q: np.ndarray, r: np.ndarray, step: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
    """(q + t·step, g2 there): the step limited to MAX_STEP (a trust region: near a pose where g2 is extremal,
    J is small and Newton overshoots), then halved until ‖g2‖ decreases (a full step when it already does)."""
    largest = float(np.max(np.abs(step)))
    if largest > MAX_STEP:
        step = step * (MAX_STEP / largest)
    t, r0 = 1.0, float(np.linalg.norm(r))
    while True:
        trial = q + t * step
        r_trial = g2(trial)
        if float(np.linalg.norm(r_trial)) <= max(r0 * (1 - 1e-4 * t), tolerance) or t < 1e-6:
            return trial, r_trial
        t *= 0.5


def _unwound(model: Model, q: np.ndarray, q_g: np.ndarray) -> np.ndarray:
    """q with each angle the turn nearest the guess (a Newton iterate may have wound a revolute joint round)."""
    revolute = np.array([t is JointType.REVOLUTE for t in model.joint_types])
    wound = revolute & (np.abs(q - q_g) > math.pi)
    return np.where(wound, q_g + (q - q_g + math.pi) % (2 * math.pi) - math.pi, q)


def nearest_admissible(model: Model, guess: Mapping[str, float], hold: Hold = Hold.ACTUATED) -> AdmissiblePoint:
    """The admissible set point next to ``guess`` (every coordinate named), found as :class:`Hold` says.

    ModelError when the model has no passive joint, when g2 does not depend on the joints
    that may move (nothing to solve, the guess is admissible or no point is), or when the
    iteration does not converge in MAX_ITERATIONS steps (naming the residual reached).
    """
    names = [str(q) for q in model.coordinates]
    missing = [k for k in names if k not in guess]
    if missing:
        raise ModelError(f"missing coordinates {', '.join(missing)}", field="--near", hint="name every coordinate")
    if not model.passive:
        raise ModelError("every joint is actuated: every pose is a set point", field="--near", hint="nothing to solve")
    q_g = np.array([float(guess[k]) for k in names])
    gravity = _gravity(model)
    passive = list(model.passive)
    free = passive if hold is Hold.ACTUATED else list(range(model.n))
    scale = max(1.0, float(np.max(np.abs(gravity.value(q_g)))))
    tolerance = RESIDUAL_TOLERANCE * scale

    def g2(q: np.ndarray) -> np.ndarray:
        return gravity.value(q)[passive]

    q = q_g.copy()
    r = g2(q)
    for k in range(MAX_ITERATIONS):
        if k == 0 and hold is Hold.ACTUATED and float(np.max(np.abs(r))) <= tolerance:
            break  # the guess is admissible
        J = gravity.jacobian(q)[np.ix_(passive, free)]
        if float(np.max(np.abs(J), initial=0.0)) <= 1e-12 * scale:
            raise ModelError(
                "gravity on the passive joints does not depend on the joints that may move here",
                field="--near",
                value=guess_text(guess),
                hint="start from another pose, or use --hold nearest" if hold is Hold.ACTUATED else "start elsewhere",
            )
        step = np.zeros(model.n)
        if hold is Hold.ACTUATED:
            step[free] = -np.linalg.lstsq(J, r, rcond=None)[0]
        else:
            # the constraint linearized at q: g2(q) + J (p − q) = 0; p nearest q_g on it
            step = q_g - np.linalg.lstsq(J, r + J @ (q_g - q), rcond=None)[0] - q
        trial, r_trial = _damped_step(g2, q, r, step, tolerance)
        moved = float(np.max(np.abs(trial - q)))
        q, r = trial, r_trial
        if float(np.max(np.abs(r))) <= tolerance and moved <= 1e-12 * (1 + np.abs(q).max()):
            break  # Newton's last step was at the rounding level: q is as good as double gets
    if float(np.max(np.abs(r))) > tolerance:
        raise ModelError(
            f"no admissible point found near the guess: |g2| = {float(np.max(np.abs(r))):.3g} after at most "
            f"{MAX_ITERATIONS} steps",
            field="--near",
            value=guess_text(guess),
            hint="start closer to where the passive joints can balance (hanging or upright)",
        )
    q = _unwound(model, q, q_g)
    A, _, _ = linearization(model, list(q))
    unstable = int(np.sum(np.linalg.eigvals(A).real > 1e-9))
    G = gravity.value(q)
    outside = tuple(
        k
        for k, v, lim in zip(names, q, model.limits)
        if lim is not None and not (lim[0] - 1e-12 <= v <= lim[1] + 1e-12)
    )
    return AdmissiblePoint(
        point={k: float(v) for k, v in zip(names, q)},
        guess={k: float(v) for k, v in zip(names, q_g)},
        hold=hold,
        holding_torque=tuple(float(G[i]) for i in model.actuated),
        residual=float(np.max(np.abs(r))),
        moved=float(np.linalg.norm(q - q_g)),
        unstable_modes=unstable,
        outside_limits=outside,
    )


def guess_text(guess: Mapping[str, float]) -> str:
    """name=value pairs, as --set-point and --near write them."""
    return ",".join(f"{k}={v:.6g}" for k, v in guess.items())


def admissible_hint(model: Model, q: Sequence[float]) -> str:
    """The fix for an inadmissible set point q: the admissible one with the actuated joints held, as --set-point."""
    try:
        found = nearest_admissible(model, {str(c): float(v) for c, v in zip(model.coordinates, q)})
    except ModelError:
        return "solve g2(q) = 0 for the passive joints (`underact setpoint MODEL --near …` from another pose)"
    return f"the nearest with the actuated joints held (`underact setpoint`): --set-point '{found.set_point_text()}'"
