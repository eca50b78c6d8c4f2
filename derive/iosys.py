"""Every derived model as a python-control ``NonlinearIOSystem``.

States x = (q, q') named by the model's coordinates and velocities, inputs the actuated
joints' torques ``tau_<q>``, outputs the full state. The dynamics follow python-control's
signature ``f(t, x, u, params)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from underact.derive.model import DerivedModel
from underact.derive.numeric import PlantFunctions

if TYPE_CHECKING:
    import control


def model_iosys(model: DerivedModel, parameter_set: str | None = None) -> control.NonlinearIOSystem:
    """``model`` as a NonlinearIOSystem at the named parameter set."""
    import control

    plant = PlantFunctions(model, parameter_set)

    def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return plant.xdot(x, np.atleast_1d(u))

    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.asarray(x, dtype=float)

    states = [str(s) for s in model.coordinates + model.velocities]
    inputs = [f"tau_{model.coordinates[i]}" for i in model.actuated]
    return control.NonlinearIOSystem(
        updfcn, outfcn, states=states, inputs=inputs, outputs=states, name=model.name.replace("-", "_")
    )
