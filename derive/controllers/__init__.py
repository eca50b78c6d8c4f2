"""Controllers, defined once as symbolic laws (sympy) so that simulation and code generation share them.

A :class:`~underact.derive.controllers.law.ControllerLaw` gives the torque u(x, r, c, k) and the
controller-state derivative c'(x, r, c, k) for plant state x = (q, q'), reference r (set
point), controller state c and gains k, plus the clamps of c (ξ's substitute z ≥ 0,
projected estimates) and the actuator limit.
"""

from underact.derive.controllers.avsc import (
    AVSCOptions,
    BoundingBasis,
    K5Term,
    SigmaLaw,
    avsc,
    designed_avsc,
)
from underact.derive.controllers.law import ControllerFamily, ControllerLaw, Switching

__all__ = [
    "AVSCOptions",
    "BoundingBasis",
    "ControllerFamily",
    "ControllerLaw",
    "K5Term",
    "SigmaLaw",
    "Switching",
    "avsc",
    "designed_avsc",
]
