"""What the closed form of a chain would cost, estimated before any expansion of H, C or G.

The closed form (:mod:`derive.lagrange`) multiplies trigonometric polynomials: link k's
contribution to H is a sum of products of its Jacobian columns, each as long as its COM
position's and rotation's polynomials. Their term counts come from the kinematics alone,
which are cheap (under half a second for a 7-joint spatial arm) while H is not (an xArm 7
ran past 15 minutes). The estimate

    products = Σ_k (k + 1)² · (c_k² + r_k²)

(c_k, r_k: terms of link k's COM position and rotation) counts the term products H takes;
its seconds come from a power law fitted to three derivations on this project's
development machine (2 cores): a UR5 (0.4 s), a Panda and an xArm 7 with two joints locked
(7.9 s and 17.1 s). Beyond them it is an extrapolation, checked only in direction: an xArm 7
with all seven joints ran past 15 minutes (estimated: days). It tells a planar chain or a UR
arm (under a second) from a 7-joint spatial arm; it is not a stopwatch.

The kinematics are themselves bounded: they stop as soon as the running estimate passes
the limit asked for, so that the estimate never costs what it warns of.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from underact.derive.kinematics import LinkKinematics, chain_kinematics
from underact.derive.resolve import Resolved
from underact.derive.trigpoly import TrigRing

# seconds ≈ SCALE · products ** POWER: (1.09e6, 0.4 s), (4.17e6, 7.9 s), (7.31e6, 17.1 s) give 3.4e-13, 4.5e-13,
# 3.2e-13 for SCALE at POWER 2
SCALE = 3.7e-13
POWER = 2.0


@dataclass(frozen=True)
class ClosedFormEstimate:
    """products: term products the closed-form H takes (see the module docstring); seconds: the
    derivation's estimated time [s]; complete: False when the kinematics stopped early because the
    estimate had passed the limit already (``products`` and ``seconds`` are then lower bounds);
    kinematics_seconds: what the estimate itself took [s]."""

    products: float
    seconds: float
    complete: bool
    kinematics_seconds: float
    kinematics: tuple[LinkKinematics, ...] = ()  # every link's, when complete: the derivation reuses them

    def describe(self) -> str:
        bound = "" if self.complete else "more than "
        return f"{bound}{_duration(self.seconds)} ({bound}{self.products:.3g} term products)"


class _OverLimit(Exception):
    pass


def seconds_of(products: float) -> float:
    """The fitted time [s] of a closed form taking ``products`` term products."""
    return SCALE * products**POWER


def estimate(res: Resolved, ring: TrigRing, limit: float | None = None) -> ClosedFormEstimate:
    """The cost of the closed form of chain (or tree) ``res`` in the trigonometric ring ``ring``.

    limit: stop the kinematics once the estimated seconds pass it (the result is then incomplete).
    """
    t0 = time.perf_counter()
    products = 0.0

    def add(k: int, link: LinkKinematics) -> None:
        nonlocal products
        com = sum(len(e.terms) for e in link.com)
        rotation = sum(len(e.terms) for row in link.rotation for e in row)
        depth = len(res.support(k))
        products += depth**2 * (com**2 + rotation**2)
        if limit is not None and seconds_of(products) > limit:
            raise _OverLimit

    links: list[LinkKinematics] = []
    try:
        links = chain_kinematics(res, ring, on_link=add)
        complete = True
    except _OverLimit:
        complete = False
    return ClosedFormEstimate(products, seconds_of(products), complete, time.perf_counter() - t0, tuple(links))


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"about {seconds:.2g} s"
    if seconds < 3600:
        return f"about {seconds / 60:.2g} min"
    return f"about {seconds / 3600:.2g} h"
