"""The rig a campaign runs: the model plus the joint friction and DC motors its design does not know.

``[campaign.plant]`` (schema: :class:`~underact.verify.closedloop.schema.PlantTable`). Joint friction
enters the plant's dynamics (a re-derived model whose friction coefficients are parameters
``friction_viscous_<joint>`` and ``friction_coulomb_<joint>``, added to any friction the model has);
the motor sits between the controller and the plant in the loop (:class:`Motor`). The controller keeps
the design made on the nominal model.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import sympy as sp

from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.spec import ChainModel, EnergyModel, Friction, ModelSpec, Parameter
from underact.verify.closedloop.schema import PlantTable

MOTOR_PARAMETERS = ("motor_resistance", "motor_torque_constant")


@dataclass(frozen=True)
class Motor:
    """A DC motor on every actuated joint (nominal constants; R [Ω] and kt [N·m/A] may be perturbed per sample).

    The firmware turns the controller's torque u into V = clip(R·u/(n·kt) + n·kt·ω_meas, ±V_max) with these
    nominal values; the joint receives τ = n·kt·(V − n·kt·ω)/R with the sample's R, kt, at every substep.
    """

    resistance: float
    torque_constant: float
    gear: float
    voltage_max: float

    def voltage(self, u: float, speed_measured: float) -> float:
        n_kt = self.gear * self.torque_constant
        return min(max(self.resistance * u / n_kt + n_kt * speed_measured, -self.voltage_max), self.voltage_max)

    @staticmethod
    def torque(voltage: float, speed: float, resistance: float, torque_constant: float, gear: float) -> float:
        n_kt = gear * torque_constant
        return n_kt * (voltage - n_kt * speed) / resistance


def _with_friction(friction: Friction, viscous: str, coulomb: str) -> Friction:
    return Friction(f"({friction.viscous}) + {viscous}", f"({friction.coulomb}) + {coulomb}")


def plant_spec(spec: ModelSpec, table: PlantTable, source: str) -> ModelSpec | None:
    """``spec`` with the table's joint friction as parameters (None: the table adds no friction)."""
    if not table.friction:
        return None
    if not isinstance(spec, (ChainModel, EnergyModel)):
        raise ModelError("joint friction needs a chain or an energy model", field="campaign.plant", source=source)
    names = [j.name for j in spec.joints] if isinstance(spec, ChainModel) else [c.name for c in spec.coordinates]
    known = {p.name for p in spec.parameters}
    for joint in table.friction:
        if joint not in names:
            raise ModelError(
                "names no joint", field=f"campaign.plant.friction.{joint}", source=source, hint=", ".join(names)
            )
    added: list[Parameter] = []

    def rig(name: str, friction: Friction) -> Friction:
        if name not in table.friction:
            return friction
        viscous, coulomb = f"friction_viscous_{name}", f"friction_coulomb_{name}"
        for p in (viscous, coulomb):
            if p in known:
                raise ModelError(
                    "the model already has a parameter of this name", field=f"campaign.plant.friction.{name}",
                    value=p, source=source, hint="rename the model's parameter",
                )  # fmt: skip
        row = table.friction[name]
        added.append(Parameter(viscous, row.viscous, "N*m*s/rad", f"rig friction of {name}, viscous"))
        added.append(Parameter(coulomb, row.coulomb, "N*m", f"rig friction of {name}, Coulomb"))
        return _with_friction(friction, viscous, coulomb)

    if isinstance(spec, ChainModel):
        joints = [dataclasses.replace(j, friction=rig(j.name, j.friction)) for j in spec.joints]
        return dataclasses.replace(spec, joints=joints, parameters=[*spec.parameters, *added])
    coords = [dataclasses.replace(c, friction=rig(c.name, c.friction)) for c in spec.coordinates]
    return dataclasses.replace(spec, coordinates=coords, parameters=[*spec.parameters, *added])


def plant_model(model: DerivedModel, spec: ModelSpec, table: PlantTable, source: str) -> DerivedModel:
    """The rig's model: ``model`` itself, or re-derived with the table's friction at the same parameter set."""
    from underact.derive.cache import cached_derive
    from underact.derive.lagrange import derive_model

    rig = plant_spec(spec, table, source)
    if rig is None:
        return model
    plant, _ = cached_derive(rig, derive_model)
    plant = plant.with_parameter_set(model.parameter_set) if model.parameter_set in plant.parameter_sets else plant
    rig_values = plant.parameter_values()
    for s, v in model.parameter_values().items():  # the scenario's values of the model's own parameters
        if rig_values[sp.Symbol(str(s))] != v:
            raise ModelError("the rig's model lost a parameter value", field="campaign.plant", source=source)
    return plant
