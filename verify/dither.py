"""The balance dither a rig's bearing needs: its amplitude and period from the model, the loop and the friction.

A passive joint with an unstable zero (:mod:`underact.verify.bearing_limit`) defeats every linear balance once its
bearing sticks. The hybrid law's dither (``derive.controllers.hybrid``, module docstring) keeps the bearing
sliding: a square wave ±a·d_a of period P samples on the actuated commands while balancing. Through the passive
row the joint accelerates by A_p = Σ_a |(H⁻¹)_pa| (a − f_a) (f_a the actuated joints' own Coulomb friction, which
each half-wave must overcome first), so its velocity swings by v_d = A_p P Ts / 4, and the bearing's Coulomb
friction f_p acts on the slow motion like the viscous damping f_p / v_d. The balance loop holds bearing damping
up to c_tol (:func:`~underact.verify.bearing_limit.damping_tolerance`); the rule asks

    f_p / v_d ≤ c_tol / DITHER_SAFETY,   with f_a taken DITHER_FRICTION_MARGIN times the rig's.

The actuated joints' own friction is a dead band the loop must ride over too: the wave swings actuated joint a's
velocity by v_a = |(H⁻¹)_aa| (a − f_a) P Ts / 4, and the rule asks f_a / v_a ≤ c_tol,a / ACTUATED_SAFETY as well
(c_tol,a the loop's tolerance to damping on that joint). Each criterion asks (a − f_a) P of at least some
N·m·samples, so at period P the amplitude is a = f_a + (the larger need) / P. Its ripple on joint j,
A_j P² Ts² / 32 with A_j = Σ_a |(H⁻¹)_ja| (a − f_a), grows with P while its amplitude falls: the rule takes the
longest even period P ≥ DITHER_MIN_PERIOD whose amplitude stays within DITHER_BUDGET · u_max and whose ripple
within RIPPLE_FRACTION of every judged joint's success band, or, where no period keeps the ripple that small,
the shortest within the budget; the wave's frequency stays at least
DITHER_SEPARATION times the loop's crossing mode's.

The factors were read off the vertical Pendubot's typical rig (tuning seeds 3021 at the rig's friction and 3022
at twice its shoulder friction, 200 samples each, nine amplitudes and periods): f_p / v_d at a third of c_tol
left 16.5 % of the samples hunting, at a fifth or less at most 1.5 % failed; on the shoulder, f_a / v_a at 0.78
of its tolerance left 43 % failing, at 0.63 or less at most 1.5 %. They are a starting point that ``underact
tune`` searches around (×½…×2), not a certificate. The ripple bound came from the acrobot's typical rig (tuning
seed 3021, 100 samples): 12.4 N·m every 142 samples (a ripple of 87 % of the band) 39 %, 18–40 N·m every 96–42
samples (59–26 %) 70–76 %, 48 N·m (the whole limit) 1 %.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from underact.derive.controllers.law import ControllerLaw, HybridSettings
from underact.derive.model import Model
from underact.derive.numeric import mass_matrix_at
from underact.verify.bearing_limit import BalanceLoop, bearing_limits, damping_tolerance

DITHER_SAFETY = 5.0  # the bearing's averaged damping f_p / v_d at most c_tol / this
ACTUATED_SAFETY = 2.0  # the actuated joints' averaged damping f_a / v_a at most their c_tol,a / this
DITHER_FRICTION_MARGIN = 2.0  # the wave overcomes this many times the rig's actuated Coulomb friction
DITHER_BUDGET = 0.5  # the amplitude at most this fraction of u_max
RIPPLE_FRACTION = 0.25  # the position ripple it leaves on a judged joint: at most this fraction of its band
DITHER_MIN_PERIOD = 10  # [samples]: at least 5 samples a half-wave, through the hold and the delay
DITHER_SEPARATION = 10.0  # the wave's frequency at least this many times the loop's crossing mode's
DITHER_MAX_PERIOD = 1000  # [samples]: the longest period tried where the loop has no crossing mode


@dataclass(frozen=True)
class DitherChoice:
    """The dither for passive joint ``joint``: amplitude [N·m or N] and period [samples] (the shortest that fits
    the budget; infeasible: the amplitude the longest allowed period would need, above the budget), the velocity
    swing v_d it gives the passive joint [rad/s or m/s], the bearing's averaged damping f_p / v_d and the loop's
    tolerance c_tol [N·m·s/rad or N·s/m]."""

    joint: str
    amplitude: float
    period: int
    speed: float
    damping: float
    tolerance: float
    feasible: bool
    ripple: float = 0.0  # the largest position ripple A_j P² Ts² / 32 it leaves, as a fraction of that joint's band

    @property
    def gains(self) -> dict[str, float]:
        """The hybrid table's gains for it."""
        return {"dither": self.amplitude, "dither_period": float(self.period)}

    @property
    def sentence(self) -> str:
        if not self.feasible:
            return (
                f"{self.joint}'s bearing needs a balance dither of {self.amplitude:.3g} at a period of {self.period} "
                f"samples to keep sliding (its averaged damping a fifth of the loop's tolerance {self.tolerance:.3g}), "
                "more than half the torque limit: the design does not dither, and a stick-slip cycle is "
                "likely"
            )
        return (
            f"the balance dithers {self.amplitude:.3g} with a period of {self.period} samples: {self.joint}'s "
            f"velocity swings by ±{self.speed:.3g}, so its bearing's friction acts like damping {self.damping:.3g} "
            f"(the balance loop holds {self.tolerance:.3g}); its ripple is {100 * self.ripple:.0f} % of the band"
        )

    def as_dict(self) -> dict[str, object]:
        return {
            "joint": self.joint,
            "amplitude": self.amplitude,
            "period": self.period,
            "speed": self.speed,
            "damping": self.damping,
            "tolerance": self.tolerance,
            "feasible": self.feasible,
        }


def balance_dither(
    model: Model,
    law: ControllerLaw,
    coulomb: Mapping[int, float],
    u_max: float,
    band: Mapping[int, float] | None = None,
    parameter_set: str | None = None,
) -> DitherChoice | None:
    """The dither ``law``'s balance needs on the rig whose Coulomb friction is ``coulomb`` ({joint index: f [N·m
    or N]}) and whose success band is ``band`` ({joint index: half-width [rad or m]}; the joints it judges)
    (module docstring); None where none is needed: a hybrid law whose passive joint has no unstable zero
    a bearing damping can reach, no bearing friction, or a balance loop stable at every bearing damping."""
    settings = law.settings
    if not isinstance(settings, HybridSettings) or len(model.passive) != 1 or settings.balance.integral:
        return None  # (a loop with integrators: its tolerance is not this question's, as in balance_tolerances)
    p = model.passive[0]
    f_p = float(coulomb.get(p, 0.0))
    point = list(settings.balance.q_eq)
    if f_p <= 0 or not any(b.damping is not None for b in bearing_limits(model, point, coulomb, parameter_set)):
        return None
    Ts = settings.balance.Ts
    loop = BalanceLoop(point, law.gains, Ts, settings.balance.delay)
    held = damping_tolerance(model, loop, p, parameter_set)
    if held is None:
        return None
    tolerance, crossing = held
    H_inv = np.linalg.inv(mass_matrix_at(model, point, parameter_set))
    reach = float(sum(abs(H_inv[p, a]) for a in model.actuated))  # [rad/s² per N·m] on the passive joint
    f_a = DITHER_FRICTION_MARGIN * max((float(coulomb.get(a, 0.0)) for a in model.actuated), default=0.0)
    speed = DITHER_SAFETY * f_p / tolerance
    # the wave's (a − f_a)·P [N·m·samples] each criterion needs: the passive joint's, then each actuated joint's
    needed = 4 * speed / (reach * Ts)
    for a in model.actuated:
        own = damping_tolerance(model, loop, a, parameter_set)
        if own is not None and f_a > 0:
            needed = max(needed, 4 * ACTUATED_SAFETY * f_a / own[0] / (abs(H_inv[a, a]) * Ts))
    longest = DITHER_MAX_PERIOD
    if crossing > 0:
        longest = min(longest, int(2 * math.pi / (DITHER_SEPARATION * crossing * Ts)))
    longest -= longest % 2
    name = str(model.coordinates[p])
    periods = list(range(DITHER_MIN_PERIOD, max(longest, DITHER_MIN_PERIOD) + 1, 2))
    spread = {j: float(sum(abs(H_inv[j, a]) for a in model.actuated)) for j in (band or {})}

    def ripple(period: int) -> float:  # the largest joint's ripple A_j P² Ts² / 32 over its band
        ratios = [spread[j] * needed / period * (period * Ts) ** 2 / 32 / w for j, w in (band or {}).items()]
        return float(max(ratios, default=0.0))

    within = [P for P in periods if f_a + needed / P <= DITHER_BUDGET * u_max]
    smooth = [P for P in within if ripple(P) <= RIPPLE_FRACTION]
    period = max(smooth) if smooth else min(within) if within else periods[-1]
    amplitude = f_a + needed / period
    feasible = bool(within)
    v_d = float(reach * (amplitude - f_a / DITHER_FRICTION_MARGIN) * period * Ts / 4)  # at the rig's own friction
    return DitherChoice(name, float(f"{amplitude:.3g}"), period, v_d, f_p / v_d, tolerance, feasible, ripple(period))
