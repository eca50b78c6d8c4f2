"""The scenario file's schema: every table and key, its type, range and unit, declared once (pydantic).

:func:`validate_scenario` checks a parsed scenario against it before any work starts and
turns the first violation into a ModelError naming the field, the value and the fix (an
unknown key gets the nearest valid one). The loader then reads the validated values.

Limits (stated in the README): t_final ≤ MAX_T_FINAL s, at most MAX_SAMPLES output
samples (t_final / output_dt) and firmware steps (t_final / Ts), |initial state| ≤
MAX_STATE (rad, m, rad/s, m/s).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from underact.derive.controllers.law import Switching
from underact.derive.controllers.tables import ControllerTable
from underact.derive.schema import FileName, Finite, Name, NonNegative, Positive, Table, Text, validate
from underact.verify.closedloop.claims import ClaimKind

MAX_T_FINAL = 3600.0  # [s]
MAX_SAMPLES = 10_000_000  # per simulation: output samples, firmware steps
MAX_STATE = 1e3  # |q|, |q'| of an initial state or set point [rad, m, rad/s, m/s]
MAX_CAMPAIGN_STEPS = 1e11  # loop steps of all a campaign's samples together

State = Annotated[float, Field(ge=-MAX_STATE, le=MAX_STATE, allow_inf_nan=False)]
Seconds = Annotated[float, Field(gt=0, le=MAX_T_FINAL, allow_inf_nan=False)]


class SupervisorTable(Table):
    watch: Name | None = None
    upright: Finite | None = None
    threshold: Positive | None = None
    hysteresis: NonNegative | None = None


class SolverTable(Table):
    """``[solver]``: scipy's solve_ivp settings and the output grid [s]."""

    method: Literal["Radau", "BDF", "LSODA", "RK45", "RK23", "DOP853"] = "Radau"
    rtol: Annotated[float, Field(gt=1e-14, le=0.1, allow_inf_nan=False)] = 1e-8
    atol: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)] = 1e-10
    max_step: Seconds = 0.01
    output_dt: Seconds = 1e-3
    convergence_factor: Annotated[float, Field(ge=1, le=1e6, allow_inf_nan=False)] = 100.0


class FirmwareTable(Table):
    """``[firmware]``: the sampled loop's period Ts [s] and the switching function."""

    Ts: Seconds
    switching: Annotated[Switching, Field(strict=False)] = Switching.SIGN


class ClaimTable(Table):
    """One ``[[claims]]`` entry: target [rad or m], band [same], within/window [s]."""

    text: Text = ""
    kind: Annotated[ClaimKind, Field(strict=False)]
    coordinate: Name | None = None
    signal: Name | None = None
    target: Finite | None = None
    band: Positive | None = None
    within: Seconds | None = None
    hold: Annotated[float, Field(ge=0, le=MAX_T_FINAL, allow_inf_nan=False)] | None = None  # [s], settles
    wrap: bool = False
    window: Seconds | None = None
    rel_change: Positive | None = None
    value: Finite | None = None
    rel_tol: Positive | None = None

    @model_validator(mode="after")
    def _keys_of_kind(self) -> ClaimTable:
        missing = [k for k in CLAIM_NEEDS[self.kind] if getattr(self, k) is None]
        if self.kind is not ClaimKind.ESTIMATES_CONVERGE and self.coordinate is None and self.signal is None:
            missing.insert(0, "coordinate (or signal)")
        if missing:
            raise ValueError(f"a {self.kind.value!r} claim needs {', '.join(missing)}")
        return self


CLAIM_NEEDS: dict[ClaimKind, tuple[str, ...]] = {
    ClaimKind.SETTLES: ("target", "band", "within"),
    ClaimKind.CONVERGES: ("target", "band"),
    ClaimKind.ESTIMATES_CONVERGE: ("rel_change",),
    ClaimKind.PEAK: ("value", "rel_tol"),
}


Range = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Relative = Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)]


class SensorTable(Table):
    """``[campaign.sensor]``: what the controller measures. quantization: the step per coordinate [rad or m]
    (an encoder of N counts per turn: 2π/N); noise_std: Gaussian noise per coordinate or velocity [rad, m,
    rad/s, m/s]; velocity_filter_hz: velocities from differences of the measured angles through a first-order
    low-pass of this corner [Hz] (0: the true velocities, plus their noise)."""

    quantization: dict[Name, Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]] = Field(default_factory=dict)
    noise_std: dict[Name, Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]] = Field(default_factory=dict)
    velocity_filter_hz: Annotated[float, Field(ge=0, le=1e5, allow_inf_nan=False)] = 0.0


class SuccessTable(Table):
    """``[campaign.success]``: the wrapped error of each banded coordinate inside its band [rad or m] from a
    time ≤ within [s], for hold [s] without leaving."""

    band: Annotated[dict[Name, Positive], Field(min_length=1)]
    within: Seconds
    hold: Annotated[float, Field(ge=0, le=MAX_T_FINAL, allow_inf_nan=False)] = 1.0
    wrap: bool = True


class JointFrictionTable(Table):
    """Friction the rig's joint has and the design does not know: viscous [N·m·s/rad or N·s/m], Coulomb [N·m or N]."""

    viscous: NonNegative = 0.0
    coulomb: NonNegative = 0.0


class MotorTable(Table):
    """A DC motor on each actuated joint, commanded in volts. The firmware converts the controller's torque u
    with the nominal constants, V = clip(R·u/(n·kt) + n·kt·q_a'(measured), ±voltage_max), and the joint gets
    τ = n·kt·(V − n·kt·q_a')/R (armature inductance neglected). resistance R [Ω], torque_constant kt [N·m/A]
    (= back-EMF constant [V·s/rad]), gear n (joint turns per motor turn⁻¹), voltage_max [V]."""

    resistance: Positive
    torque_constant: Positive
    gear: Positive = 1.0
    voltage_max: Positive


class PlantTable(Table):
    """``[campaign.plant]``: rig physics beyond the model. friction per joint name; motor: see MotorTable.
    Their coefficients become plant parameters (``friction_viscous_<joint>``, ``friction_coulomb_<joint>``,
    ``motor_resistance``, ``motor_torque_constant``) that ``parameters`` can perturb like any other."""

    friction: dict[Name, JointFrictionTable] = Field(default_factory=dict)
    motor: MotorTable | None = None


class CampaignTable(Table):
    """``[campaign]``: the uncertainty a controller is judged under (docs/campaigns.md)."""

    samples: Annotated[int, Field(ge=1, le=1_000_000)] = 100
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    parameters: dict[Name, Relative] = Field(default_factory=dict)  # relative ± per parameter, "*" for all
    initial_state: dict[Name, Range] = Field(default_factory=dict)  # [low, high] per coordinate or velocity
    sensor: SensorTable = SensorTable()
    sample_rate_hz: Annotated[float, Field(ge=1, le=1e5, allow_inf_nan=False)] = 1000.0
    substeps: Annotated[int, Field(ge=1, le=100)] = 4
    delay_steps: Annotated[int, Field(ge=0, le=1000)] = 0
    u_max: Positive | None = None
    success: SuccessTable
    plant: PlantTable = PlantTable()

    @model_validator(mode="after")
    def _ranges(self) -> CampaignTable:
        for name, (low, high) in self.initial_state.items():
            if not low <= high:
                raise ValueError(f"initial_state.{name} = [{low:g}, {high:g}]: low > high")
            if max(abs(low), abs(high)) > MAX_STATE:
                raise ValueError(f"initial_state.{name}: |value| ≤ {MAX_STATE:g}")
        return self


class ScenarioFile(Table):
    """A scenario file (docs/commands.md, docs/campaigns.md)."""

    name: FileName | None = None  # it names the default output folder, campaign-<name>
    description: Text = ""
    model: Name | None = None  # required unless the campaign is given its law (ua.campaign(rig, law=…))
    parameter_set: Name | None = None
    t_final: Seconds = 10.0
    initial_state: dict[Name, State] = Field(default_factory=dict)
    set_point: dict[Name, State] | Name = Field(default_factory=dict)  # a table, or one of the model's names
    controller: ControllerTable | None = None
    swing_up: ControllerTable | None = None
    supervisor: SupervisorTable = SupervisorTable()
    solver: SolverTable = SolverTable()
    claims: Annotated[list[ClaimTable], Field(default_factory=list, max_length=100)]
    firmware: FirmwareTable | None = None
    campaign: CampaignTable | None = None

    @model_validator(mode="after")
    def _sizes(self) -> ScenarioFile:
        if self.t_final / self.solver.output_dt > MAX_SAMPLES:
            raise ValueError(
                f"t_final / solver.output_dt = {self.t_final / self.solver.output_dt:.3g} output samples; at most "
                f"{MAX_SAMPLES:g} (raise output_dt or shorten t_final)"
            )
        if self.firmware is not None and self.t_final / self.firmware.Ts > MAX_SAMPLES:
            raise ValueError(
                f"t_final / firmware.Ts = {self.t_final / self.firmware.Ts:.3g} steps; at most {MAX_SAMPLES:g} "
                "(raise Ts or shorten t_final)"
            )
        if self.campaign is not None:
            steps = self.t_final * self.campaign.sample_rate_hz
            if steps > MAX_SAMPLES:
                raise ValueError(f"campaign: t_final × sample_rate_hz = {steps:.3g} steps; at most {MAX_SAMPLES:g}")
            if steps * self.campaign.samples > MAX_CAMPAIGN_STEPS:
                raise ValueError(
                    f"campaign: samples × steps = {steps * self.campaign.samples:.3g}; at most {MAX_CAMPAIGN_STEPS:g} "
                    "(about a day on two cores)"
                )
            if self.campaign.success.within > self.t_final:
                raise ValueError("campaign.success.within is longer than t_final")
        for k, claim in enumerate(self.claims):
            for key in ("within", "window"):
                v = getattr(claim, key)
                if v is not None and v > self.t_final:
                    raise ValueError(f"claims[{k}].{key} = {v:g} s is longer than t_final = {self.t_final:g} s")
        return self


def validate_scenario(data: Mapping[str, Any], source: str) -> ScenarioFile:
    """``data`` checked against :class:`ScenarioFile`; the first violation raises a ModelError."""
    return validate(ScenarioFile, data, source)
