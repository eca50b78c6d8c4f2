"""The switching supervisor of the paper's Fig. 14: swing-up until near upright, then balance."""

from __future__ import annotations

import math
from dataclasses import dataclass

SWING, BALANCE = 0, 1


@dataclass(frozen=True)
class Supervisor:
    """Balance while |wrap(q_p − upright)| ≤ threshold; swing-up otherwise.

    passive_index: the coordinate watched (the pendulum); upright: its upright value [rad].
    hysteresis: once balancing, fall back only beyond threshold + hysteresis [rad] (0: none).
    """

    passive_index: int
    upright: float = 0.0
    threshold: float = 0.8
    hysteresis: float = 0.0

    def distance(self, q_p: float) -> float:
        d = q_p - self.upright
        return abs(math.atan2(math.sin(d), math.cos(d)))

    def next_mode(self, mode: int, q_p: float) -> int:
        d = self.distance(q_p)
        if mode == BALANCE:
            return BALANCE if d <= self.threshold + self.hysteresis else SWING
        return BALANCE if d <= self.threshold else SWING
